"""Baking an edit (mi_shadeedit.bake): the exported files, and how close other materials come.

Measured here (96 x 96, 1 spp, the same camera rays; llvm_ad_rgb):

- The exported mesh with edited normals under Mitsuba's own ``diffuse`` against the
  ``shadeedit`` render with ks = 0 and ``energy`` normalisation: max 6e-8 on the lumpy sphere,
  6e-7 on Spot, wherever the viewer is in front of the edited normal and the light in front of
  the true surface. Elsewhere (about 10% of Spot's pixels, at silhouettes and the terminator)
  the conventions differ: ``diffuse`` is black behind its shading normal, ``shadeedit`` keeps
  the true surface's light geometry (lit side, hemisphere tests).
- With a highlight (ks = 0.4, n = 30, energy) the baked mesh rendered by a Phong material
  (``shadeedit`` itself on the plain exported mesh: it then has only the mesh's normal and the
  true view) differs by max 0.18, mean 2.7e-3 on the lumpy sphere (the highlight peaks at 2.1),
  because ``shadeedit`` takes the view direction from the looked-up position L(X). The bound
  asserted: ks (n+2)/(2 pi) max|d cos^n/d gamma| times the angle between the two view
  directions, which |L(X) - X| bounds (measured/bound at most 0.32). With the view from X
  (``view="true"``) both agree to 4e-5.
- The 1024^2 normal map (16-bit PNG) on unedited Spot with ``normalmap`` + ``diffuse``: mean
  5.8e-5, 99th percentile 8e-4, max 0.014 off silhouettes. The max sits where Mitsuba's
  tangent frame jumps (dp/du is per triangle) and bilinear filtering mixes two triangles'
  frames within one texel of a UV edge; it does not shrink with resolution (512: 7.5e-3,
  2048: 7.1e-3), the mean does (1.1e-4 / 5.8e-5 / 3.2e-5 at 512 / 1024 / 2048). EXR (float32)
  instead of 16-bit PNG changes little (mean 5.1e-5). ``use_shadowing_function`` must be off:
  Mitsuba's default (on) softens the terminator and gives mean 3.5e-4, max 0.015.
"""

from __future__ import annotations

import meshscene as ms
import mitsuba as mi
import numpy as np
import pytest
import trimesh
from conftest import ROOT

import mi_shadeedit as se
from mi_shadeedit.bake import export_mesh, export_normal_map, mesh_data, normal_map, refined
from mi_shadeedit.geometry.generate import lumpy_sphere
from mi_shadeedit.geometry.meshio import write_ply

LIGHT = (1.0, 1.5, -1.0)
SPOT = ROOT / "scenes" / "meshes" / "spot.obj"
SPOT_TO_WORLD = '<rotate x="1" angle="90"/><rotate z="1" angle="150"/>'
EXPONENT = 30

SCENE = ms.SCENE.replace(
    '<float name="kd" value="0.6"/><float name="ks" value="0.4"/>',
    '<float name="kd" value="0.6"/><float name="ks" value="{ks}"/>'
    '<string name="normalization" value="energy"/><string name="view" value="{view}"/>')


def _scene(folder, filename, name, ks=0.0, view="lookup", to_world=""):
    folder.mkdir(parents=True, exist_ok=True)
    kind = "obj" if str(filename).endswith(".obj") else "ply"
    path = folder / f"{name}.xml"
    path.write_text(SCENE.format(
        fov=32, origin="0, -4.5, 1.0", target="0, 0, 0", size=96, kind=kind, name=name,
        filename=filename, to_world=to_world, light=", ".join(map(str, LIGHT)),
        exponent=EXPONENT, ks=ks, view=view))
    return path


def _session(folder, case, ks=0.0, view="lookup"):
    """An edited session: the lumpy sphere with one drag, or Spot with its bundled edits."""
    if case == "spot":
        s = se.Session(_scene(folder, SPOT, "spot", ks, view, SPOT_TO_WORLD))
        s.load_edits(ROOT / "scenes" / "spot_edits.json")
    else:
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / "lumpy.ply"
        positions, faces, normals = lumpy_sphere(4)
        write_ply(path, positions, faces, normals=normals)
        s = se.Session(_scene(folder, path, "lumpy", ks, view))
        s.drag((-0.25, -0.95, 0.25), (0.0, -1.0, 0.05), radius=0.5)
    return s


@pytest.fixture(scope="module")
def sessions(tmp_path_factory):
    folder = tmp_path_factory.mktemp("bake")
    cache = {}

    def get(case, ks=0.0, view="lookup"):
        key = (case, ks, view)
        if key not in cache:
            cache[key] = _session(folder / f"{case}-{ks}-{view}", case, ks, view)
        return cache[key]

    get.folder = folder
    return get


