"""Rendering a shot's frames on a Dask cluster: a local one, or a scheduler somewhere else.

The work is one task per frame still to render. Each worker process builds the
:class:`~.shot.Shot` from the :class:`~.spec.ShotSpec` once (a worker plugin; the scene, the
edits and the mesh sequences loaded and checked), keeps it while the shot lasts, and for each
of its frames renders it and writes its file itself, atomically
(:func:`~mi_shadeedit.fileio.write_image`). The client only hands out frame numbers, gathers
them as they finish and moves one progress bar for the whole shot; so the image files must be
reachable from the workers under the same paths (one machine, or a shared file system).

Frame f renders with seed ``seed + f`` whichever worker renders it: for a scene whose film
has a box filter (every bundled scene) the file is the one ``shadeedit render-sequence``
writes in one process, bit for bit, at any Dr.Jit thread count. What it takes: each pose's
vertex normals are summed in a fixed order (Mitsuba's atomics are not, on large meshes:
:func:`~mi_shadeedit.editable.vertex_normals`), and the process holds that one scene, as each
worker and the command do. Mitsuba compiles its virtual calls (materials, emitters) over every
instance alive in the process, so a Python process that holds several scenes at once runs
other kernels, and its frames may differ in the last bits (2e-7 seen). A wider filter
(Mitsuba's default, ``gaussian``) splats each sample into several pixels with float atomics,
whose order changes from run to run once Dr.Jit uses more than one thread: images then differ
in the last bits (about 1e-6), in one process as across processes.

Why Dask (``distributed``) rather than Ray: it is pure Python (about 2 MB installed against
Ray's 81 MB wheel) and runs no extra daemons (Ray's raylet and GCS), which matters on a
2-core machine; and it does what a render farm needs by default: the scheduler gives the
tasks of a worker that dies to another one (up to ``allowed-failures`` deaths per task), and
the worker's nanny starts the process again, which rebuilds the shot. A killed worker can
leave only a temporary file (atomic writes): later writes into the folder remove it, and so
does the end of the shot.

Examples
--------
>>> spec = ShotSpec("figure.xml", edits="figure_edits.json",
...                 meshes=((None, "walk/body_####.ply"),))
>>> render_on_cluster(spec, "out/frame_####.exr", spp=64, workers=2)     # this machine
>>> render_on_cluster(spec, "/shared/out/frame_####.png", address="tcp://farm:8786")
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import hashlib
import logging
import os
import signal
import sys
import threading
import time
import uuid
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor

from ..errors import MissingExtra, ShadeEditError

try:
    import dask
    import distributed
    from distributed import KilledWorker, WorkerPlugin, as_completed
except ImportError:  # an optional dependency
    raise MissingExtra("rendering on a cluster needs Dask: pip install 'mi_shadeedit[farm]'"
                       " (in a clone: pip install '.[farm]')") from None

from ..fileio import remove_stale_temp_files, write_image
from ..values import MAX_SPP, number, one_line, show
from .output import SequenceResult, frame_files, pending, progress_bar, remove_if_empty
from .shot import Shot
from .spec import ShotSpec

__all__ = ["render_on_cluster"]

#: Worker processes of a local cluster when ``workers`` is not given.
DEFAULT_WORKERS = 2
#: Seconds to wait for a scheduler given by address before saying it cannot be reached.
CONNECT_TIMEOUT = 5.0
#: Deaths of workers a frame may see before the scheduler gives it up (Dask's default: 3).
ALLOWED_FAILURES = 5

#: Dask's own periodic work in a local cluster's processes, made rarer: its statistical
#: profiler (every 10 ms, for a dashboard a farm does not open), the event loop's watchdog
#: (20 ms), the GIL monitor and the system and memory monitors. Idle, a 1-worker cluster then
#: costs 2% of a core instead of 12%, which a worker's frames otherwise lose (measured on 2
#: cores; the workers pass it on to the processes they start).
QUIET = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "500ms",
    "distributed.admin.system-monitor.interval": "2s",
    "distributed.admin.system-monitor.gil.enabled": False,
    "distributed.worker.memory.monitor-interval": "1s",
}

# The shots this process has built, by plugin name: a worker keeps one per shot it renders.
_SHOTS: dict[str, Shot] = {}
_SHOTS_LOCK = threading.Lock()


# ------------------------------------------------------------------ on a worker
def _shot(name: str, spec: ShotSpec) -> Shot:
    """This process's shot ``name``, built from ``spec`` on first use.

    The worker plugin builds it when it joins; a task may still get here first (a restarted
    worker runs tasks while its plugins set up), so the lock makes it wait for that build.
    """
    with _SHOTS_LOCK:
        shot = _SHOTS.get(name)
        if shot is None:
            shot = _SHOTS[name] = spec.build()
        return shot


def _render_frame(name: str, spec: ShotSpec, frame: int, spp: int | None, seed: int,
                  path: str) -> int:
    """The task: render ``frame`` and write its file (atomically); returns the frame."""
    # Unpickling this function imported mi_shadeedit, so drjit found its LLVM before loading.
    shot = _shot(name, spec)
    write_image(path, shot.render(frame, spp=spp, seed=seed))
    return frame


def _adopt(name: str, spec: ShotSpec, prepared: dict) -> None:
    """Give this worker's shot the lookups the client located (run on every worker; one
    that starts again later locates them itself)."""
    _shot(name, spec).adopt(prepared)


def _remove_stale(folders: list[str]) -> list[str]:
    """Stale temporary files removed from ``folders`` (run on each worker, for its host)."""
    return [n for folder in folders for n in remove_stale_temp_files(folder)]


class ShotPlugin(WorkerPlugin):
    """Builds the shot on each worker as it joins (restarted ones too), drops it at the end."""

    def __init__(self, name: str, spec: ShotSpec):
        self.name, self.spec = name, spec

    async def setup(self, worker) -> None:
        # In a thread: building takes seconds, and the worker must keep answering meanwhile.
        await asyncio.to_thread(_shot, self.name, self.spec)

    def teardown(self, worker) -> None:
        with _SHOTS_LOCK:
            shot = _SHOTS.pop(self.name, None)
        if shot is not None:
            shot.close()


# ------------------------------------------------------------------ in the client
def _plugin_name(spec: ShotSpec, run: str) -> str:
    # One per run: two runs on one long-lived cluster, even of the same shot, never share one
    # (a plugin registered under a name that exists replaces it, and drops its shot).
    return f"shadeedit-shot-{hashlib.sha1(repr(spec).encode()).hexdigest()[:10]}-{run}"


@contextlib.contextmanager
def _quiet(level: int = logging.ERROR) -> Iterator[None]:
    """Dask's own loggers at ``level``: a killed worker or a refused connection is ours to say."""
    loggers = [logging.getLogger(n) for n in ("distributed", "tornado")]
    old = [lg.level for lg in loggers]
    for lg in loggers:
        lg.setLevel(level)
    try:
        yield
    finally:
        for lg, lv in zip(loggers, old, strict=True):
            lg.setLevel(lv)


