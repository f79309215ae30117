"""Inverse edit: say what the object should look like, and solve for the edits that do it.

The user gives targets: images of how the object should look (:class:`Target`, from one or
several cameras, optionally under other light directions, rendered by the product or
elsewhere, optionally masked) or strokes painted in image space (:class:`Strokes`:
"highlight here", "darker here"). :func:`solve` finds a few edits (drags, scale and rotate
operators: :data:`SOLVABLE`) whose render matches them, by gradient descent through
``mi.render``. The result is an ordinary edit stack, pushed onto the session (undo, save,
refine by hand in the editor), and a :class:`Result` that says what is left unmatched.

One concept per module:

- :mod:`.targets`: :class:`Target`, :class:`Strokes`, checked and prepared as views with
  their losses;
- :mod:`.images`: blur, coverage, PSNR, highlight masks;
- :mod:`.unknowns`: the solvable edit kinds as parameters (register a new one with
  :func:`solvable`);
- :mod:`.residual`: where the render differs from the targets, for where edits begin;
- :mod:`.problem`: how the edits reach the renderer per surface kind (meshes, Mitsuba's
  analytic sphere) and the chain rule back to the parameters;
- :mod:`.solver`: the schedule (global step, several starts, coarse to fine, how many);
- :mod:`.report`: :class:`Result`, the residual picture and the loss plot.
"""

from .images import blur, coverage, highlight, iou, psnr
from .report import Result, ViewReport, write_loss_plot
from .solver import MAX_AUTO, MIN_GAIN, SIGMAS, solve
from .targets import Strokes, Target
from .unknowns import RADII, RADIUS_FACTORS, SOLVABLE, Unknown, solvable

__all__ = [
    "MAX_AUTO",
    "MIN_GAIN",
    "RADII",
    "RADIUS_FACTORS",
    "SIGMAS",
    "SOLVABLE",
    "Result",
    "Strokes",
    "Target",
    "Unknown",
    "ViewReport",
    "blur",
    "coverage",
    "highlight",
    "iou",
    "psnr",
    "solvable",
    "solve",
    "write_loss_plot",
]