def _other_scene(session, filename, bsdf, kind="ply"):
    """The exported asset in a plain Mitsuba scene: same placement, light and integrator."""
    m = session.editable()
    return se.load_dict({
        "type": "scene",
        "integrator": {"type": "direct", "emitter_samples": 1, "bsdf_samples": 0},
        "shape": {"type": kind, "filename": str(filename), "bsdf": bsdf,
                  "to_world": mi.ScalarTransform4f(m.to_world.tolist())},
        "light": {"type": "directional", "direction": list(LIGHT),
                  "irradiance": {"type": "rgb", "value": 1.0}},
    })


def _render(scene, session):
    return np.array(mi.render(scene, sensor=session.sensor, spp=1, seed=0))[..., 0]


def _geometry(scene, session):
    """Per pixel: hit mask, distance to the eye, cos(view, shading normal), cos(light, it)."""
    aov = mi.load_dict({"type": "aov", "aovs": "p:position,n:sh_normal,d:depth"})
    a = np.array(mi.render(scene, sensor=session.sensor, integrator=aov, spp=1, seed=0),
                 np.float64)
    eye = np.array(session.sensor.world_transform().matrix, np.float64).reshape(4, 4)[:3, 3]
    v = eye - a[..., 0:3]
    dist = np.linalg.norm(v, axis=-1)
    v /= np.maximum(dist, 1e-30)[..., None]
    light = -np.asarray(LIGHT) / np.linalg.norm(LIGHT)
    n = a[..., 3:6]
    return a[..., 6] > 0, dist, np.sum(v * n, -1), np.sum(light * n, -1)


def _comparable(session, other):
    """Pixels where both conventions agree: hit in both renders, the viewer in front of the
    edited normal (``diffuse`` is black behind it) and the light in front of the true surface
    (``shadeedit`` keeps the true surface's light geometry)."""
    hit_o, dist, cos_view_edited, _ = _geometry(other, session)
    hit_s, _, _, cos_light_true = _geometry(session.scene, session)
    return hit_o & hit_s & (cos_view_edited > 0) & (cos_light_true > 0), dist


# ------------------------------------------------------------------ the files
def _trimesh_load(path):
    loaded = trimesh.load(path, process=False)
    if isinstance(loaded, trimesh.Scene):
        (loaded,) = loaded.geometry.values()
    return loaded


@pytest.mark.parametrize("suffix", [".ply", ".glb", ".gltf"])
def test_exported_mesh_loads_back_with_its_edited_normals(sessions, suffix):
    s = sessions("spot")
    data = mesh_data(s)
    m = s.editable()
    moved = np.abs(data.normals - data.own_normals).max(axis=1) > 1e-3
    assert moved.sum() > 50  # the edit changed these normals
    path = export_mesh(s, "spot", sessions.folder / f"spot{suffix}")
    back = _trimesh_load(path)
    # Faces with a lattice are written as their sub-triangles (their samples' normals);
    # the rest as they are, first.
    assert len(m.lattice) > 0
    data = refined(data)
    assert len(data.faces) > len(m.faces) and np.array_equal(back.faces, data.faces)
    assert np.abs(back.vertices - data.positions).max() < 1e-6
    assert np.abs(back.vertex_normals - data.normals).max() < 1e-6
    uv = np.asarray(back.visual.uv)
    if suffix != ".ply":
        uv = np.column_stack([uv[:, 0], 1 - uv[:, 1]])  # trimesh flips glTF's v on loading
    assert np.abs(uv - data.uvs).max() < 1e-6
    # Mitsuba has no glTF loader: the glTF goes through trimesh to PLY.
    ply = path
    if suffix != ".ply":
        ply = sessions.folder / f"spot_from{suffix[1:]}.ply"
        ply.write_bytes(trimesh.exchange.ply.export_ply(back, vertex_normal=True))
    params = mi.traverse(mi.load_dict({"type": "ply", "filename": str(ply)}))
    n = np.array(params["vertex_normals"]).reshape(-1, 3)
    assert np.abs(n - data.normals).max() < 1e-6
    if suffix == ".ply":  # Mitsuba reads the same texture coordinates the session has
        t = np.array(params["vertex_texcoords"]).reshape(-1, 2)
        assert np.abs(t - data.uvs).max() < 1e-6