@contextlib.contextmanager
def _client(workers: int | None, address: str | None) -> Iterator[distributed.Client]:
    """A client of a new local cluster (closed on the way out), or of the scheduler at
    ``address``."""
    if address is not None:
        try:
            client = distributed.Client(address, timeout=CONNECT_TIMEOUT, set_as_default=False)
        except (OSError, TimeoutError, ValueError) as e:
            raise ShadeEditError(f"cannot reach the Dask scheduler at {one_line(address)}:"
                                 f" {one_line(str(e)) or type(e).__name__}") from None
        try:
            yield client
        finally:
            client.close()
        return
    n = DEFAULT_WORKERS if workers is None else workers
    # Each nanny sets its workers' variables (OMP_NUM_THREADS=1, PYTHONHASHSEED, ...) in this
    # process's environment before it spawns them; they are put back once the cluster is gone.
    keys = [*dask.config.get("distributed.nanny.pre-spawn-environ", {}), "PYTHONHASHSEED",
            "__DASK_PARENT_PID"]
    saved = {k: os.environ.get(k) for k in keys}
    # Dr.Jit keeps its own threads (one per core) in each worker: on 2 cores, 2 workers at one
    # thread each rendered no faster (7.5 s a frame against 7.2 s), and with one thread
    # Mitsuba's EXR writer hangs (drjit 1.5 / mitsuba 3.9.1: its OpenEXR tasks wait on that pool).
    # The scheduler runs in this process: it reads allowed-failures when it starts.
    # numpy's threads: Dask pins them to 1 per worker; a frame's pose (numpy) then takes the
    # cores the workers leave (one worker on 2 cores: 2 threads, 10% faster frames).
    blas = str(max(1, (os.cpu_count() or 1) // n))
    environ = {**dask.config.get("distributed.nanny.pre-spawn-environ", {}),
               "OMP_NUM_THREADS": blas, "MKL_NUM_THREADS": blas, "OPENBLAS_NUM_THREADS": blas}
    # glibc handing freed memory back at once (Dask's 64 KiB threshold) made the frames'
    # large numpy temporaries 5-10% slower to allocate.
    environ.pop("MALLOC_TRIM_THRESHOLD_", None)
    with dask.config.set({"distributed.scheduler.allowed-failures": ALLOWED_FAILURES,
                          "distributed.nanny.pre-spawn-environ": environ, **QUIET}):
        cluster = distributed.LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                           dashboard_address=None, silence_logs=logging.ERROR)
    try:
        client = distributed.Client(cluster, set_as_default=False)
        try:
            client.wait_for_workers(n)
            yield client
        finally:
            client.close()
    finally:
        if sys.exc_info()[0] is not None:
            _kill_workers(cluster)  # interrupted or failed: no frame is waited for
        cluster.close()
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _kill_workers(cluster) -> None:
    """Kill a local cluster's worker processes at once (its close would wait seconds for
    workers busy in a render). Frames are written atomically: a killed worker leaves at most
    a temporary file, which the caller removes once the cluster is closed."""
    for nanny in list(getattr(cluster, "workers", {}).values()):
        pid = getattr(getattr(getattr(nanny, "process", None), "process", None), "pid", None)
        if pid:
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGKILL)


