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
"""

from __future__ import annotations

import contextlib
import os
from dataclasses import dataclass, field
from pathlib import Path

import mitsuba as mi
import numpy as np

from .errors import ShadeEditError
from .meshfiles import checked_mesh_file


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


def load_scene(path: str | os.PathLike, **params) -> LoadedScene:
    """Load an XML scene for editing; ``params`` set its ``<default>`` values (as strings)."""
    path = Path(path)
    with _resolving_from(path.resolve().parent):
        state = mi.parser.parse_file(_config(), str(path),
                                     **{k: str(v) for k, v in params.items()})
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
