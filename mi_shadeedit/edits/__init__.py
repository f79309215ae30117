"""Edits layer: edit records, kernels, composition, the host and Dr.Jit lookups, edit files.

Modules import one way: ``weights`` and ``base`` (the Edit interface) first, the kinds
(``drag``, ``operators``) on them, then ``evaluate`` (which knows no kind), ``files`` and
``stack``; ``lattice`` and ``field`` the lookup as the renderer shows it; ``analytic`` is the
per-shading-point form for analytic shapes.
"""

from .base import DISTANCES, EDIT_KINDS, SURFACE_TOLERANCE, Edit, edit_from_dict, snap_edits
from .drag import DEFAULT_RADIUS_FACTOR, Drag
from .evaluate import MODES
from .field import LookupField
from .files import EDIT_FILE_VERSION, EditFile
from .operators import OPERATORS, Operator, Rotate, Scale, Split, Square
from .stack import Edits, load_edits
from .weights import KERNELS, inverse, wendland

__all__ = [
    "DEFAULT_RADIUS_FACTOR",
    "DISTANCES",
    "EDIT_FILE_VERSION",
    "EDIT_KINDS",
    "KERNELS",
    "MODES",
    "OPERATORS",
    "SURFACE_TOLERANCE",
    "Drag",
    "Edit",
    "EditFile",
    "Edits",
    "LookupField",
    "Operator",
    "Rotate",
    "Scale",
    "Split",
    "Square",
    "edit_from_dict",
    "inverse",
    "load_edits",
    "snap_edits",
    "wendland",
]