def _check_target(workers, address) -> tuple[int | None, str | None]:
    if workers is not None and address is not None:
        raise ShadeEditError("give workers (a local cluster) or address (a running scheduler),"
                             " not both")
    if workers is not None:
        workers = number(workers, "workers", lo=1, hi=1024, integer=True)
    if address is not None and (not isinstance(address, str) or not address.strip()):
        raise ShadeEditError(f"address must be a Dask scheduler's address such as"
                             f" 'tcp://host:8786', got {show(address)}")
    return workers, address


def render_on_cluster(spec: ShotSpec, output, spp: int | None = None, seed: int = 0,
                      frames=None, resume: bool = True, progress: bool = True,
                      workers: int | None = None, address: str | None = None, *,
                      _on_frame: Callable | None = None) -> SequenceResult:
    """Render a shot's frames to numbered files on a Dask cluster (see the module notes).

    Parameters
    ----------
    spec
        The shot, as files every worker can read.
    output
        The frame files, e.g. ``"out/frame_####.exr"`` (PNG, JPEG or EXR), written by the
        workers.
    spp, seed
        Samples per pixel (None: the scene's) and the shot's seed (frame f renders with
        seed + f).
    frames
        Which of the shot's frames (default: all).
    resume
        Skip frames whose files exist (False: render every frame again).
    progress
        Show one progress bar for the shot.
    workers
        Worker processes of a new cluster on this machine (default 2), closed at the end.
    address
        Instead, the scheduler of a running cluster (``"tcp://host:8786"``).

    Returns
    -------
    SequenceResult
        The frames' files, those rendered now and those skipped.

    Raises
    ------
    ShadeEditError
        Before anything is sent to a worker: the spec's errors (scene, edits, sequences,
        frames outside them), output paths that cannot be written, a scheduler that does not
        answer. Later: a frame whose render failed, or that outlived
        :data:`ALLOWED_FAILURES` workers.
    """
    start = time.perf_counter()
    if not isinstance(spec, ShotSpec):
        raise ShadeEditError(f"spec must be a ShotSpec, got {type(spec).__name__}")
    workers, address = _check_target(workers, address)
    if spp is not None:
        spp = number(spp, "spp", lo=1, hi=MAX_SPP, integer=True)
    seed = number(seed, "seed", lo=0, hi=2**32 - 1, integer=True)

    # Every check here, once, before a worker starts: the user gets one line, not a worker's.
    spec = spec.absolute()
    shot = spec.build()
    made: list = []
    try:
        frames = shot.frames if frames is None else shot.check_frames(frames)
        paths = frame_files(output, frames, shot.inputs(), made)
    except BaseException:
        shot.close()
        remove_if_empty(made)
        raise
    try:
        return _render_frames(spec, shot, paths, frames, resume, spp, seed, progress,
                              workers, address, start, _on_frame)
    finally:
        # Once the cluster is gone: the temporary files of workers killed on the way out.
        for folder in sorted({os.path.dirname(os.path.abspath(p)) for p in paths.values()}):
            remove_stale_temp_files(folder)
        remove_if_empty(made)


