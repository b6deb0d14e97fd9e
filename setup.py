"""Build hook: ship the top-level ``conf/`` and ``data/reference/`` inside the wheel.

The source of the configurations and reference values stays at the top of the repository
(``conf/``, ``data/reference/``); the build copies them to ``pipeline/conf`` and
``pipeline/data/reference`` of the installed package, where :mod:`pipeline.compose` finds
them (Hydra's search path) when there is no source tree.  Everything else is in pyproject.toml.
"""

import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

HERE = Path(__file__).resolve().parent
SHIPPED = {"conf": "pipeline/conf", "data/reference": "pipeline/data/reference"}


class BuildPyWithConf(build_py):
    def run(self):
        super().run()
        if getattr(self, "editable_mode", False):
            return  # an editable install reads the source tree's conf/ and data/ directly
        for src, dst in SHIPPED.items():
            target = Path(self.build_lib) / dst
            if target.exists():
                shutil.rmtree(target)
            shutil.copytree(HERE / src, target, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))


setup(cmdclass={"build_py": BuildPyWithConf})
