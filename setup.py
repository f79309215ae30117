"""Ship ``mi_shadeedit.pth`` at the top of site-packages (everything else is in pyproject.toml).

The .pth line runs ``mi_shadeedit/_llvm.py``'s ``startup()`` when Python starts, so Dr.Jit finds
a working libLLVM even when ``mitsuba`` is imported before ``mi_shadeedit``.
"""

import os

from setuptools import setup
from setuptools.command.build_py import build_py

PTH = "mi_shadeedit.pth"


class BuildPyWithPth(build_py):
    """``build_py`` that also puts the start-up hook at the root of the wheel."""

    def run(self):
        super().run()
        self.copy_file(os.path.join("mi_shadeedit", PTH), os.path.join(self.build_lib, PTH))

    def get_outputs(self, include_bytecode=1):
        return [*super().get_outputs(include_bytecode), os.path.join(self.build_lib, PTH)]


setup(cmdclass={"build_py": BuildPyWithPth})
