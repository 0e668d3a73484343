"""The execution figures as pool jobs, and the tracking errors computed once per run."""

from __future__ import annotations

import pickle

import pytest

from impact_lfd import execution, figstyle, plots_exec
from impact_lfd.demos import generate_demos, task_statistics
from impact_lfd.learning import fit_classical, learn
from impact_lfd.params import Params


@pytest.fixture(scope="module")
def setup():
    p = Params()
    demos = generate_demos(3, 0, p, progress=False)
    model = learn(demos, p, provenance={"task": task_statistics(demos)})
    model.classical = fit_classical(demos, p)
    logs = {("disturbed", c, "mujoco"): execution.run_execution(model, "disturbed", c, "mujoco", p)[0]
            for c in ("rs", "classical")}
    return p, demos, model, logs


@pytest.fixture
def counted(monkeypatch):
    """Counts the calls of execution.tracking_error."""
    calls = []
    real = execution.tracking_error

    def counting(log, controller, **kw):
        calls.append(type(controller).__name__)
        return real(log, controller, **kw)

    monkeypatch.setattr(execution, "tracking_error", counting)
    monkeypatch.setattr(figstyle, "DPI", 40)
    return calls


@pytest.mark.slow
def test_peaking_figure_computes_each_runs_error_once_and_takes_precomputed_ones(setup, counted, tmp_path):
    p, _, model, logs = setup
    runs = {c: logs[("disturbed", c, "mujoco")] for c in ("rs", "classical")}
    fresh = plots_exec.fig_peaking(model, runs, p, tmp_path / "a", "disturbed")
    assert len(counted) == len(runs)              # once per run (the zoom reuses it)
    errors = {c: plots_exec.run_tracking_error(model, lg, c, p) for c, lg in runs.items()}
    del counted[:]
    given = plots_exec.fig_peaking(model, runs, p, tmp_path / "b", "disturbed", errors=errors)
    assert counted == []
    assert [f.name for f in fresh] == [f.name for f in given] == [
        "peaking_rs_vs_classical_disturbed.png", "peaking_rs_vs_classical_disturbed_zoom.png"]
    for a, b in zip(fresh, given, strict=True):
        assert a.read_bytes() == b.read_bytes()


@pytest.mark.slow
def test_peaking_figure_lays_out_its_legend_clear_of_title_and_axes(setup, monkeypatch, tmp_path):
    """The constrained layout is applied (no 'axes sizes collapsed' warning: the events' labels in the zoom
    lie outside its window), and the legend overlaps neither the title nor any axes, in both figures."""
    import warnings

    p, _, model, logs = setup
    runs = {c: logs[("disturbed", c, "mujoco")] for c in ("rs", "classical")}
    monkeypatch.setattr(figstyle, "DPI", 40)
    seen = []
    real = plots_exec._save

    def save(fig, out_dir, name):
        path = real(fig, out_dir, name)             # draws the figure, so the extents below are laid out
        legend, title = fig.legends[0].get_window_extent(), fig._suptitle.get_window_extent()
        boxes = [a.get_window_extent() for a in fig.axes]
        seen.append((name, legend.overlaps(title), [legend.overlaps(b) for b in boxes]))
        return path

    monkeypatch.setattr(plots_exec, "_save", save)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        plots_exec.fig_peaking(model, runs, p, tmp_path, "disturbed")
    assert not [str(w.message) for w in caught if "constrained_layout" in str(w.message)]
    assert [name for name, _, _ in seen] == ["peaking_rs_vs_classical_disturbed.png",
                                            "peaking_rs_vs_classical_disturbed_zoom.png"]
    assert all(not on_title and not any(on_axes) for _, on_title, on_axes in seen), seen


def _texts_outside(fig) -> list[str]:
    """The titles, axis labels and legends of ``fig`` (drawn) that reach past the figure's edges."""
    W, H = fig.canvas.get_width_height()
    arts = [fig._suptitle] if fig._suptitle is not None else []
    arts += list(fig.legends)
    for a in fig.axes:
        if a.get_visible():
            arts += [a.title, a._left_title, a._right_title, a.xaxis.label, a.yaxis.label]
            arts += [a.get_legend()] if a.get_legend() is not None else []
    out = []
    for art in arts:
        if art is None or not art.get_visible() or (hasattr(art, "get_text") and not art.get_text()):
            continue
        b = art.get_window_extent()
        if b.x0 < -1 or b.y0 < -1 or b.x1 > W + 1 or b.y1 > H + 1:
            out.append(art.get_text()[:60] if hasattr(art, "get_text") else type(art).__name__)
    return out


@pytest.mark.slow
def test_learning_and_execution_figures_keep_their_texts_inside(setup, monkeypatch, tmp_path):
    """No title, label or legend is cut at a figure's edge (fig. 3-7's titles and fig. D's were): every
    figure of reproduce, on the runs it draws them from."""
    from impact_lfd import plots_learning, plots_refs

    p, demos, model, logs = setup
    logs = dict(logs)
    for sc, ctls in (("nominal", ("rs", "classical")), ("offset", ("rs",)), ("reversed", ("rs", "classical")),
                     ("lift_offset", ("rs",))):
        for c in ctls:
            logs[(sc, c, "mujoco")] = execution.run_execution(model, sc, c, "mujoco", p)[0]
    monkeypatch.setattr(figstyle, "DPI", 40)
    cut = {}

    def save(fig, out_dir, name):
        path = figstyle.save(fig, out_dir, name)          # draws the figure
        cut[name] = _texts_outside(fig)
        return path

    for module in (plots_learning, plots_exec):
        monkeypatch.setattr(module, "_save", save)
    monkeypatch.setattr(plots_refs, "_save", lambda fig, out_dir, name: [save(fig, out_dir, name)])
    for fn, args, kw in plots_learning.figure_jobs(model, demos, tmp_path):
        fn(*args, **kw)
    for fn, args, kw in plots_exec.figure_jobs(model, demos, logs, p, tmp_path):
        fn(*args, **kw)
    assert len(cut) >= 25 and {"fig3-7_common_instants.png", "figD-4_box_forces_mode1.png",
                                "fig4-16_snapshots_distributions_nominal.png",
                                "figC-3_refs_box_forces_mode1.png"} <= set(cut)
    assert {k: v for k, v in cut.items() if v} == {}


@pytest.mark.slow
def test_figure_jobs_are_picklable_and_in_the_order_of_plot_executions(setup, counted, tmp_path):
    p, demos, model, logs = setup
    jobs = plots_exec.figure_jobs(model, demos, logs, p, tmp_path / "jobs")
    jobs = pickle.loads(pickle.dumps(jobs))        # what a spawned worker receives
    from_jobs = [f for fn, args, kw in jobs for f in fn(*args, **kw)]
    direct = plots_exec.plot_executions(model, demos, logs, p, tmp_path / "direct")
    assert [f.name for f in from_jobs] == [f.name for f in direct]
    assert {f.name.split("_")[0] for f in direct} >= {"fig4-5", "fig4-6", "fig4-12", "peaking"}
