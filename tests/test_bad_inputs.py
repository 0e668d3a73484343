"""Every bad input of docs/results/bad_inputs.json (the README's table) still gives its one line and exit code 2."""

import importlib.util
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CASES = json.loads((ROOT / "docs" / "results" / "bad_inputs.json").read_text())["cases"]


def _script():
    spec = importlib.util.spec_from_file_location("bad_inputs", ROOT / "scripts" / "bad_inputs.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def env(tmp_path_factory):
    mod = _script()
    tmp = tmp_path_factory.mktemp("bad")
    mod.make_files(tmp)
    return mod, tmp


def test_the_table_covers_every_case_of_the_script_and_at_least_40():
    mod = _script()
    assert [c["argv"] for c in CASES] == [argv for _, argv in mod.CASES]
    assert len(CASES) >= 40
    commands = {c["argv"][0] for c in CASES if c["argv"]}
    assert commands >= {"demos", "learn", "execute", "reproduce", "validate", "ablate", "bench", "detect-eval",
                        "export-demos", "import-demos", "view", "export-model"}


@pytest.mark.parametrize("case", CASES, ids=[c["what"] for c in CASES])
def test_bad_input_gives_its_one_line_and_exit_2(env, case):
    mod, tmp = env
    code, lines = mod.run_case(case["argv"], tmp)
    assert code == 2 and len(lines) == 1, lines
    assert lines[0].startswith("impact-lfd: error: ")
    assert lines[0] == case["message"]
