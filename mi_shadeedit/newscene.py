"""A ready scene for a user's own mesh: what ``shadeedit new MESH -o scene.xml`` writes.

The scene follows the bundled ones (``scenes/sphere.xml``): the mesh with the ``shadeedit``
material, a perspective camera orbiting the mesh's centre by ``azimuth`` and ``elevation``
(a three-quarter view by default), the paper's directional light coming from the camera's
upper left, and a little constant ambient light so that the unlit side shows (hidden from
the camera: what no ray hits stays black). Every setting is a ``<default>`` that ``-D``
overrides. The camera's distance is chosen so that the sphere around the mesh's bounds fits
the view with a margin, whatever the mesh's position and size; the mesh stays where its
file puts it, so edits are in the file's coordinates.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import escape, quoteattr

import numpy as np

from .errors import ShadeEditError
from .values import one_line

#: Mesh formats ``new`` accepts (any case).
MESH_SUFFIXES = (".ply", ".obj")
#: The camera's default orbit: degrees about the up axis (to the right) and above the mesh.
AZIMUTH, ELEVATION = 35.0, 20.0
#: Horizontal field of view, degrees (the bundled scenes' 30).
FOV = 30.0
#: How much wider than the mesh's bounding sphere the view is.
MARGIN = 1.25
#: Direction the light travels seen from the front (sphere.xml's: from upper left, in front),
#: in the z-up frame; turned with the default camera so the mesh is lit the same way.
LIGHT_FRONT = (1.0, 1.5, -1.0)
#: Radiance of the ambient light.
AMBIENT = 0.05


@dataclass(frozen=True)
class Frame:
    """Which way is up in the mesh's file: z (the bundled scenes') or y (many OBJ files)."""

    up: str
    #: The camera's start, at distance 1 in front of the centre (before the orbit).
    front: tuple[float, float, float]
    #: Maps a z-up vector to this frame.
    from_z_up: np.ndarray


FRAMES = {
    "z": Frame("z", (0.0, -1.0, 0.0), np.eye(3)),
    "y": Frame("y", (0.0, 0.0, 1.0), np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])),
}


def _rotation(axis, degrees: float) -> np.ndarray:
    """Right-handed rotation about ``axis`` (Mitsuba's ``<rotate>``)."""
    x, y, z = np.asarray(axis, np.float64) / np.linalg.norm(axis)
    k = np.array([[0, -z, y], [z, 0, -x], [-y, x, 0]])
    a = math.radians(degrees)
    return np.eye(3) + math.sin(a) * k + (1 - math.cos(a)) * (k @ k)


def _fmt(v: float) -> str:
    return f"{float(v):.6g}"


def _vec(v) -> str:
    return ", ".join(_fmt(x) for x in v)


def mesh_positions(path: str | os.PathLike, variant: str | None = None) -> np.ndarray:
    """The ``(V, 3)`` vertex positions of a PLY or OBJ file, checked first.

    Raises
    ------
    ShadeEditError
        For a file that is not PLY or OBJ, has bad faces (see :mod:`~mi_shadeedit.meshfiles`),
        cannot be read, or whose vertices are not finite or span no volume or area at all.
    """
    from .meshfiles import checked_mesh_file
    from .values import mitsuba_message
    from .variant import set_variant

    path = Path(path)
    kind = path.suffix.lower()
    if kind not in MESH_SUFFIXES:
        raise ShadeEditError(f"mesh {one_line(path.name)} must be a PLY or OBJ file (.ply, .obj)")
    checked = checked_mesh_file(path)
    set_variant(variant)
    import mitsuba as mi

    try:
        mesh = mi.load_dict({"type": kind[1:], "filename": str(checked)})
        positions = np.array(mi.traverse(mesh)["vertex_positions"], np.float64).reshape(-1, 3)
    except (RuntimeError, ValueError, KeyError) as e:
        raise ShadeEditError(f"cannot read mesh {one_line(path.name)}: {mitsuba_message(e)}") \
            from None
    if not len(positions) or not np.isfinite(positions).all():
        raise ShadeEditError(f"mesh {one_line(path.name)} has no vertices, or ones that are not"
                             " finite")
    if not np.ptp(positions, axis=0).max() > 0:
        raise ShadeEditError(f"mesh {one_line(path.name)} has all its vertices at one point")
    return positions


def _turn(frame: Frame) -> np.ndarray:
    """The default orbit (elevation, then azimuth about the up axis), as in the scene."""
    return (_rotation(frame.from_z_up @ (0, 0, 1), AZIMUTH) @ _rotation((-1, 0, 0), ELEVATION))


def framing(positions: np.ndarray, resolution: tuple[int, int], up: str = "z",
            fov: float = FOV, margin: float = MARGIN) -> tuple[np.ndarray, float, float]:
    """Centre, camera distance and bounding radius that put every vertex in view.

    The centre is the middle of the bounds. The distance is the larger of two: the one at
    which every vertex, seen from the default view, lies within ``1 / margin`` of the image's
    half width and half height (``fov`` is horizontal, as Mitsuba's default ``fov_axis``);
    and the one at which the sphere about the centre through the farthest vertex fits the
    narrower field of view (with 5% to spare), so that an orbit to any other view keeps every
    vertex in view.
    """
    lo, hi = positions.min(axis=0), positions.max(axis=0)
    center = (lo + hi) / 2
    rel = positions - center
    radius = float(np.linalg.norm(rel, axis=1).max())
    w, h = resolution
    tan_x = math.tan(math.radians(fov) / 2)
    tan_y = tan_x * h / w
    frame = FRAMES[up]
    turn = _turn(frame)
    back = turn @ (frame.from_z_up @ (0.0, -1.0, 0.0))  # from the centre towards the camera
    right = turn @ (frame.from_z_up @ (1.0, 0.0, 0.0))
    upward = turn @ (frame.from_z_up @ (0.0, 0.0, 1.0))
    toward = rel @ back
    fit = max(float((toward + margin * np.abs(rel @ right) / tan_x).max()),
              float((toward + margin * np.abs(rel @ upward) / tan_y).max()))
    any_view = 1.05 * radius / math.sin(math.atan(min(tan_x, tan_y)))
    return center, max(fit, any_view), radius


def scene_xml(mesh_file: str, shape_id: str, kind: str, positions: np.ndarray,
              resolution: tuple[int, int], spp: int = 16, up: str = "z",
              about: str = "") -> str:
    """The scene's XML text for a mesh (see the module notes).

    Parameters
    ----------
    mesh_file
        The mesh's file name as the scene names it (relative to the scene's folder, or
        absolute).
    shape_id
        The shape's id (what edit files name).
    kind
        ``"ply"`` or ``"obj"``.
    positions
        The mesh's ``(V, 3)`` vertex positions (for the framing).
    resolution, spp
        The ``<default>`` image size and samples per pixel.
    up
        ``"z"`` or ``"y"``: the mesh file's up axis.
    about
        What the comment at the top says the scene was made from.
    """
    frame = FRAMES[up]
    center, distance, radius = framing(positions, resolution, up)
    light = _turn(frame) @ (frame.from_z_up @ np.asarray(LIGHT_FRONT))
    origin = {"z": "0, -$distance, 0", "y": "0, 0, $distance"}[up]
    up_vec = _vec(frame.from_z_up @ (0, 0, 1))
    # Clip planes around the mesh, also when -D distance brings the camera closer or farther.
    near, far = max((distance - radius) / 4, 1e-7 * distance), 20 * (distance + radius)
    comment = re.sub(r"-{2,}", "-", about)
    return f"""<?xml version="1.0" encoding="utf-8"?>
<!--
  {escape(comment)}
  The mesh with the shadeedit material, framed by a perspective camera in a three-quarter
  view (every vertex in view at the default size), one directional light from the camera's
  upper left and a little ambient light so that the unlit side shows. Every <default> can be
  overridden: shadeedit render SCENE -D azimuth=60 -D ks=0.6
-->
<scene version="3.0.0">
    <default name="spp" value="{int(spp)}"/>
    <default name="width" value="{int(resolution[0])}"/>
    <default name="height" value="{int(resolution[1])}"/>
    <!-- Direction the light travels (from the camera's upper left, in front). -->
    <default name="light" value="{_vec(np.round(light, 4))}"/>
    <default name="irradiance" value="1.0"/>
    <default name="ambient" value="{_fmt(AMBIENT)}"/>
    <!-- Camera orbit about the mesh's centre: degrees about the up ({up}) axis, and above. -->
    <default name="azimuth" value="{_fmt(AZIMUTH)}"/>
    <default name="elevation" value="{_fmt(ELEVATION)}"/>
    <default name="distance" value="{_fmt(distance)}"/>
    <default name="fov" value="{_fmt(FOV)}"/>
    <default name="kd" value="0.6"/>
    <default name="ks" value="0.4"/>
    <default name="n" value="30"/>
    <default name="normalization" value="paper"/>

    <integrator type="direct">
        <!-- The ambient light lights the mesh; where no ray hits stays black. -->
        <boolean name="hide_emitters" value="true"/>
    </integrator>

    <sensor type="perspective">
        <float name="fov" value="$fov"/>
        <float name="near_clip" value="{_fmt(near)}"/>
        <float name="far_clip" value="{_fmt(far)}"/>
        <transform name="to_world">
            <lookat origin="{origin}" target="0, 0, 0" up="{up_vec}"/>
            <rotate x="-1" angle="$elevation"/>
            <rotate {up}="1" angle="$azimuth"/>
            <!-- The centre of the mesh's bounds. -->
            <translate value="{_vec(center)}"/>
        </transform>
        <sampler type="independent">
            <integer name="sample_count" value="$spp"/>
        </sampler>
        <film type="hdrfilm">
            <integer name="width" value="$width"/>
            <integer name="height" value="$height"/>
            <string name="pixel_format" value="rgb"/>
            <rfilter type="box"/>
        </film>
    </sensor>

    <shape type="{kind}" id={quoteattr(shape_id)}>
        <string name="filename" value={quoteattr(mesh_file)}/>
        <bsdf type="shadeedit">
            <!-- A grey (kd=0.6) or a colour (kd=0.8,0.3,0.2). -->
            <rgb name="kd" value="$kd"/>
            <rgb name="ks" value="$ks"/>
            <float name="exponent" value="$n"/>
            <string name="normalization" value="$normalization"/>
        </bsdf>
    </shape>

    <emitter type="directional">
        <vector name="direction" value="$light"/>
        <rgb name="irradiance" value="$irradiance"/>
    </emitter>

    <emitter type="constant">
        <rgb name="radiance" value="$ambient"/>
        <!-- Few light samples on it (BSDF samples find it): the main light's stay exact. -->
        <float name="sampling_weight" value="0.05"/>
    </emitter>
</scene>
"""


def mesh_reference(mesh: Path, scene: Path) -> str:
    """How the scene names the mesh: relative to the scene's folder where there is such a
    path (not across Windows drives), else absolute; always with ``/``."""
    mesh_abs, folder = Path(os.path.abspath(mesh)), Path(os.path.abspath(scene)).parent
    try:
        text = os.path.relpath(mesh_abs, folder)
    except ValueError:
        text = str(mesh_abs)
    if "$" in text:
        raise ShadeEditError(f"mesh path {one_line(text)} holds '$', which a Mitsuba scene reads"
                             " as a parameter; rename or move the mesh file")
    return text.replace(os.sep, "/")


def shape_id_for(mesh: Path) -> str:
    """The shape's id: the mesh file's stem in letters, digits and ``_`` (``mesh`` if none)."""
    name = re.sub(r"[^A-Za-z0-9_]+", "_", mesh.stem).strip("_")
    return name or "mesh"


def write_scene(mesh: str | os.PathLike, scene: str | os.PathLike,
                resolution: tuple[int, int] = (512, 512), spp: int = 16, up: str = "z",
                force: bool = False, variant: str | None = None) -> int:
    """Write a scene for ``mesh`` to ``scene`` (atomically); returns the vertex count.

    Raises
    ------
    ShadeEditError
        For a mesh that is missing, a folder, not PLY/OBJ or broken; a scene path that
        exists (without ``force``), is the mesh, is not ``.xml`` or cannot be written.
    """
    from .fileio import atomic_output, check_output
    from .values import file_path

    mesh, out = file_path(mesh, "mesh"), file_path(scene, "output")
    if mesh.is_dir():
        raise ShadeEditError(f"mesh {one_line(str(mesh))} is a folder, not a mesh file")
    if not mesh.is_file():
        raise ShadeEditError(f"mesh file not found: {one_line(str(mesh))}")
    if up not in FRAMES:
        raise ShadeEditError(f"up must be one of {', '.join(FRAMES)}, got {up!r}")
    out = check_output(out, inputs=[mesh], kinds=(".xml",), example="scene")
    if (out.exists() or out.is_symlink()) and not force:
        raise ShadeEditError(f"{one_line(str(out))} exists; add --force to overwrite it")
    positions = mesh_positions(mesh, variant)
    text = scene_xml(mesh_reference(mesh, out), shape_id_for(mesh), mesh.suffix.lower()[1:],
                     positions, resolution, spp, up,
                     about=f"Made by `shadeedit new {mesh.name}`.")
    with atomic_output(out) as tmp, open(tmp, "w", encoding="utf-8") as f:
        f.write(text)
    return len(positions)
