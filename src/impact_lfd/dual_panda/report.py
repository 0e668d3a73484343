"""The report of ``reproduce --task dual_panda``: ``DIR/report.md`` and ``DIR/report.html``
(:func:`impact_lfd.report_html.to_html`), every number from the summary.

Sections (:data:`SECTIONS`): the header, the headline (RS against both baselines), the demonstrations,
the per-scenario executions, the figures with their captions, the videos, the wall times; and, after the
executions, :data:`BROUGHT_IN` when ``reproduce --ablation`` / ``--sweep`` brought their results in.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

__all__ = ["SECTIONS", "BROUGHT_IN", "report_markdown", "write_report"]

SECTIONS = ("Headline", "Demonstrations and learning", "Executions per scenario", "Figures", "Videos",
            "Wall times")
#: the sections of results brought in with ``reproduce --ablation`` and ``--sweep`` (after the executions)
BROUGHT_IN = ("Ablation of the chosen settings", "Robustness sweep")
DASH = "–"


def _f(x, fmt: str = ".3g") -> str:
    return DASH if x is None else format(x, fmt)


def _table(header: list[str], rows: list[list[str]]) -> str:
    return "\n".join(["| " + " | ".join(header) + " |", "| " + " | ".join("---" for _ in header) + " |"]
                     + ["| " + " | ".join(r) + " |" for r in rows])


def _why(reason) -> str:
    """A failure's reason up to the time stamp (the table stays narrow; the summary has it whole)."""
    return str(reason).split(" at t =")[0] if reason else DASH


def _failures(failed: dict[str, str]) -> str:
    """The failed scenarios grouped by reason: "reason (scenario, scenario); ..."."""
    by: dict[str, list[str]] = {}
    for sc, r in failed.items():
        by.setdefault(_why(r), []).append(sc)
    return "; ".join(f"{r} ({', '.join(scs)})" for r, scs in by.items()) or DASH


def header_section(s: dict[str, Any]) -> list[str]:
    badge = "**COMPLETE**" if s.get("complete") else "**INCOMPLETE** (a stage failed or the run was cut short)"
    la = s.get("load_average") or {}
    L = ["# impact-lfd reproduction: the dual-Panda task\n",
         f"{badge}. Seed {s.get('seed')}, impact-lfd {s.get('package_version')}; wall time "
         f"{_f((s.get('wall_time_s') or {}).get('total'), '.0f')} s on {la.get('cores')} cores (load average "
         f"{_f((la.get('start') or [None])[0], '.1f')} at the start, {_f((la.get('end') or [None])[0], '.1f')} at "
         "the end). Every number below is read from `summary.json` beside this report.\n"]
    if s.get("stages_failed"):
        L.append("**Failed stages:** " + "; ".join(f"`{k}`: {v}" for k, v in s["stages_failed"].items()) + "\n")
    return L


def headline_section(s: dict[str, Any]) -> list[str]:
    h = s.get("headline") or {}
    L = ["## Headline\n"]
    if not h:
        return L + ["No executions recorded.\n"]
    L.append("RS (reference spreading: the extended reference of the detected mode, impact-aware phases) "
             "against the time-indexed `classical_interim` (the same phases) and the textbook `classical` "
             "(the time-indexed reference fed back through both impacts), over the scenarios of this run, "
             "with the task's torque-rate limit on:\n")
    rows = []
    for c, m in h.items():
        rows.append([f"`{c}`", f"{m['success']}/{m['runs']}", _f(m["peak_torque_rate_max_Nm_per_ms"], ".3f"),
                     _f(m["peak_torque_at_switches_max_Nm"]), _f(m["peak_velocity_error_near_impacts_median_mps"]),
                     _f(m["peak_velocity_error_near_impacts_max_mps"]),
                     _failures(m["failed"])])
    L.append(_table(["controller", "placed", "peak torque rate, max [N m/ms]", "peak torque at the switches, "
                     "max [N m]", "peak velocity error near events, median [m/s]", "… max [m/s]", "failures"],
                    rows) + "\n")
    extra = (s.get("executions_extra") or {}).get("nominal_classical_no_limit")
    if extra:
        L.append("The textbook `classical` on the nominal scenario without the torque-rate limit: "
                 f"{'placed' if extra['success'] else 'FAIL (' + _why(extra['reason']) + ')'}, peak torque rate "
                 f"{_f(extra.get('peak_torque_rate_Nm_per_ms'), '.3f')} N m/ms, peak torque at the switches "
                 f"{_f(extra.get('peak_torque_at_switches_Nm'))} N m, peak velocity error near events "
                 f"{_f(extra.get('peak_velocity_error_near_impacts_mps'))} m/s.\n")
    return L


