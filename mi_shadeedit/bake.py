r"""Take an edit anywhere: the edited mesh and a tangent-space normal map, as ordinary files.

The edit replaces each vertex's normal (by the normal at its lookup point L(X)), so it bakes
into plain assets::

    from mi_shadeedit.bake import export_mesh, export_normal_map

    export_mesh(session, "spot", "spot_edited.glb")      # or .ply / .gltf
    export_normal_map(session, "spot", "spot_normals.png", size=1024)

- :func:`export_mesh` writes the mesh with its *edited* per-vertex normals, in the shape's own
  file coordinates (object space, before the scene's ``to_world``), as PLY or glTF (``.glb``
  or ``.gltf``, buffers embedded), through ``trimesh``. Texture coordinates are written as
  Mitsuba holds them (origin at the image's top left, as glTF has it); Mitsuba's ``ply``
  loader reads the PLY's back unchanged. glTF is written in the file's own axes (no y-up
  conversion) and is not something Mitsuba loads: convert it (``trimesh``) to PLY or OBJ.
- :func:`export_normal_map` writes, for a mesh with UVs, the texture that Mitsuba's
  ``normalmap`` BSDF turns back into the edited normals on the *unedited* shape (as Mitsuba
  loads the shape's own file): per texel, the edited normal in the shading frame Mitsuba's
  ``normalmap`` (3.9) perturbs, ``n`` the interpolated vertex normal, ``s`` the part of
  ``dp/du`` orthogonal to it, ``t = n x s``, encoded as ``(x + 1) / 2``.

What matches what. The edited normal is all a baked asset carries, so a *diffuse* material on
the exported mesh (Mitsuba's ``diffuse``, under the same light) gives the ``shadeedit`` render
with ``ks = 0`` and ``energy`` normalisation to float precision wherever the viewer is in front
of the edited normal (``diffuse`` is black behind its shading normal; ``shadeedit`` checks the
view against the true surface). The highlight cannot be baked exactly: ``shadeedit`` takes the
view direction from the looked-up position L(X) (the paper's equation 3), a renderer with only
the mesh has X. At the same normal the two cos^n terms differ by at most the kernel's
Lipschitz constant times the angle between the two view directions, which
``tests/test_bake.py`` measures and bounds. The normal map is limited by its resolution, and
by Mitsuba's tangent frame: dp/du is constant per triangle, so the tangent-space normal jumps
across every UV edge, and bilinear filtering blends two triangles' frames within a texel of
it (on Spot at 1024^2: mean error 6e-5, max 0.014; the mean shrinks with the size, the max
does not). On a flat-shaded mesh (``face_normals``) the frame's normal jumps too: expect a
mean of about 3e-3 where the edit is.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .bsdf import NORMAL_ATTRIBUTE
from .errors import ShadeEditError

__all__ = ["MeshData", "mesh_data", "export_mesh", "normal_map", "export_normal_map"]

#: Mesh formats :func:`export_mesh` writes, by suffix (any case).
MESH_EXTENSIONS = (".ply", ".glb", ".gltf")
#: Texture formats :func:`export_normal_map` writes, by suffix (any case).
MAP_EXTENSIONS = (".png", ".exr")


def _normalize(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.divide(v, n, out=np.zeros_like(v), where=n > 0)


@dataclass
class MeshData:
    """One editable mesh as its shading sees it.

    Attributes
    ----------
    positions
        ``(V, 3)`` object-space vertex positions (the shape's file coordinates).
    faces
        ``(F, 3)`` int64 triangles (Mitsuba's: vertices are split at UV seams).
    normals
        ``(V, 3)`` object-space unit edited normals: the normal at each vertex's lookup point,
        exactly what the ``shadeedit`` BSDF interpolates (the shape's own where unedited).
    own_normals
        ``(V, 3)`` object-space unit normals as Mitsuba loaded the shape (the frame of the
        normal map), or None for a flat-shaded mesh.
    uvs
        ``(V, 2)`` texture coordinates as Mitsuba holds them (v down), or None.
    world_positions, world_normals, world_own_normals
        The same in world space (the session's scene).
    world_attribute
        ``(V, 3)`` the BSDF's normal attribute as stored (world space; zero rows on a
        flat-shaded mesh's unedited vertices, where the BSDF keeps the face normal).
    lattice
        The faces whose lookup is sampled finer than their corners
        (:class:`~mi_shadeedit.edits.lattice.Lattice`, object space), and ``edge`` each
        face's longest edge (object space; the lattices' jump rule).
    """

    positions: np.ndarray
    faces: np.ndarray
    normals: np.ndarray
    own_normals: np.ndarray | None
    uvs: np.ndarray | None
    world_positions: np.ndarray
    world_normals: np.ndarray
    world_own_normals: np.ndarray | None
    world_attribute: np.ndarray
    lattice: object = None
    edge: np.ndarray | None = None


def _mesh(session, shape):
    from .editable import EditableMesh

    editable = session.editable(shape)
    if not isinstance(editable, EditableMesh):
        raise ShadeEditError(f"shape {editable.id!r} has no vertices (an analytic shape):"
                             " only meshes bake")
    return editable


def mesh_data(session, shape: str | None = None) -> MeshData:
    """The current edit of one mesh of ``session``, read back from its scene parameters.

    A mesh posed by a shot (:meth:`~mi_shadeedit.animation.Shot.show`) is read in that pose
    (positions, normals and lattice of the frame on show); any other is applied first.

    Parameters
    ----------
    session
        A :class:`~mi_shadeedit.session.Session`.
    shape
        The editable mesh's id (default: the session's default shape).
    """
    m = _mesh(session, shape)
    if not m.posed:  # a posed mesh (a shot's frame) shows its pose's lookup already
        session.apply(m.id)
    _ = m.surface  # fills rest_normals where the file has none
    prefix = m.key_normal[: -len(NORMAL_ATTRIBUTE)]
    params = session.params
    world_p = np.array(params[f"{prefix}vertex_positions"], np.float64).reshape(-1, 3)
    world_n = np.array(params[m.key_normal], np.float64).reshape(-1, 3)
    attribute = world_n.copy()
    linear = m.to_world[:3, :3]
    # The BSDF's world normals are n_obj @ inv(M); back with @ M (the inverse transpose).
    normals = _normalize(world_n @ linear)
    missing = ~(np.linalg.norm(world_n, axis=1) > 0)  # flat-shaded, unedited: the surface's
    if missing.any():
        normals[missing] = m.rest_normals[missing]
        world_n[missing] = _normalize(m.rest_normals[missing] @ np.linalg.inv(linear))
    world_n = _normalize(world_n)
    own = own_world = None
    if m.loaded_normals is not None:
        # As another renderer loads the file (the Session may shade with welded ones).
        own_world = _normalize(np.asarray(m.loaded_normals, np.float64).reshape(-1, 3))
        own = _normalize(own_world @ linear)
    uvs = None
    if m.shape.has_vertex_texcoords() and f"{prefix}vertex_texcoords" in params:
        uvs = np.array(params[f"{prefix}vertex_texcoords"], np.float64).reshape(-1, 2)
        if len(uvs) != len(world_p):
            uvs = None
    # The rest pose, or the pose on show (its world positions back in object space).
    positions = (world_p @ m.to_object[:3, :3].T + m.to_object[:3, 3] if m.posed
                 else m.rest.copy())
    corners = positions[m.faces]
    edge = np.max([np.linalg.norm(corners[:, a] - corners[:, b], axis=1)
                   for a, b in ((0, 1), (1, 2), (2, 0))], axis=0)
    return MeshData(positions, m.faces.copy(), normals, own, uvs, world_p, world_n,
                    own_world, attribute, m.lattice, edge)


def refined(data: MeshData) -> MeshData:
    """The mesh with every face that has a lattice cut into its sub-triangles, each new
    vertex carrying its sample's normal: the shading of the ``shadeedit`` BSDF, as vertex
    normals any renderer interpolates. A sub-triangle across a jump of the lookup (the
    lattice shows its nearest sample there) is cut into its three corners' regions, each
    with that corner's normal. Faces without a lattice are kept as they are."""
    from .edits.lattice import JUMP_ANGLE, _subtriangles, jump_threshold, lattice_bary

    lattice = data.lattice
    if lattice is None or not len(lattice):
        return data
    keep = np.ones(len(data.faces), bool)
    keep[lattice.faces] = False
    positions, normals, uvs = [data.positions], [data.normals], [data.uvs]
    faces = [data.faces[keep]]
    base = len(data.positions)
    for r in np.unique(lattice.res):
        r = int(r)
        which = np.flatnonzero(lattice.res == r)
        f = lattice.faces[which]
        b = lattice_bary(r)  # (M, 3)
        m = len(b)
        corner_p = data.positions[data.faces[f]]  # (K, 3, 3)
        p = np.einsum("mc,kcx->kmx", b, corner_p)
        rows = lattice.offset[which, None] + np.arange(m)
        n = lattice.n[rows]
        uv = (np.einsum("mc,kcx->kmx", b, data.uvs[data.faces[f]])
              if data.uvs is not None else None)
        sub = _subtriangles(r)  # (r², 3)
        sp, sn = p[:, sub], n[:, sub]  # (K, r², 3, 3)
        pairs = ((0, 1), (1, 2), (2, 0))
        lp = lattice.p[rows][:, sub]
        spread = np.max([np.sum((lp[:, :, a] - lp[:, :, c]) ** 2, -1) for a, c in pairs], 0)
        agree = np.min([np.sum(sn[:, :, a] * sn[:, :, c], -1) for a, c in pairs], 0)
        jump = ((spread > jump_threshold(data.edge[f], r)[:, None])
                | (agree < np.cos(JUMP_ANGLE)))
        # Smooth sub-triangles share the lattice's vertices.
        k_idx, s_idx = np.nonzero(~jump)
        positions.append(p.reshape(-1, 3))
        normals.append(n.reshape(-1, 3))
        if uv is not None:
            uvs.append(uv.reshape(-1, 2))
        faces.append(base + k_idx[:, None] * m + sub[s_idx])
        base += len(f) * m
        # Jump sub-triangles: three quads (two triangles each), a corner's normal on each.
        k_idx, s_idx = np.nonzero(jump)
        if len(k_idx):
            c3 = sp[k_idx, s_idx]  # (J, 3, 3) positions
            n3 = sn[k_idx, s_idx]
            u3 = uv[k_idx][np.arange(len(k_idx))[:, None], sub[s_idx]] if uv is not None else None
            centre = c3.mean(axis=1)
            for c in range(3):
                a, d = (c + 1) % 3, (c + 2) % 3
                quad = [c3[:, c], 0.5 * (c3[:, c] + c3[:, a]), centre, 0.5 * (c3[:, c] + c3[:, d])]
                positions.append(np.stack(quad, 1).reshape(-1, 3))
                normals.append(np.repeat(n3[:, c], 4, axis=0))
                if u3 is not None:
                    uc = u3.mean(axis=1)
                    uq = [u3[:, c], 0.5 * (u3[:, c] + u3[:, a]), uc, 0.5 * (u3[:, c] + u3[:, d])]
                    uvs.append(np.stack(uq, 1).reshape(-1, 2))
                q = base + 4 * np.arange(len(k_idx))[:, None]
                faces.append(np.concatenate([q + [0, 1, 2], q + [0, 2, 3]]))
                base += 4 * len(k_idx)
    uv_out = np.concatenate(uvs) if data.uvs is not None else None
    faces_out = np.concatenate(faces).astype(np.int64)
    # Vertices only the cut faces used are dropped (glTF writers drop them anyway).
    used, faces_out = np.unique(faces_out, return_inverse=True)
    return MeshData(np.concatenate(positions)[used], faces_out.reshape(-1, 3),
                    np.concatenate(normals)[used], None,
                    None if uv_out is None else uv_out[used], data.world_positions,
                    data.world_normals, data.world_own_normals, data.world_attribute)


# ----------------------------------------------------------------------------- meshes
def _trimesh(data: MeshData, normals: np.ndarray, flip_v: bool):
    import trimesh

    visual = None
    if data.uvs is not None:
        uv = data.uvs.copy()
        if flip_v:  # trimesh's glTF writer flips v (it assumes OBJ's origin, bottom left)
            uv[:, 1] = 1.0 - uv[:, 1]
        visual = trimesh.visual.TextureVisuals(uv=uv)
    # process=False: no merging of seam vertices, no reordering; the normals go into the
    # cache that the exporters read (trimesh recomputes them only if the mesh changes).
    return trimesh.Trimesh(vertices=data.positions, faces=data.faces,
                           vertex_normals=normals, visual=visual, process=False)


def export_mesh(session, shape: str | None, path: str | os.PathLike, *,
                normals: str = "edited") -> Path:
    """Write one editable mesh with its edited per-vertex normals (PLY, ``.glb``, ``.gltf``).

    Parameters
    ----------
    session
        The session holding the edit.
    shape
        The mesh's id (None: the session's default shape).
    path
        The output file; its suffix picks the format. Written atomically.
    normals
        ``"edited"`` (the looked-up normals the ``shadeedit`` BSDF shades with) or ``"own"``
        (the shape's normals as Mitsuba loaded it: the frame :func:`export_normal_map`'s
        texture is relative to).

    Returns
    -------
    Path
        ``path``.

    Notes
    -----
    Positions and normals are object space (the shape's file coordinates), float32 in the
    file. The PLY keeps Mitsuba's UVs under ``s``/``t`` (its loader reads them unchanged);
    glTF gets them in its own convention (origin top left, the same numbers).
    """
    from .fileio import atomic_output, check_output

    if normals not in ("edited", "own"):
        raise ShadeEditError(f"normals must be 'edited' or 'own', got {normals!r}")
    out = check_output(path, kinds=MESH_EXTENSIONS)
    data = mesh_data(session, shape)
    if normals == "edited":
        data = refined(data)  # faces with finer lattices: cut into their sub-triangles
    n = data.normals if normals == "edited" else data.own_normals
    if n is None:
        raise ShadeEditError("the shape has no normals of its own (flat-shaded)")
    suffix = out.suffix.lower()
    mesh = _trimesh(data, n, flip_v=suffix != ".ply")
    if suffix == ".ply":
        from trimesh.exchange.ply import export_ply

        blob = export_ply(mesh, encoding="binary", vertex_normal=True)
    elif suffix == ".glb":
        from trimesh.exchange.gltf import export_glb

        blob = export_glb(mesh.scene(), include_normals=True, unitize_normals=False)
    else:
        from trimesh.exchange.gltf import export_gltf

        files = export_gltf(mesh.scene(), include_normals=True, unitize_normals=False,
                            embed_buffers=True)
        blob = files["model.gltf"]
    with atomic_output(out) as tmp, open(tmp, "wb") as f:
        f.write(blob)
    return out


# ------------------------------------------------------------------------ normal maps
def _size(size) -> tuple[int, int]:
    from .fileio import check_resolution

    w, h = (size, size) if np.ndim(size) == 0 else tuple(size)
    return check_resolution(w, h)


def _rasterize(uvs: np.ndarray, faces: np.ndarray, width: int, height: int,
               chunk: int = 1 << 21):
    """Texel centres inside each UV triangle: ``(texel index, triangle, barycentrics)``.

    Texel ``(row i, column j)`` has its centre at ``((j + 0.5) / W, (i + 0.5) / H)`` in
    Mitsuba's UVs (row 0 at v = 0, as its ``bitmap`` texture looks it up). Triangles reaching
    outside [0, 1] wrap around (the texture's default ``repeat``).
    """
    tri = uvs[faces] * (width, height) - 0.5  # texel-centre units: centre j sits at j
    lo = np.ceil(tri.min(axis=1)).astype(np.int64)
    hi = np.floor(tri.max(axis=1)).astype(np.int64)
    counts = np.maximum(hi - lo + 1, 0)
    (ax, ay), (bx, by), (cx, cy) = ((tri[:, k, 0], tri[:, k, 1]) for k in range(3))
    det = (bx - ax) * (cy - ay) - (cx - ax) * (by - ay)
    live = np.flatnonzero((det != 0) & (counts[:, 0] > 0) & (counts[:, 1] > 0))
    per = counts[live, 0] * counts[live, 1]
    out_index, out_face, out_bary = [], [], []
    start = 0
    bounds = np.cumsum(per)
    while start < len(live):
        end = int(np.searchsorted(bounds, (bounds[start - 1] if start else 0) + chunk,
                                  side="right"))
        end = max(end, start + 1)
        faces_here = live[start:end]
        n = per[start:end]
        f = np.repeat(faces_here, n)
        k = np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)
        nx = counts[f, 0]
        j = lo[f, 0] + k % nx
        i = lo[f, 1] + k // nx
        d = det[f]
        b1 = ((j - ax[f]) * (cy[f] - ay[f]) - (cx[f] - ax[f]) * (i - ay[f])) / d
        b2 = ((bx[f] - ax[f]) * (i - ay[f]) - (j - ax[f]) * (by[f] - ay[f])) / d
        b0 = 1.0 - b1 - b2
        eps = -1e-9
        inside = (b0 >= eps) & (b1 >= eps) & (b2 >= eps)
        out_index.append((i[inside] % height) * width + (j[inside] % width))
        out_face.append(f[inside])
        out_bary.append(np.clip(np.stack([b0, b1, b2], 1)[inside], 0.0, 1.0))
        start = end
    if not out_index:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 3))
    return np.concatenate(out_index), np.concatenate(out_face), np.concatenate(out_bary)