def test_bad_outputs_are_one_line_errors(sessions, tmp_path):
    s = sessions("lumpy")
    with pytest.raises(se.ShadeEditError, match="must end in"):
        export_mesh(s, None, tmp_path / "x.stl")
    with pytest.raises(se.ShadeEditError, match="no texture coordinates"):
        export_normal_map(s, None, tmp_path / "x.png")
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------- other materials, same image
@pytest.mark.parametrize("case", ["lumpy", "spot"])
def test_mitsuba_diffuse_on_the_exported_mesh_matches_shadeedit(sessions, case):
    s = sessions(case)
    path = export_mesh(s, None, sessions.folder / f"{case}_edited.ply")
    diffuse = {"type": "diffuse", "reflectance": {"type": "rgb", "value": 0.6}}
    other = _other_scene(s, path, diffuse)
    got, want = _render(other, s), s.render(spp=1)[..., 0]
    ok, _ = _comparable(s, other)
    hit = _geometry(s.scene, s)[0]
    assert ok.sum() > 0.85 * hit.sum() and ok.sum() > 1000
    err = np.abs(got - want)[ok]
    assert err.max() < 1e-3, err.max()
    # ... and the edit shows: the unedited mesh under `diffuse` is far off.
    own = export_mesh(s, None, path.with_name(f"{case}_own.ply"), normals="own")
    plain = _other_scene(s, own, diffuse)
    assert np.abs(_render(plain, s) - want)[ok].max() > 0.02  # 20x the tolerance


def _phong_bound(ks, exponent, angle):
    """ks (n+2)/(2 pi) max|d/d gamma cos^n gamma| * angle: a Lipschitz bound of the highlight."""
    n = exponent
    slope = np.sqrt(n) * ((n - 1) / n) ** ((n - 1) / 2)  # at tan^2 gamma = 1 / (n - 1)
    return ks * (n + 2) / (2 * np.pi) * slope * angle


def test_highlight_of_the_baked_mesh_differs_by_the_view_from_the_lookup(sessions):
    s = sessions("lumpy", ks=0.4)
    path = export_mesh(s, None, sessions.folder / "lumpy_hl.ply")
    # A Phong material that knows only the mesh: `shadeedit` on the plain exported mesh (no
    # edit attributes: it shades with the mesh's normal and the view from X).
    phong = _other_scene(s, path, {"type": "shadeedit", "kd": 0.6, "ks": 0.4,
                                   "exponent": EXPONENT, "normalization": "energy"})
    other = _render(phong, s)
    ok, dist = _comparable(s, phong)
    # The view from X in the session itself gives the same image: the only difference is
    # where the view direction starts.
    true_view = sessions("lumpy", ks=0.4, view="true").render(spp=1)[..., 0]
    assert np.abs(true_view - other)[ok].max() < 1e-4
    got = s.render(spp=1)[..., 0]
    diff = np.abs(got - other)[ok]
    # |L(X) - X| per pixel is at most the largest vertex displacement (L is interpolated
    # barycentrically), so the two views are at most asin(D / |eye - X|) apart.
    m = s.editable()
    looked = np.array(s.params[m.key_position]).reshape(-1, 3)
    world = np.array(s.params["lumpy.vertex_positions"]).reshape(-1, 3)
    shift = np.linalg.norm(looked - world, axis=1).max()
    bound = _phong_bound(0.4, EXPONENT, np.arcsin(np.clip(shift / dist[ok], 0, 1)))
    assert np.all(diff <= bound + 1e-4), (diff / bound).max()
    assert 0.1 < diff.max() < 0.25 and diff.mean() < 5e-3, (diff.max(), diff.mean())
    assert got[ok].max() > 1.5  # against a highlight of this height


# ------------------------------------------------------------------ normal maps
def test_normal_map_reproduces_the_edit_on_unedited_spot(sessions):
    s = sessions("spot")
    normals, covered = normal_map(s, size=64)
    assert np.allclose(np.linalg.norm(normals, axis=-1), 1)
    assert 0.3 < covered.mean() < 0.7
    path = export_normal_map(s, None, sessions.folder / "spot_normals.png", size=1024)
    stored = np.array(mi.Bitmap(str(path)))
    assert stored.dtype == np.uint16 and stored.shape == (1024, 1024, 3)
    diffuse = {"type": "diffuse", "reflectance": {"type": "rgb", "value": 0.6}}
    mapped = _other_scene(s, SPOT, {
        "type": "normalmap", "bsdf": diffuse, "use_shadowing_function": False,
        "normalmap": {"type": "bitmap", "filename": str(path), "raw": True}}, kind="obj")
    bare = _other_scene(s, SPOT, diffuse, kind="obj")  # the unedited file, Mitsuba's normals
    want = s.render(spp=1)[..., 0]
    ok = ms.erode(_comparable(s, mapped)[0])
    assert ok.sum() > 1000
    err = np.abs(_render(mapped, s) - want)[ok]
    assert err.mean() < 1.5e-4 and np.percentile(err, 99) < 2e-3 and err.max() < 0.03, (
        err.mean(), np.percentile(err, 99), err.max())
    unmapped = np.abs(_render(bare, s) - want)[ok]
    assert unmapped.max() > 0.05 and unmapped.mean() > 20 * err.mean()
