"""Packaging: a non-editable wheel carries the assets and works on its own; licence and citation files."""

import importlib.util
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _setuptools_at_least(major: int) -> bool:
    import setuptools

    return int(setuptools.__version__.split(".")[0]) >= major


def test_licence_and_citation():
    assert "MIT License" in (ROOT / "LICENSE").read_text()
    cff = (ROOT / "CITATION.cff").read_text()
    assert "cff-version" in cff and "Impact-Aware Learning from Demonstration" in cff and "de Zwart" in cff


@pytest.mark.slow
def test_the_wheel_carries_the_assets_and_builds_the_model(tmp_path):
    # the build backend of pyproject.toml (setuptools >= 68 and wheel) from the environment when it has
    # them, else from the package index (pip's build isolation)
    have = all(importlib.util.find_spec(m) is not None for m in ("setuptools", "wheel"))
    isolation = ["--no-build-isolation"] if have and _setuptools_at_least(68) else []
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", *isolation, "-q", "-w", str(tmp_path),
                        str(ROOT)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    (wheel,) = tmp_path.glob("impact_lfd-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    assert "impact_lfd/assets/box_shelf.xml" in names and "impact_lfd/py.typed" in names
    assert "impact_lfd/impact_lfd.mplstyle" in names
    assert "impact_lfd/assets/franka_emika_panda/panda.xml" in names                 # the dual-arm task's model
    assert "impact_lfd/assets/franka_emika_panda/LICENSE" in names
    target = tmp_path / "site"
    r = subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(target),
                        str(wheel)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    code = ("import impact_lfd, impact_lfd.model as m; from impact_lfd.params import Params; "
            "mdl = m.build_model(Params()); print(impact_lfd.__file__); print(m.assets_dir()); print(mdl.nq)")
    env = {**os.environ, "PYTHONPATH": str(target)}
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=tmp_path,
                       timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    file, assets, nq = r.stdout.split()
    assert file.startswith(str(target)) and assets.startswith(str(target)) and int(nq) == 7


#: distribution name -> the module it provides, where they differ
_MODULE = {"dm-control": "dm_control", "imageio-ffmpeg": "imageio_ffmpeg", "Pillow": "PIL"}


def test_every_dependency_is_used_and_mujoco_is_the_tested_version():
    import re
    import tomllib

    import mujoco

    deps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    names = [re.split(r"[<>=!~ ]", d, maxsplit=1)[0] for d in deps]
    src = "\n".join(p.read_text() for p in (ROOT / "src").rglob("*.py"))
    for n in names:
        mod = _MODULE.get(n, n.replace("-", "_"))
        assert re.search(rf"^\s*(import|from) {mod}\b", src, re.M), f"dependency {n} is never imported"
    spec = next(d for d in deps if d.startswith("mujoco"))
    assert int(mujoco.__version__.split(".")[0]) == int(re.search(r">=(\d+)", spec).group(1))
