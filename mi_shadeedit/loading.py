"""Loading Mitsuba scenes for editing: serially, one shape per object, each shape's transform.

Three things differ from a plain ``mi.load_file``:

- **Serial.** Mitsuba loads plugins on a thread pool by default; a Python plugin then runs its
  constructor on a worker thread while the loader works on others, which crashed the
  interpreter on a CI machine (mitsuba3#457 is the same family).
- **No mesh merging.** Mitsuba's optimiser merges meshes that share a material into one shape;
  each object must stay a shape of its own to have its own edits.
- **Names and transforms.** Every shape gets an id (its own, else its file's stem, else its
  plugin name, made unique), and its ``to_world`` is recorded before Mitsuba bakes it into
  the vertices: edits live in the shape's own (object) coordinates and follow it when the
  scene moves it.
- **Image size.** ``width`` and ``height`` set the film size of every scene, also of one that
  declares no ``<default>`` for them (Mitsuba would refuse them as unused parameters).
"""

from __future__ import annotations

import contextlib
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import mitsuba as mi
import numpy as np

from .errors import ShadeEditError
from .meshfiles import checked_mesh_file
from .values import parse_number, show

#: Scene parameters that always set the film size, whether or not the scene declares them.
FILM_SIZE = ("width", "height")


@dataclass
class ShapeInfo:
    """What the scene description says about one shape, before Mitsuba instantiates it."""

    id: str
    plugin: str
    #: Object-to-world 4x4 matrix (identity when the description has none).
    to_world: np.ndarray
    #: Plugin properties that define analytic shapes (``center``, ``radius`` of a sphere).
    props: dict = field(default_factory=dict)


@dataclass
class LoadedScene:
    scene: mi.Scene
    shapes: dict[str, ShapeInfo]


def _config() -> mi.parser.ParserConfig:
    if mi.variant() is None:  # as a Session would: the default variant, shadeedit in it
        from . import register

        register()
    cfg = mi.parser.ParserConfig(mi.variant())
    cfg.parallel = False
    cfg.merge_meshes = False
    return cfg


def _name_shapes(state) -> dict[str, ShapeInfo]:
    """Give every top-level shape an id and record its transform."""
    infos: dict[str, ShapeInfo] = {}
    taken = {n.props.id() for n in state.nodes if n.props.id()}
    for node in state.nodes:
        if node.type != mi.ObjectType.Shape:
            continue
        props = node.props
        plugin = props.plugin_name()
        if plugin in ("shapegroup", "instance", "merge"):
            continue
        name = props.id()
        if not name:
            base = Path(str(props["filename"])).stem if "filename" in props else plugin
            base = base or plugin
            name, k = base, 2
            while name in taken:
                name, k = f"{base}_{k}", k + 1
            taken.add(name)
            props.set_id(name)
        m = np.eye(4)
        if "to_world" in props:
            tw = props["to_world"]
            m = np.array(tw.matrix if hasattr(tw, "matrix") else tw, dtype=np.float64)
            m = m.reshape(4, 4)
        extra = {}
        for key in ("center", "radius", "face_normals"):
            if key in props:
                extra[key] = props[key]
        if "filename" in props:  # resolved now, while the scene's folder is searched
            resolved = Path(str(mi.file_resolver().resolve(str(props["filename"]))))
            if plugin in ("obj", "ply") and resolved.is_file():
                # Mitsuba's loaders crash on bad indices: check (and fix OBJ's) first.
                checked = checked_mesh_file(resolved)
                if checked != resolved:
                    props["filename"] = str(checked)
                resolved = checked
            extra["filename"] = str(resolved)
        infos[name] = ShapeInfo(name, plugin, m, extra)
    return infos


def _instantiate(state) -> tuple[object, dict[str, ShapeInfo]]:
    cfg = _config()
    shapes = _name_shapes(state)
    mi.parser.transform_all(cfg, state)
    return mi.parser.instantiate(cfg, state), shapes


@contextlib.contextmanager
def _resolving_from(folder: Path):
    """Resolve relative file names (meshes, textures) from the scene's folder, as Mitsuba does."""
    resolver = mi.file_resolver()
    saved = [resolver[i] for i in range(len(resolver))]
    resolver.prepend(str(folder))
    try:
        yield
    finally:
        resolver.clear()
        for entry in saved:
            resolver.append(entry)


