"""mi_shadeedit: interactive shading editing (Iwasaki, Dobashi, Yamamoto) as a Mitsuba 3 plugin.

Importing the package first points Dr.Jit at a working libLLVM (see ``_llvm``), then loads
Dr.Jit and Mitsuba. Usage::

    import mi_shadeedit as se
    s = se.Session("sphere")            # a bundled scene, or the path of any Mitsuba scene
    s.drag(source=(0.3, -0.8, 0.5), target=(0.5, -0.7, 0.5), radius=0.6)
    image = s.render(spp=16)
"""

from . import _llvm
from .errors import ShadeEditError

_llvm.configure_or_defer()

from .edits import Drag, Edits, load_edits  # noqa: E402
from .geometry import Sphere, Surface, SurfacePoints, VertexMap  # noqa: E402
from .variant import set_variant  # noqa: E402


def register(variant: str | None = None) -> str:
    """Activate a variant (default ``llvm_ad_rgb``) and register the ``shadeedit`` BSDF in it."""
    name = set_variant(variant)
    from .bsdf import register as _register  # the plugin class needs an active variant

    _register()
    return name

__version__ = "0.1.0"


def __getattr__(name):
    # Session pulls in the plugin and the scene machinery: load it on first use.
    if name == "Session":
        from .session import Session

        return Session
    if name == "Editor":  # the Jupyter editor: needs the `editor` extra (anywidget)
        from .errors import MissingExtra, MissingExtraAttribute

        try:
            from .widget import Editor
        except MissingExtra as e:
            raise MissingExtraAttribute(str(e)) from None
        return Editor
    if name == "write_image":
        from .fileio import write_image

        return write_image
    if name in ("load_file", "load_dict"):
        from . import loading

        return getattr(loading, name)
    if name == "bundled_scene":
        from .scenes_path import bundled_scene

        return bundled_scene
    if name == "MeshSurface":
        from .geometry.mesh import MeshSurface

        return MeshSurface
    raise AttributeError(name)


__all__ = [
    "Drag",
    "Edits",
    "MeshSurface",
    "Session",
    "ShadeEditError",
    "Sphere",
    "Surface",
    "SurfacePoints",
    "VertexMap",
    "bundled_scene",
    "load_dict",
    "load_edits",
    "load_file",
    "register",
    "set_variant",
    "write_image",
]
