import os
import sys
from pathlib import Path

import numpy as np
import pytest

import mi_shadeedit as se

ROOT = Path(__file__).resolve().parents[1]
SPHERE_XML = ROOT / "scenes" / "sphere.xml"
sys.path.insert(0, str(Path(__file__).parent))

se.register(os.environ.get("MI_SHADEEDIT_TEST_VARIANT", "llvm_ad_rgb"))

import mitsuba as mi  # noqa: E402

# Scene defaults of scenes/sphere.xml that the references need.
LIGHT = np.array([1.0, 1.5, -1.0])
DISTANCE = 4.5


@pytest.fixture(autouse=True)
def _sigint_as_python_has_it():
    """Ctrl-C handling as a user's shell gives a command in the foreground, before each test.

    A job started in the background by a non-interactive shell (``pytest ... &`` in a
    script) starts with SIGINT *ignored* (POSIX), so Python installs no handler and every
    test that sends SIGINT to itself or to a child sees nothing happen (the CLI rightly
    leaves an ignored SIGINT ignored). This is what failed the SIGINT tests of fresh-clone
    runs started that way (reproduced: ``bash -c 'pytest tests/test_signals.py & wait'``).
    Python's own handler is installed (also over an ignored SIGINT) and the signal unblocked.
    """
    import signal
    import threading

    if threading.current_thread() is threading.main_thread():
        handler = signal.getsignal(signal.SIGINT)
        if not callable(handler) or handler is signal.SIG_IGN:
            handler = signal.default_int_handler
        signal.signal(signal.SIGINT, handler)
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    yield


@pytest.fixture
def small_session():
    """The paper's sphere at 96x96."""
    return se.Session(SPHERE_XML, width=96, height=96)


def positions(session, sensor=None, spp=1, seed=0):
    """Per-pixel world hit positions of the camera samples a render with ``seed`` uses.

    The ``aov`` integrator draws its camera rays from the same sampler dimensions as
    ``direct``, so with the same seed and 1 spp these are the very points a render shades.
    Returns (H, W, 3) positions and an (H, W) hit mask.
    """
    aov = mi.load_dict({"type": "aov", "aovs": "p:position,d:depth"})
    sensor = sensor or session.sensor
    img = np.array(mi.render(session.scene, sensor=sensor, integrator=aov, spp=spp, seed=seed))
    return img[..., 0:3].astype(np.float64), img[..., 3] > 0


def camera_origin(sensor):
    m = np.array(sensor.world_transform().matrix, dtype=np.float64).reshape(4, 4)
    return m[:3, 3]


def reference_render(session, sensor=None, seed=0, lookup=None, kd=0.6, ks=0.4, exponent=30,
                     normalization="paper", light=LIGHT, center=(0, 0, 0), radius=1.0,
                     view="lookup"):
    """Equation (3) per pixel on the analytic sphere, at the render's own sample points.

    Rays from the camera through each pixel's sample are intersected with the analytic sphere
    in numpy; ``lookup`` (a function of (N, 3) object points, default identity) gives the point
    whose normal shades each hit. The view direction runs from the looked-up point to the eye
    (``view="lookup"``, the paper's) or from the hit itself (``"true"``). Returns the (H, W)
    reference, the hit mask, the true normals and the cosine between the normal and the light
    (for masking silhouettes).
    """
    import reference as ref

    sensor = sensor or session.sensor
    p, hit = positions(session, sensor, seed=seed)
    h, w = hit.shape
    o = camera_origin(sensor)
    d = (p - o).reshape(-1, 3)
    d /= np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-300)
    origins = np.broadcast_to(o, d.shape)
    t = ref.intersect_sphere(origins, d, center, radius)
    x = origins + t[:, None] * d
    c = np.asarray(center, float)
    n_true = (x - c) / radius
    looked = x if lookup is None else lookup(np.nan_to_num(x))
    n = (looked - c) / np.linalg.norm(looked - c, axis=-1, keepdims=True)
    lvec = -np.asarray(light, float) / np.linalg.norm(light)
    lvec = np.broadcast_to(lvec, d.shape)
    v = -d
    if view == "lookup":
        v = o - looked
        v = v / np.linalg.norm(v, axis=-1, keepdims=True)
    value = ref.phong_lambert(n, v, lvec, kd, ks, exponent, normalization, n_true=n_true,
                              v_true=-d)
    cos_view = np.sum(-d * n_true, -1)
    cos_light = np.sum(lvec * n_true, -1)
    return (
        value.reshape(h, w),
        hit & np.isfinite(t).reshape(h, w),
        cos_view.reshape(h, w),
        cos_light.reshape(h, w),
        x.reshape(h, w, 3),
    )