def parameter_text(key: str, value) -> str:
    """A scene parameter as the text Mitsuba's ``-D key=value`` takes.

    Strings (and paths) pass as they are, booleans become ``true``/``false``, finite numbers their
    shortest form, and sequences of numbers (a light direction) ``x, y, z``.

    Raises
    ------
    ShadeEditError
        Naming ``key``, for None, NaN or infinite numbers, and any other type.
    """
    from .values import number

    what = f"scene parameter {key}"
    if isinstance(value, str):
        return value
    if isinstance(value, os.PathLike):  # a file name, e.g. of a mesh
        return os.fspath(value)
    if isinstance(value, bool | np.bool_):
        return "true" if value else "false"
    if isinstance(value, list | tuple | np.ndarray):
        items = np.asarray(value, dtype=object).ravel()
        if len(items) == 0:
            raise ShadeEditError(f"{what} is an empty sequence; give a value")
        return ", ".join(repr(number(v, f"{what}[{i}]")) for i, v in enumerate(items))
    if value is None or not np.isscalar(value):
        raise ShadeEditError(f"{what} must be a string or number(s), got {show(value)}")
    v = number(value, what)
    return str(int(v)) if isinstance(value, int | np.integer) else repr(v)


def film_size(params: dict) -> dict[str, int]:
    """The checked ``width``/``height`` among ``params`` (strings, as from ``-D``, or ints).

    Raises
    ------
    ShadeEditError
        Naming ``image width``/``image height``, if one is not an integer from 1 to 16384.
    """
    from .fileio import MAX_SIDE, check_resolution

    size = {}
    for key in FILM_SIZE:
        if key in params:
            value = params[key]
            what = f"image {key}"
            if isinstance(value, str):
                value = parse_number(value, what, lo=1, hi=MAX_SIDE, integer=True)
            size[key] = value
    w, h = check_resolution(size.get("width", 1), size.get("height", 1))
    return {k: v for k, v in (("width", w), ("height", h)) if k in size}


def _unused(e: Exception) -> set[str]:
    """The parameter names Mitsuba's parser refused as unused ("Found unused parameters")."""
    text = str(e)
    return set(re.findall(r"\$(\w+)=", text)) if "unused parameters" in text else set()


def _set_film_size(state, size: dict[str, int]) -> None:
    """Write ``width``/``height`` into every film of a parsed scene, before it is built."""
    for node in state.nodes:
        if node.type == mi.ObjectType.Film:
            for key, value in size.items():
                node.props[key] = int(value)


def load_scene(path: str | os.PathLike, **params) -> LoadedScene:
    """Load an XML scene for editing; ``params`` set its ``<default>`` values.

    ``width`` and ``height`` set the size of its films even where the scene declares no
    ``<default>`` for them. Values are strings (as ``-D`` gives them), numbers or sequences of
    numbers (see :func:`parameter_text`).
    """
    path = Path(path)
    size = film_size(params)
    texts = {k: parameter_text(k, v) for k, v in params.items()}
    cfg = _config()
    with _resolving_from(path.resolve().parent):
        try:
            state = mi.parser.parse_file(cfg, str(path), **texts)
        except RuntimeError as e:
            unused = _unused(e) & set(size)
            if not unused:
                raise
            # A scene without <default name="width"/>: the size goes into its films below
            # (another unused parameter fails again, named alone).
            state = mi.parser.parse_file(cfg, str(path),
                                         **{k: v for k, v in texts.items() if k not in unused})
        _set_film_size(state, size)
        scene, shapes = _instantiate(state)
    if not isinstance(scene, mi.Scene):
        raise ShadeEditError(f"{path} describes a {type(scene).__name__}, not a scene")
    return LoadedScene(scene, shapes)


def load_file(path: str | os.PathLike, **params) -> mi.Scene:
    """``mi.load_file`` for scenes using ``shadeedit``: serial, unmerged, every shape named."""
    return load_scene(path, **params).scene


def load_dict(description: dict) -> object:
    """``mi.load_dict`` for descriptions using ``shadeedit``: serial, unmerged."""
    state = mi.parser.parse_dict(_config(), description)
    return _instantiate(state)[0]


def load_dict_scene(description: dict) -> LoadedScene:
    """:func:`load_scene` for a scene dictionary."""
    state = mi.parser.parse_dict(_config(), description)
    scene, shapes = _instantiate(state)
    if not isinstance(scene, mi.Scene):
        raise ShadeEditError("the description is not a scene (its type must be 'scene')")
    return LoadedScene(scene, shapes)