def _render_frames(spec, shot, paths, frames, resume, spp, seed, progress, workers, address,
                   start, _on_frame) -> SequenceResult:
    """:func:`render_on_cluster` once its checks passed (``paths`` made)."""
    import mitsuba as mi

    todo = pending(paths, resume)
    result = SequenceResult(paths, skipped=[f for f in frames if f not in todo])
    if not todo:
        shot.close()
        result.seconds = time.perf_counter() - start
        return result
    # Workers render in the variant the spec resolved to here, not in their own default.
    spec = dataclasses.replace(spec, variant=mi.variant())
    name = _plugin_name(spec, uuid.uuid4().hex[:8])
    # Workers may run in other folders: they get absolute paths.
    targets = {f: os.path.abspath(p) for f, p in paths.items()}
    folders = sorted({os.path.dirname(p) for p in targets.values()})
    with _quiet(), contextlib.ExitStack() as stack:
        # The cluster starts, and its workers build the shot, while this process locates the
        # lookups once for all of them (seconds each would spend): those of the first frame,
        # whose edits the other frames share but for their keys.
        pool = stack.enter_context(ThreadPoolExecutor(1))

        def start_cluster() -> distributed.Client:
            client = stack.enter_context(_client(workers, address))
            client.register_plugin(ShotPlugin(name, spec), name=name)
            return client

        starting = pool.submit(start_cluster)
        try:
            shot.prepare(todo[0])
            prepared = shot.prepared()
        except BaseException:
            with contextlib.suppress(Exception):
                starting.result()
            raise
        finally:
            shot.close()
            del shot
        client = starting.result()
        bar = stack.enter_context(progress_bar(len(frames), len(result.skipped), progress))
        futures = {}
        try:
            client.run(_adopt, name, spec, prepared)
            for i, f in enumerate(todo):
                fut = client.submit(_render_frame, name, spec, f, spp, seed,
                                    targets[f], key=f"{name}-frame-{f}",
                                    priority=len(todo) - i)  # in frame order, as far as it goes
                futures[fut] = f
            for fut in as_completed(futures, loop=client.loop):
                try:
                    done = fut.result()
                except KilledWorker:
                    raise ShadeEditError(
                        f"frame {futures[fut]}: every worker that rendered it died, one after"
                        " another, and the scheduler gave it up; see the workers' logs (out of"
                        " memory?)") from None
                result.rendered.append(done)
                bar.update(1)
                if _on_frame is not None:  # tests: act while other frames are in flight
                    _on_frame(client, done)
        finally:
            client.cancel(list(futures))
            # Interrupted on a local cluster: its workers are killed next (asking them
            # anything would wait for the frames they are busy with; their temporary files
            # are removed once they are gone).
            if address is not None or sys.exc_info()[0] is None:
                with contextlib.suppress(Exception):
                    client.unregister_worker_plugin(name)
                # A worker killed while writing left its temporary file; its pid is gone now.
                with contextlib.suppress(Exception):
                    client.run(_remove_stale, folders)
            for folder in folders:
                remove_stale_temp_files(folder)
    result.rendered.sort()
    result.seconds = time.perf_counter() - start
    return result
