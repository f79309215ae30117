"""Scene files for the benchmarks: the paper's sphere, its ``diffuse`` twin, bigger meshes."""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: The paper's sphere scene (the shadeedit material on a UV-sphere mesh, ``direct``).
SPHERE_XML = ROOT / "scenes" / "sphere.xml"
#: The edit of the paper's Fig. 1 / the demo.
FIG1_EDITS = ROOT / "scenes" / "fig1_edits.json"


def _tree(source: Path, mesh: Path | None) -> ET.ElementTree:
    """``source`` parsed, with mesh file names made absolute (or replaced by ``mesh``)."""
    tree = ET.parse(source)
    for shape in tree.getroot().iter("shape"):
        for s in shape.findall("string"):
            if s.get("name") == "filename":
                path = Path(mesh) if mesh is not None else source.parent / s.get("value")
                s.set("value", str(Path(path).resolve()))
    return tree


def write_scene(
    folder: str | os.PathLike,
    name: str = "scene.xml",
    mesh: str | os.PathLike | None = None,
    bsdf: dict[str, str] | None = None,
    source: Path = SPHERE_XML,
) -> Path:
    """A copy of ``source`` in ``folder``: same camera, light, integrator and parameters.

    Parameters
    ----------
    mesh
        A PLY file for the sphere shape instead of the scene's own.
    bsdf
        If given, the shape's material becomes ``<bsdf type=...>`` with ``<rgb>``
        properties, e.g. ``{"type": "diffuse", "reflectance": "$kd"}``.

    Returns
    -------
    Path
        The written XML file.
    """
    tree = _tree(Path(source), Path(mesh) if mesh is not None else None)
    if bsdf is not None:
        props = dict(bsdf)
        kind = props.pop("type")
        for shape in tree.getroot().iter("shape"):
            old = shape.find("bsdf")
            if old is None or old.get("type") != "shadeedit":
                continue
            new = ET.Element("bsdf", {"type": kind})
            for key, value in props.items():
                ET.SubElement(new, "rgb", {"name": key, "value": value})
            shape.insert(list(shape).index(old), new)
            shape.remove(old)
    out = Path(folder) / name
    tree.write(out, encoding="utf-8", xml_declaration=True)
    return out


def diffuse_twin(folder: str | os.PathLike) -> Path:
    """The sphere scene with Mitsuba's ``diffuse`` (reflectance = the scene's kd)."""
    return write_scene(folder, "sphere-diffuse.xml", bsdf={"type": "diffuse", "reflectance": "$kd"})
