"""Test scenes around one mesh, and the per-pixel reference of an edited render.

Per pixel: the surface point X the render shades (from Mitsuba's ``aov`` integrator with the
same seed), located on the mesh with libigl's closest points (the product uses fcpw), L(X)
evaluated exactly there by the product's host evaluator (``edits.evaluate.lookup``: the
definition of an edit on a mesh, which ``tests/test_charts.py`` checks against analytic
references on planes and cylinders, and by what a user sees), the normal at L(X) blended in
numpy from the reference's own vertex normals, the view direction from L(X) to the eye, and
equation (3) in numpy. What this checks is that the *render* is exact at every pixel: the
renderer only ever interpolates (vertex attributes, sample lattices). Pixels in shadow, at
silhouettes, at the terminator, and next to a jump of the lookup (where L crosses a crease
of split normals, or a split's dividing line: there a pixel's value depends on where in it
the sample falls) are left out.
"""

from __future__ import annotations

import mitsuba as mi
import numpy as np
import reference as ref

import mi_shadeedit as se

SCENE = """<scene version="3.0.0">
    <integrator type="direct">
        <integer name="emitter_samples" value="1"/>
        <integer name="bsdf_samples" value="0"/>
    </integrator>
    <sensor type="perspective">
        <float name="fov" value="{fov}"/>
        <transform name="to_world">
            <lookat origin="{origin}" target="{target}" up="0, 0, 1"/>
        </transform>
        <sampler type="independent"><integer name="sample_count" value="1"/></sampler>
        <film type="hdrfilm">
            <integer name="width" value="{size}"/><integer name="height" value="{size}"/>
            <string name="pixel_format" value="rgb"/><rfilter type="box"/>
        </film>
    </sensor>
    <shape type="{kind}" id="{name}">
        <string name="filename" value="{filename}"/>
        <transform name="to_world">{to_world}</transform>
        <bsdf type="shadeedit">
            <float name="kd" value="0.6"/><float name="ks" value="0.4"/>
            <float name="exponent" value="{exponent}"/>
        </bsdf>
    </shape>
    <emitter type="directional">
        <vector name="direction" value="{light}"/>
        <rgb name="irradiance" value="1"/>
    </emitter>
</scene>
"""


def write_scene(folder, filename, name="mesh", size=96, light=(1.0, 1.5, -1.0),
                origin=(0, -4.5, 1.0), target=(0, 0, 0), fov=32, to_world="", exponent=30):
    """An XML scene with one mesh file (OBJ or PLY) under a directional light."""
    kind = "obj" if str(filename).endswith(".obj") else "ply"
    path = folder / f"{name}.xml"
    path.write_text(SCENE.format(
        fov=fov, origin=", ".join(map(str, origin)), target=", ".join(map(str, target)),
        size=size, kind=kind, name=name, filename=filename, to_world=to_world,
        light=", ".join(map(str, light)), exponent=exponent))
    return path


def object_mesh(session, shape=None):
    """Object-space (V, F) of an editable mesh, read back through Mitsuba (file coordinates)."""
    m = session.editable(shape)
    return m.rest, m.faces


def pixel_points(session, seed=0):
    """World hit points, Mitsuba's shading normals and a hit mask per pixel (1 spp)."""
    aov = mi.load_dict({"type": "aov", "aovs": "p:position,n:sh_normal,d:depth"})
    img = np.array(mi.render(session.scene, sensor=session.sensor, integrator=aov, spp=1,
                             seed=seed), np.float64)
    return img[..., 0:3], img[..., 3:6], img[..., 6] > 0


def lit(session, p_world, n_world, light):
    """Whether each point sees the directional light (Mitsuba's own ray test)."""
    l = -np.asarray(light, float) / np.linalg.norm(light)  # noqa: E741
    o = p_world + 1e-4 * n_world
    ray = mi.Ray3f(mi.Point3f(*o.T.astype(np.float32)),
                   mi.Vector3f(*np.broadcast_to(l, o.shape).T.astype(np.float32)))
    return ~np.array(session.scene.ray_test(ray))


