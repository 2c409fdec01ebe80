"""The wheel carries the data the toolbox loads (toolbox.resources): the
top-level models/ and studies/ (scenarios, specs, the tuning objective) are
copied into toolbox/_data/ when the package is built. Everything else is
in pyproject.toml."""
import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

DATA = (("models", "**/*.toml"), ("studies", "scenarios/*.toml"),
        ("studies", "specs/*.toml"), ("studies", "specs/*.csv"), ("studies", "loops/*.toml"),
        ("studies", "tune.toml"),
        ("studies", "montecarlo.toml"))


class BuildWithData(build_py):
    def run(self):
        super().run()
        root = Path(__file__).resolve().parent
        dest = Path(self.build_lib) / "toolbox" / "_data"
        for folder, pattern in DATA:
            for f in sorted((root / folder).glob(pattern)):
                target = dest / folder / f.relative_to(root / folder)
                target.parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(f, target)


setup(cmdclass={"build_py": BuildWithData})
