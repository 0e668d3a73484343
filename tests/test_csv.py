"""Demonstrations as CSV: export, import, and the bad data an importer meets (impact_lfd.csvio)."""

import numpy as np
import pytest

from impact_lfd.cli import main
from impact_lfd.csvio import COLUMNS, export_csv, import_csv
from impact_lfd.errors import InputError
from impact_lfd.params import Params


@pytest.fixture(scope="module")
def csv_text(seed0_demos, tmp_path_factory):
    p = tmp_path_factory.mktemp("csv") / "demos.csv"
    export_csv(seed0_demos, p)
    return p.read_text()


def test_round_trip_gives_the_same_logs_and_model(seed0_demos, seed0_model, csv_text, tmp_path):
    from impact_lfd.demos import task_statistics
    from impact_lfd.learning import learn

    p = tmp_path / "d.csv"
    p.write_text(csv_text)
    logs = import_csv(p)
    assert len(logs) == len(seed0_demos)
    for a, b in zip(logs, seed0_demos, strict=True):
        for k in ("t", "q", "qd", "u", "mode"):
            np.testing.assert_array_equal(getattr(a, k), getattr(b, k))
        np.testing.assert_array_equal(a.lambda_N[:, :2], b.lambda_N[:, :2])
        assert a.events == b.events and a.first_ee == b.first_ee and a.first_corner == b.first_corner
    m = learn(logs, Params(), provenance={"task": task_statistics(logs, Params())})
    for i in (0, 1):
        np.testing.assert_allclose(m.promps[i].mean_w, seed0_model.promps[i].mean_w, rtol=0, atol=1e-9)
        np.testing.assert_allclose(m.promps[i].cov_w, seed0_model.promps[i].cov_w, rtol=0, atol=1e-9)


def test_without_velocities_they_are_differentiated(seed0_demos, csv_text, tmp_path):
    lines = csv_text.splitlines()
    keep = len(COLUMNS) + 2                       # demo .. u_2y, lambda_N1, lambda_N2
    p = tmp_path / "nov.csv"
    p.write_text("\n".join(",".join(ln.split(",")[:keep]) for ln in lines) + "\n")
    logs = import_csv(p)
    err = np.abs(logs[0].qd - seed0_demos[0].qd)
    assert np.median(err[:, 3:]) < 1e-3          # the end effectors' central differences, away from the impacts
    assert all(np.isfinite(lg.events["placed"]) for lg in logs)


def _edit(csv_text, tmp_path, fn):
    lines = csv_text.splitlines()
    fn(lines)
    p = tmp_path / "bad.csv"
    p.write_text("\n".join(lines) + "\n")
    return p


@pytest.mark.parametrize("edit, what", [
    (lambda ls: ls.__setitem__(0, ls[0].replace("x_b,", "xb,")), "line 1: missing column(s) x_b"),
    (lambda ls: ls.__setitem__(5, ls[5].replace(ls[5].split(",")[3], "nan", 1)), "line 6, column y_b"),
    (lambda ls: ls.__setitem__(5, ls[5].replace(ls[5].split(",")[3], "abc", 1)), "is not a number"),
    (lambda ls: ls.__setitem__(5, ls[5] + ",1"), "line 6: 23 values"),
    (lambda ls: ls.__setitem__(6, ls[4]), "line 7, column t: time"),
    (lambda ls: ls.__delitem__(10), "line 11, column t: step"),
    (lambda ls: ls.__setitem__(3, "-1" + ls[3][1:]), "column demo"),
    (lambda ls: ls.__setitem__(0, ls[0] + ",x_1"), "appear twice"),
])
def test_bad_data_names_line_and_column(csv_text, tmp_path, edit, what):
    with pytest.raises(InputError, match=what.replace("(", r"\(").replace(")", r"\)")):
        import_csv(_edit(csv_text, tmp_path, edit))


def test_a_demonstration_without_both_impacts_is_refused(csv_text, tmp_path):
    lines = csv_text.splitlines()
    first = [ln for ln in lines[1:] if ln.startswith("0,")][:1200]     # demo 0 cut before the shelf
    p = tmp_path / "short.csv"
    p.write_text("\n".join([lines[0], *first]) + "\n")
    with pytest.raises(InputError, match="demo 0 .*no first_shelf_contact, placed"):
        import_csv(p)


def test_cli_export_import_learn(tmp_path, seed0_demos, capsys):
    from impact_lfd.demos import save_demos

    d = tmp_path / "d.npz"
    save_demos(d, seed0_demos, Params(), 0, "mujoco")
    assert main(["export-demos", str(d), "--out", str(tmp_path / "x.csv")]) == 0
    assert main(["export-demos", str(d), "--out", str(tmp_path / "x.csv")]) == 2       # needs --force
    assert main(["import-demos", str(tmp_path / "x.csv"), "--out", str(tmp_path / "y.npz")]) == 0
    assert main(["learn", str(tmp_path / "y.npz"), "--out", str(tmp_path / "m.npz")]) == 0
    capsys.readouterr()
    assert main(["import-demos", str(tmp_path / "none.csv"), "--out", str(tmp_path / "z.npz")]) == 2
    assert "no such file" in capsys.readouterr().err
