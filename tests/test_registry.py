"""Registries: an entry registered once is picked up everywhere; bad names list the valid ones."""

from dataclasses import dataclass, replace
from typing import ClassVar

import pytest

from impact_lfd.cli import build_parser, main
from impact_lfd.errors import InputError
from impact_lfd.registry import CONTROLLERS, DETECTORS, PLANTS, SCENARIOS
from impact_lfd.scenarios import Disturbed, Nominal


@dataclass(frozen=True)
class _Far(Nominal):
    name: ClassVar[str] = "test_far"


@pytest.fixture
def registered():
    SCENARIOS.register("test_far", _Far(), "a test scenario", tags=("reproduce",))
    CONTROLLERS.register("test_ctrl", CONTROLLERS.get("rs"), "a test controller")
    PLANTS.register("test_plant", PLANTS.get("mujoco"), "a test plant")
    yield
    for reg, n in ((SCENARIOS, "test_far"), (CONTROLLERS, "test_ctrl"), (PLANTS, "test_plant")):
        reg.unregister(n)


def _choices(command: str, option: str) -> list[str]:
    ap = build_parser()
    sub = next(a for a in ap._actions if a.dest == "command").choices[command]
    return list(next(a for a in sub._actions if option in a.option_strings).choices)


def test_a_registered_entry_reaches_the_cli_and_the_pipeline(registered):
    from impact_lfd.execution import CONTROLLERS as EXEC_CONTROLLERS
    from impact_lfd.execution import SCENARIOS as EXEC_SCENARIOS
    from impact_lfd.pipeline import executions_plan

    assert "test_far" in _choices("execute", "--scenario")
    assert "test_ctrl" in _choices("execute", "--controller")
    assert "test_plant" in _choices("execute", "--plant") and "test_plant" in _choices("demos", "--plant")
    assert "test_far" in EXEC_SCENARIOS and "test_ctrl" in EXEC_CONTROLLERS
    plan = executions_plan()
    assert ("test_far", "test_ctrl", "mujoco") in plan and ("test_far", "rs", "mujoco") in plan


def test_unregistered_entries_are_gone_again():
    assert "test_far" not in SCENARIOS and "test_ctrl" not in CONTROLLERS
    assert "test_far" not in _choices("execute", "--scenario")


def test_builtin_names():
    assert SCENARIOS.names("reproduce") == ["nominal", "offset", "disturbed", "reversed", "impact_timing_late",
                                           "impact_timing_early"]
    assert CONTROLLERS.names() == ["rs", "classical", "classical_interim"]
    assert PLANTS.names() == ["mujoco", "ode"] and DETECTORS.names() == ["contact", "observer", "jerk"]
    assert DETECTORS.names("kinematic") == ["observer", "jerk"]


@pytest.mark.parametrize("reg, what", [(SCENARIOS, "scenario"), (CONTROLLERS, "controller"), (PLANTS, "plant"),
                                       (DETECTORS, "detector")])
def test_unknown_name_lists_the_valid_ones(reg, what):
    with pytest.raises(InputError) as e:
        reg.get("nope")
    msg = str(e.value)
    assert f"unknown {what} 'nope'" in msg and all(n in msg for n in reg.names())


def test_duplicate_registration_is_refused():
    with pytest.raises(InputError, match="already registered"):
        SCENARIOS.register("nominal", Nominal())


def test_scenarios_hold_their_magnitudes():
    d = SCENARIOS.get("disturbed")
    assert isinstance(d, Disturbed) and d.push == 30.0
    stronger = replace(d, push=40.0)
    task = {"q0_mean": [0.4, 0.05, 0, 0.2, 0.05, 0.6, 0.05], "events_mean": {"first_ee_contact": 0.36}}
    f = stronger.setup(task).disturbance(0.31, None)
    assert f[0] == 40.0
    with pytest.raises(AttributeError):
        d.push = 1.0                                   # frozen


@pytest.mark.parametrize("argv, needle", [
    (["execute", "m.npz", "--scenario", "nope"], "invalid choice: 'nope'"),
    (["execute", "m.npz", "--controller", "classical_no_interim"], "invalid choice: 'classical_no_interim'"),
    (["demos", "--plant", "bullet"], "invalid choice: 'bullet'"),
    (["execute", "m.npz", "--solver", "cplexx"], "unknown QP solver 'cplexx'; valid solvers: piqp, daqp"),
])
def test_cli_bad_names_give_one_line_with_the_valid_ones(argv, needle, capsys):
    rc = main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and needle in err[0]