def _dp_du(p: np.ndarray, uv: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Per triangle, Mitsuba's dp/du (``Mesh::compute_surface_interaction``)."""
    p0, p1, p2 = (p[faces[:, k]] for k in range(3))
    uv0, uv1, uv2 = (uv[faces[:, k]] for k in range(3))
    dp0, dp1 = p1 - p0, p2 - p0
    duv0, duv1 = uv1 - uv0, uv2 - uv0
    det = duv0[:, 0] * duv1[:, 1] - duv0[:, 1] * duv1[:, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        return (duv1[:, 1:2] * dp0 - duv0[:, 1:2] * dp1) / det[:, None]


def normal_map(session, shape: str | None = None, size=1024, fill: bool = True
               ) -> tuple[np.ndarray, np.ndarray]:
    """The edited normals of a mesh with UVs, in the tangent frame of Mitsuba's ``normalmap``.

    Parameters
    ----------
    session
        The session holding the edit.
    shape
        The mesh's id (None: the session's default shape).
    size
        Texture side in texels, or ``(width, height)``.
    fill
        Give texels no triangle covers the value of the nearest covered texel (so that
        bilinear filtering at chart borders blends in nothing foreign).

    Returns
    -------
    normals
        ``(H, W, 3)`` float64 unit vectors ``(x, y, z)`` in the frame ``(s, t, n)``: ``n`` the
        normalised barycentric blend of the shape's own vertex normals (Mitsuba's
        ``sh_frame.n``; the face normal on a flat-shaded mesh), ``s`` = dp/du made orthogonal
        to ``n``, ``t = n x s``. ``(0, 0, 1)`` where nothing is edited.
    covered
        ``(H, W)`` bool: texels inside a UV triangle.
    """
    width, height = _size(size)
    data = mesh_data(session, shape)
    if data.uvs is None:
        raise ShadeEditError("the mesh has no texture coordinates: no normal map (export the"
                             " mesh with its normals instead)")
    p, f = data.world_positions, data.faces
    texel, face, bary = _rasterize(data.uvs, f, width, height)
    if data.world_own_normals is not None:
        n = _normalize(np.einsum("ij,ijk->ik", bary, data.world_own_normals[f[face]]))
    else:
        p0, p1, p2 = (p[f[face, k]] for k in range(3))
        n = _normalize(np.cross(p1 - p0, p2 - p0))
    dpdu = _dp_du(p, data.uvs, f)[face]
    s = _normalize(dpdu - n * np.einsum("ij,ij->i", n, dpdu)[:, None])
    t = np.cross(n, s)
    # Exactly what the BSDF interpolates (a zero blend: it keeps the shape's own normal),
    # and its lattices where faces have them.
    edited = np.einsum("ij,ijk->ik", bary, data.world_attribute[f[face]])
    edited = np.where((np.linalg.norm(edited, axis=1) > 0)[:, None], _normalize(edited), n)
    lattice = data.lattice
    if lattice is not None and len(lattice):
        from .edits.lattice import sample_at

        fine = np.flatnonzero(np.isin(face, lattice.faces))
        if len(fine):
            _, n_obj = sample_at(lattice, face[fine], bary[fine], data.edge[face[fine]])
            m = session.editable(shape)
            edited[fine] = _normalize(n_obj @ np.linalg.inv(m.to_world[:3, :3]))
    local = _normalize(np.stack([np.einsum("ij,ij->i", edited, v) for v in (s, t, n)], 1))
    out = np.zeros((height * width, 3))
    out[:, 2] = 1.0
    covered = np.zeros(height * width, bool)
    out[texel] = local
    covered[texel] = True
    out, covered = out.reshape(height, width, 3), covered.reshape(height, width)
    if fill and covered.any() and not covered.all():
        from scipy.ndimage import distance_transform_edt

        _, (ri, ci) = distance_transform_edt(~covered, return_indices=True)
        out = out[ri, ci]
    return out, covered


def export_normal_map(session, shape: str | None, path: str | os.PathLike, size=1024,
                      bits: int = 16) -> Path:
    """Write :func:`normal_map` as a texture for Mitsuba's ``normalmap`` BSDF.

    Apply it to the unedited shape (its own file, or :func:`export_mesh` with
    ``normals="own"``) with a ``bitmap`` texture with ``raw = true``::

        {"type": "normalmap",
         "normalmap": {"type": "bitmap", "filename": "normals.png", "raw": True},
         "use_shadowing_function": False,   # keeps the nested BSDF's value unchanged
         "bsdf": {"type": "diffuse", "reflectance": 0.6}}

    Parameters
    ----------
    session, shape, size
        As :func:`normal_map`.
    path
        ``.png`` (``bits`` per channel, 8 or 16, no gamma) or ``.exr`` (float32).
    bits
        PNG depth: 16 (the default) quantises normals to ~3e-5, 8 to ~4e-3.

    Returns
    -------
    Path
        ``path``.
    """
    import mitsuba as mi

    from .fileio import atomic_output, check_output

    out = check_output(path, kinds=MAP_EXTENSIONS)
    if bits not in (8, 16):
        raise ShadeEditError(f"bits must be 8 or 16, got {bits!r}")
    normals, _ = normal_map(session, shape, size)
    rgb = np.clip((normals + 1.0) / 2.0, 0.0, 1.0)
    if out.suffix.lower() == ".exr":
        bitmap = mi.Bitmap(rgb.astype(np.float32), mi.Bitmap.PixelFormat.RGB)
    else:
        top = (1 << bits) - 1
        dtype = np.uint16 if bits == 16 else np.uint8
        bitmap = mi.Bitmap(np.round(rgb * top).astype(dtype), mi.Bitmap.PixelFormat.RGB)
    bitmap.set_srgb_gamma(False)
    with atomic_output(out) as tmp:
        bitmap.write(tmp)
    return out
