"""Packaging hook: copy the top-level ``assets/`` into the wheel as ``impact_lfd/assets``.

An editable install finds ``assets/`` beside ``src/`` (see
``impact_lfd.model.assets_dir``); a wheel carries its own copy.
"""

import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py


class BuildPyWithAssets(build_py):
    def run(self):
        super().run()
        if self.editable_mode:
            return
        src = Path(__file__).resolve().parent / "assets"
        dst = Path(self.build_lib) / "impact_lfd" / "assets"
        if src.is_dir():
            shutil.copytree(src, dst, dirs_exist_ok=True)


setup(cmdclass={"build_py": BuildPyWithAssets})