def lookup(session, drags, x, shape=None, mode=None):
    """L at object-space points on the mesh: (looked-up points, triangles, barycentrics).

    The points are located with libigl; L is the product's exact host evaluation.
    """
    from mi_shadeedit.edits.evaluate import lookup as exact
    from mi_shadeedit.geometry import SurfacePoints

    V, F = object_mesh(session, shape)
    m = session.editable(shape)
    c, tri, bary = ref.closest_on_mesh(x, V, F)
    looked = exact(list(drags), SurfacePoints(c, tri, bary), m.surface,
                   mode or m.edits.mode)
    if looked.face is None:  # a mesh edited as a sphere: its lookups are points only
        _, t, b = ref.closest_on_mesh(looked.p, V, F)
        return looked.p, t, b
    return looked.p, looked.face, looked.bary


def reference(session, drags, normals, light, seed=0, view="lookup", shape=None,
              kd=0.6, ks=0.4, exponent=30):
    """Equation (3) per pixel with L(X) exact; returns (value, usable mask).

    ``normals``: the reference's vertex normals (object space) of the mesh.
    """
    V, F = object_mesh(session, shape)
    m = session.editable(shape)
    p_world, n_true, hit = pixel_points(session, seed)
    h, w = hit.shape
    pw, nt = p_world.reshape(-1, 3), n_true.reshape(-1, 3)
    x = (pw - m.to_world[:3, 3]) @ np.linalg.inv(m.to_world[:3, :3]).T
    looked, tri, bary = lookup(session, drags, np.where(hit.reshape(-1, 1), x, V[0]), shape)
    n_obj = ref.mesh_normal(normals, F, tri, bary)
    n = n_obj @ np.linalg.inv(m.to_world[:3, :3])  # normals transform by the inverse transpose
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    eye = np.array(session.sensor.world_transform().matrix, np.float64).reshape(4, 4)[:3, 3]
    looked_world = looked @ m.to_world[:3, :3].T + m.to_world[:3, 3]
    v_true = eye - pw
    v_true /= np.linalg.norm(v_true, axis=1, keepdims=True)
    v = eye - looked_world if view == "lookup" else v_true
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    lvec = np.broadcast_to(-np.asarray(light, float) / np.linalg.norm(light), pw.shape)
    value = ref.phong_lambert(n, v, lvec, kd, ks, exponent, n_true=nt, v_true=v_true)
    cos_view = np.sum(v_true * nt, -1)
    cos_light = np.sum(lvec * nt, -1)
    cos_lookup = np.sum(lvec * n, -1)
    usable = (hit.ravel() & (cos_view > 0.25) & (np.abs(cos_light) > 0.1)
              & (np.abs(cos_lookup) > 0.05) & lit(session, pw, nt, light))
    usable = erode(usable.reshape(h, w) & ~lookup_jumps(n.reshape(h, w, 3),
                                                        looked_world.reshape(h, w, 3),
                                                        pw.reshape(h, w, 3)))
    return value.reshape(h, w), usable


def lookup_jumps(n, looked, p, angle=20.0, factor=8.0):
    """Pixels next to a jump of the lookup: the looked-up normal turns by more than
    ``angle`` degrees to a neighbour (a crease), or the looked-up point moves ``factor``
    times further than the surface point does (a split's line); and next to a jump of the
    surface itself (one part of the object in front of another): the surface point moves
    ``factor`` times further than it typically does from pixel to pixel."""
    cos = np.cos(np.radians(angle))
    out = np.zeros(n.shape[:2], bool)
    steps = [np.linalg.norm(np.diff(p, axis=axis), axis=-1) for axis in (0, 1)]
    typical = np.median(np.concatenate([x[x > 0] for x in steps]))
    for axis in (0, 1):
        a = [slice(None)] * 2
        b = [slice(None)] * 2
        a[axis], b[axis] = slice(1, None), slice(None, -1)
        a, b = tuple(a), tuple(b)
        turn = np.sum(n[a] * n[b], -1) < cos
        step = np.linalg.norm(p[a] - p[b], axis=-1)
        jump = turn | (np.linalg.norm(looked[a] - looked[b], axis=-1) > factor * step)
        jump |= step > factor * typical
        out[a] |= jump
        out[b] |= jump
    return out


def erode(mask):
    """Drop pixels next to an unusable one (silhouettes, shadow and terminator edges)."""
    out = mask.copy()
    out[1:] &= mask[:-1]
    out[:-1] &= mask[1:]
    out[:, 1:] &= mask[:, :-1]
    out[:, :-1] &= mask[:, 1:]
    return out


def render(session, seed=0):
    return session.render(spp=1, seed=seed)[..., 0]


__all__ = ["erode", "object_mesh", "pixel_points", "reference", "render", "se", "write_scene"]