def demos_section(s: dict[str, Any]) -> list[str]:
    d = s.get("demos") or []
    m = s.get("model") or {}
    L = ["## Demonstrations and learning\n",
         f"{sum(x['success'] for x in d)}/{len(d)} noisy scripted demonstrations placed the box (`demos.npz`). "
         "The learned model (`model.npz`): the free-motion ProMP on "
         f"{_rng(m.get('free_domain_s'))} s, the lifting ProMP on {_rng(m.get('lift_domain_s'))} s (both "
         f"extended past the demonstrated events), the time-indexed ProMP on {_rng(m.get('classical_domain_s'))} "
         "s.\n"]
    if d:
        ev = list(d[0]["events"])
        L.append(_table(["demo", "placed"] + [f"{e} [s]" for e in ev],
                        [[str(k), "yes" if x["success"] else f"no: {x['reason']}"]
                         + [_f(x["events"].get(e), ".3f") for e in ev] for k, x in enumerate(d)]) + "\n")
    return L


def _rng(v) -> str:
    return DASH if not v else f"[{v[0]:.3f}, {v[1]:.3f}]"


def _gap(times) -> str:
    if not times or None in times:
        return DASH
    return f"{1e3 * abs(times[0] - times[1]):.0f} ms"


def executions_section(s: dict[str, Any]) -> list[str]:
    ex = s.get("executions") or {}
    L = ["## Executions per scenario\n",
         "Each run's log and metrics are in `runs/<scenario>_<controller>.npz` / `.json`. Peak velocity "
         "error: the largest fed-back velocity error within the near-impact window of any event; min f_N: the "
         "smaller plate's normal force after the force ramp while held; slip: the plates' drift in the box "
         "frame while held; placement error: the final box (x, y) against the demonstrations' mean.\n"]
    rows = []
    for sc, d in ex.items():
        for c, m in d.items():
            rows.append([sc, f"`{c}`", "yes" if m["success"] else f"no: {_why(m['reason'])}",
                         f"{m.get('first_plate') or DASH} ({_gap(m.get('plate_contact_times'))})",
                         f"{m.get('first_edge') or DASH} ({_gap(m.get('edge_contact_times'))})",
                         _f(m.get("peak_torque_rate_Nm_per_ms"), ".3f"), _f(m.get("peak_torque_at_switches_Nm")),
                         _f(m.get("peak_velocity_error_near_impacts_mps")),
                         _f(m.get("min_normal_force_after_ramp_N")), _f(m.get("slip_mm")),
                         _f(m.get("placement_error_mm"))])
    L.append(_table(["scenario", "controller", "placed", "first plate (gap)", "first bottom half (gap)",
                     "peak torque rate [N m/ms]", "peak torque at switches [N m]",
                     "peak velocity error near events [m/s]", "min f_N after ramp [N]", "slip [mm]",
                     "placement error [mm]"], rows) + "\n")
    desc = {sc: next(iter(d.values())).get("scenario_description") for sc, d in ex.items() if d}
    L.append("; ".join(f"**{sc}**: {v}" for sc, v in desc.items() if v) + ".\n")
    return L


