"""Ships every preset in ``models/*.toml`` inside the package (``tscdl_bayes/models/``), so a wheel install finds
them; everything else about the build is in pyproject.toml. A checkout (editable install, PYTHONPATH) reads
``models/`` itself (``tscdl_bayes.config.models_dir``)."""

from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

HERE = Path(__file__).resolve().parent


class build_py_with_presets(build_py):
    def run(self):
        super().run()
        dest = Path(self.build_lib) / "tscdl_bayes" / "models"
        self.mkpath(str(dest))
        for preset in sorted((HERE / "models").glob("*.toml")):
            self.copy_file(str(preset), str(dest / preset.name))


setup(cmdclass={"build_py": build_py_with_presets})
