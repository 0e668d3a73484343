"""Property-based fuzzing (hypothesis, 200 examples each): what untrusted input can do is raise a typed error.

* the loaders: random bytes and valid-looking archives -> DataFileError or a loaded object;
* the parameter parser (--set): any text -> InputError or valid Params;
* the CSV importer: random tables -> InputError or logs;
* the ProMP fit: random data -> a fit with finite numbers, or LearningError; never NaN;
* the mode tracker: random contact sequences -> the modes advance in order and no event repeats.
"""

from __future__ import annotations

import io
import json
import math
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

import impact_lfd as il
from impact_lfd.errors import DataFileError, InputError, LearningError
from impact_lfd.log import MODES
from impact_lfd.params import Params

FUZZ = settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                        HealthCheck.too_slow])


@FUZZ
@given(st.binary(max_size=512))
def test_loading_random_bytes_raises_data_file_error(tmp_path, data):
    p = tmp_path / "x.npz"
    p.write_bytes(data)
    with pytest.raises(DataFileError):
        il.load(p)


_KINDS = st.sampled_from(["demonstrations", "learned_model", "execution", "other", ""])
_HEADER = st.fixed_dictionaries({"kind": _KINDS, "schema_version": st.integers(0, 3)},
                                optional={"rollouts": st.lists(st.dictionaries(st.text(max_size=5),
                                                                               st.integers(), max_size=3),
                                                               max_size=3),
                                          "params": st.dictionaries(st.text(max_size=8), st.integers(), max_size=2)})


@FUZZ
@example(header={"kind": "demonstrations", "schema_version": 1, "rollouts": [], "params": {"": 0}}, arrays={})
@given(header=_HEADER, arrays=st.dictionaries(st.sampled_from(["d0_t", "d0_q", "mean_w", "x"]),
                                              st.integers(0, 4), max_size=3))
def test_valid_looking_archives_load_or_raise_data_file_error(tmp_path, header, arrays):
    p = tmp_path / "x.npz"
    buf = io.BytesIO()
    np.savez(buf, __header__=np.array(json.dumps(header)), **{k: np.zeros(n) for k, n in arrays.items()})
    p.write_bytes(buf.getvalue())
    try:
        il.load(p)
    except DataFileError:
        pass


_SECTIONS = st.sampled_from(["model", "departures", "sim", "controller", "promp", "demo", "detector", "conditioning",
                             "x", ""])
_KEYS = st.sampled_from(["kp", "kd", "dt", "Z", "h", "t_fw", "loop_point", "m_b", "mu_w", "ee_q0", "nope", ""])
_VALUES = st.one_of(st.text(max_size=12), st.floats(allow_nan=True).map(repr), st.integers(-5, 5).map(str),
                    st.lists(st.floats(-3, 3), max_size=5).map(json.dumps))


@FUZZ
@given(st.one_of(st.builds(lambda s, k, v: f"{s}.{k}={v}", _SECTIONS, _KEYS, _VALUES), st.text(max_size=30)))
def test_the_parameter_parser_accepts_or_says_why(item):
    from impact_lfd.config import apply_overrides

    try:
        p = apply_overrides(Params(), [item])
    except InputError as e:
        assert str(e).startswith("--set ") and "\n" not in str(e)
    else:
        assert isinstance(p, Params)


_HEAD = "demo,t,x_b,y_b,theta_b,x_1,y_1,x_2,y_2,u_1x,u_1y,u_2x,u_2y"
_CELL = st.one_of(st.floats(-2, 2).map(repr), st.sampled_from(["nan", "", "x", "1e400", "-0"]),
                  st.integers(0, 3).map(str))


@FUZZ
@given(header=st.one_of(st.just(_HEAD), st.text(max_size=40)),
       rows=st.lists(st.lists(_CELL, min_size=11, max_size=15), max_size=12))
def test_the_csv_importer_imports_or_names_the_problem(tmp_path, header, rows):
    from impact_lfd.csvio import import_csv

    p = tmp_path / "x.csv"
    p.write_text(header + "\n" + "\n".join(",".join(r) for r in rows) + "\n")
    try:
        logs = import_csv(p)
    except InputError as e:
        assert "\n" not in str(e)
    else:
        assert all(np.all(np.isfinite(lg.q)) for lg in logs)


@FUZZ
@given(n_demos=st.integers(1, 3), n=st.integers(0, 40), Z=st.integers(1, 12), h=st.floats(1e-6, 1.0),
       scale=st.sampled_from([0.0, 1.0, 1e6, 1e-12]), seed=st.integers(0, 2**16), nan=st.booleans())
def test_the_promp_fit_fits_or_raises(n_demos, n, Z, h, scale, seed, nan):
    from impact_lfd.promp import ProMP

    rng = np.random.default_rng(seed)
    ts = [np.sort(rng.uniform(0.0, 1.0, n)) for _ in range(n_demos)]
    xis = [scale * rng.standard_normal((n, 2)) for _ in range(n_demos)]
    if nan and n:
        xis[0][rng.integers(n), 0] = np.nan
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            pm = ProMP.fit(ts, xis, Z=Z, h=h, t_bw=0.0, t_fw=1.0, names=("a", "b"))
    except LearningError:
        return
    tt = np.linspace(0.0, 1.0, 7)
    assert np.all(np.isfinite(pm.mean_w)) and np.all(np.isfinite(pm.mean(tt))) and np.all(np.isfinite(pm.var(tt)))


@FUZZ
@given(st.lists(st.tuples(st.floats(-1e-3, 1e-3), st.floats(-1e-3, 1e-3), st.floats(-1e-3, 1e-3),
                          st.floats(-1e-3, 1e-3), st.booleans(), st.booleans()), max_size=150))
def test_the_mode_tracker_advances_in_order_and_no_event_repeats(seq):
    from impact_lfd.modes import ModeTracker

    tr = ModeTracker(Params())
    seen, order, fired = [], {m: k for k, m in enumerate(MODES)}, {}
    for k, (d1, d2, d3, d4, s3, s4) in enumerate(seq):
        t = k * 1e-3
        before = dict(tr.events)
        mode = tr.update_flags(t, [d1, d2, d3, d4], [False, False, s3, s4])
        seen.append(order[mode])
        for e, v in tr.events.items():
            if math.isfinite(v) and not math.isfinite(before[e]):
                assert e not in fired                       # an event fires once
                fired[e] = t
            elif math.isfinite(before[e]):
                assert v == before[e]                       # and never moves
    assert seen == sorted(seen)                             # forward transitions only
    assert all(b - a <= 1 for a, b in zip(seen, seen[1:], strict=False))   # one mode at a time


def test_a_log_of_the_wrong_shape_is_refused(tmp_path, seed0_demos):
    from impact_lfd.log import save_rollouts

    lg = seed0_demos[0]
    import dataclasses

    bad = dataclasses.replace(lg, q=lg.q[:, :6])
    save_rollouts(tmp_path / "x.npz", [bad])
    with pytest.raises(DataFileError, match=r"q has shape \(\d+, 6\), expected"):
        il.load(tmp_path / "x.npz")