def figures_section(s: dict[str, Any]) -> list[str]:
    figs = s.get("figures") or []
    L = ["## Figures\n"]
    if not figs:
        return L + [f"None drawn{' (the figures stage failed)' if 'figures' in s.get('stages_failed', {}) else ''}.\n"]
    for f in figs:
        L.append(f"![{f['name']}]({Path(f['path']).as_posix()})\n\n*Figure `{f['name']}`.* {f['caption']}\n")
    return L


def videos_section(s: dict[str, Any]) -> list[str]:
    v = s.get("videos") or {}
    L = ["## Videos\n"]
    if "error" in v:
        return L + [f"Not rendered: {v['error']}\n"]
    if "skipped" in v:
        return L + [f"Not rendered ({v['skipped']}).\n"]
    if v.get("note"):
        L.append(v["note"] + "\n")
    for name, info in (v.get("files") or {}).items():
        if "path" in info:
            L.append(f"* [{name}]({Path(info['path']).as_posix()}): {info.get('caption', '')} "
                     f"({info.get('width')}x{info.get('height')}, {info.get('frames')} frames decoded, "
                     f"{info.get('expected_frames')} rendered)")
        else:
            L.append(f"* {name}: failed ({info.get('error')})")
    L.append("")
    return L


def wall_times_section(s: dict[str, Any]) -> list[str]:
    w = s.get("wall_time_s") or {}
    return ["## Wall times\n", _table(["stage", "wall time [s]"], [[k, f"{v:.1f}"] for k, v in w.items()]) + "\n"]


def ablation_section(s: dict[str, Any]) -> list[str]:
    """The ablation brought in with ``reproduce --task dual_panda --ablation``: its table and figure, and any
    default it reports that is not this run's."""
    a = s.get("ablation")
    if not a:
        return []
    from impact_lfd.results import dual_panda_ablation

    L = [f"## {BROUGHT_IN[0]}\n",
         f"`impact-lfd ablate --task dual_panda` over seeds {', '.join(map(str, a['seeds']))} and the scenarios "
         f"{', '.join(f'`{sc}`' for sc in a['scenarios'])} (brought in with `--ablation`, not run by this "
         "reproduce): each setting over its grid, the others at their defaults (★).\n",
         dual_panda_ablation({"dual_panda_ablation": a})]
    if a.get("chosen_differs"):
        L.append("**The ablation's defaults differ from this run's:** "
                 + "; ".join(f"{k}: ablation {v[0]}, this run {v[1]}" for k, v in a["chosen_differs"].items()) + "\n")
    for f in s.get("figures_ablation") or []:
        L.append(f"![ablation]({Path(f).as_posix()})\n")
    return L


def sweep_section(s: dict[str, Any]) -> list[str]:
    """The robustness sweep brought in with ``reproduce --task dual_panda --sweep``: its table, whether it ran
    on this run's model, and its figures."""
    g = s.get("sweep")
    if not g:
        return []
    from impact_lfd.results import dual_panda_robustness

    L = [f"## {BROUGHT_IN[1]}\n",
         "`impact-lfd sweep --task dual_panda` (brought in with `--sweep`, not run by this reproduce), "
         + ("on this run's model.\n" if g.get("same_model") else
            "on **another model** than this run's (its SHA-256 differs), so its numbers are that model's.\n"),
         dual_panda_robustness({"dual_panda_sweep": g})]
    for f in s.get("figures_sweep") or []:
        L.append(f"![{Path(f).stem}]({Path(f).as_posix()})\n")
    return L


def report_markdown(s: dict[str, Any]) -> str:
    L = (header_section(s) + headline_section(s) + demos_section(s) + executions_section(s) + ablation_section(s)
         + sweep_section(s) + figures_section(s) + videos_section(s) + wall_times_section(s))
    return "\n".join(L) + "\n"


def write_report(path, summary: dict[str, Any]) -> Path:
    """Write the Markdown report to ``path`` and the self-contained HTML beside it; returns ``path``."""
    from impact_lfd.report_html import to_html

    path = Path(path)
    text = report_markdown(summary)
    path.write_text(text)
    path.with_suffix(".html").write_text(to_html(text, path.parent, title="impact-lfd: the dual-Panda task"))
    return path
