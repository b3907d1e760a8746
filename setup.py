"""The build step that pyproject.toml cannot declare: the robots' URDFs live in the
top-level ``robots/`` folder (their source) and ship inside the package as
``tocopt/robots/`` (where :func:`tocopt.problem.paper_cases.robot_file` finds them in a wheel)."""

import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

ROBOTS = Path(__file__).resolve().parent / "robots"


class BuildPyWithRobots(build_py):
    def run(self):
        super().run()
        target = Path(self.build_lib) / "tocopt" / "robots"
        target.mkdir(parents=True, exist_ok=True)
        for urdf in sorted(ROBOTS.glob("*.urdf")):
            shutil.copy2(urdf, target / urdf.name)


setup(cmdclass={"build_py": BuildPyWithRobots})
