"""Ship two start-up hooks at the top of site-packages (everything else is in pyproject.toml).

- ``mi_shadeedit.pth`` runs ``mi_shadeedit/_llvm.py``'s ``startup()`` when Python starts, so
  Dr.Jit finds a working libLLVM even when ``mitsuba`` is imported before ``mi_shadeedit``.
- ``_0_shadeedit_interrupt.pth`` gives the ``shadeedit`` command (and no other program) its
  Ctrl-C handler while Python is still starting: one line, exit status 130, instead of a
  traceback or a ``Fatal Python error`` from an import cut short. Its name sorts before the
  other hooks (setuptools' ``__editable__`` one takes tens of milliseconds), so it is in place
  about 20 ms after the command starts. Editable installs get this one too.
"""

import os

from setuptools import setup
from setuptools.command.build_py import build_py

PTH = "mi_shadeedit.pth"
INTERRUPT_PTH = "_0_shadeedit_interrupt.pth"


class BuildPyWithPth(build_py):
    """``build_py`` that also puts the start-up hooks at the root of the wheel."""

    def run(self):
        super().run()
        self.copy_file(os.path.join("mi_shadeedit", PTH), os.path.join(self.build_lib, PTH))
        self.copy_file(os.path.join("mi_shadeedit", INTERRUPT_PTH),
                       os.path.join(self._wheel_root(), INTERRUPT_PTH))

    def _wheel_root(self) -> str:
        # An editable build ignores build_lib; its wheel is made from install's install_lib.
        if getattr(self, "editable_mode", False):
            return self.get_finalized_command("install").install_lib
        return self.build_lib

    def get_outputs(self, include_bytecode=1):
        extra = [os.path.join(self.build_lib, PTH)]
        if not getattr(self, "editable_mode", False):
            extra.append(os.path.join(self.build_lib, INTERRUPT_PTH))
        return [*super().get_outputs(include_bytecode), *extra]


setup(cmdclass={"build_py": BuildPyWithPth})
