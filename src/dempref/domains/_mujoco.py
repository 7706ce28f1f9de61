"""Plumbing shared by the MuJoCo domains (tosser, fetch): import, state layout, rendering.

Importing this module imports :mod:`mujoco`. On Linux it first sets
``MUJOCO_GL=egl`` unless the variable is already set, so that offscreen
rendering works without a display (headless servers, CI). The variable is read
by MuJoCo when it is first imported, so it only takes effect if this module is
imported before anything else imports ``mujoco``; set it yourself otherwise.

**One GL thread per process.** An OpenGL context can be current in one thread
only, and an EGL context made current in one thread cannot be made current in
another (``EGL_BAD_ACCESS``; several threads at once crash the process). So
every GL call of the process — making a :class:`mujoco.Renderer`, drawing a
frame, freeing it — runs on one thread, started on the first render. A render
called from any thread queues a job there and waits for its frames. The queue
holds at most :data:`MAX_QUEUED` renders (a caller waits for room, then gets
:class:`RenderingUnavailable`); it is served frame by frame, foreground
renders before background ones and oldest first, and a render cancelled
through its :class:`~dempref.domains.rendering.RenderTicket` ends before its
next frame. A background render therefore delays a foreground one by at most
one frame.
"""

from __future__ import annotations

import atexit
import itertools
import os
import sys
import threading
import time
import weakref
from collections.abc import Callable, Generator, Iterable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

from dempref.domains.rendering import RenderCancelled, RenderTicket, current_ticket
from dempref.errors import DemprefError, DependencyNotInstalled, InputError
from dempref.util._checks import check_positive_int

if sys.platform.startswith("linux"):
    os.environ.setdefault("MUJOCO_GL", "egl")

try:
    import mujoco
    import mujoco.rollout  # noqa: F401  (the native multithreaded batch rollout)
except ImportError:  # pragma: no cover - depends on the installation
    raise DependencyNotInstalled("mujoco", "domains") from None

__all__ = [
    "MAX_QUEUED",
    "OffscreenRenderer",
    "RenderingUnavailable",
    "frame_stride",
    "mujoco",
    "qpos_slice",
]

APP_RENDER_OPTIONS: Mapping[str, Any] = MappingProxyType(
    {
        "width": 320,
        "height": 240,
        "fps": 15,
        "shadows": False,
        "reflections": False,
    }
)
"""How the app renders a MuJoCo robot's clips: 320 x 240 at 15 frames per second without
shadows and reflections (a Tosser clip of 31 frames renders in about 0.4 s on one
software-GL core, against 2.9 s for 59 frames at 640 x 480 with them)."""

MAX_QUEUED = 32
"""Renders the GL thread holds at once (running and waiting)."""

QUEUE_TIMEOUT = 60.0
"""Seconds a caller waits for room in a full queue before giving up."""

_SIZES_KEPT = 3
"""GL contexts one renderer keeps, one per frame size, least recently used freed first."""


class RenderingUnavailable(DemprefError, RuntimeError):
    """Offscreen rendering failed: no OpenGL context could be made, or the GL thread is busy."""


def qpos_slice(model: mujoco.MjModel) -> slice:
    """Where ``qpos`` sits in a ``mjSTATE_FULLPHYSICS`` state vector (after the time)."""
    start = mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_TIME)
    return slice(start, start + model.nq)


def frame_stride(dt: float, fps: Any) -> int:
    """Number of simulation states between two frames shown at ``fps`` frames per second."""
    fps = check_positive_int("fps", fps)
    return max(1, round(1.0 / (fps * dt)))


# ----- the GL thread ---------------------------------------------------------------------------
@dataclass(eq=False)
class _Job:
    """Work for the GL thread: a generator advanced one step (one frame) at a time."""

    seq: int
    ticket: RenderTicket
    steps: Generator[None, None, Any]
    done: threading.Event = field(default_factory=threading.Event)
    result: Any = None
    error: BaseException | None = None


class _GLThread:
    """The thread that owns every GL context of the process (see the module docstring)."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._jobs: list[_Job] = []
        self._seq = itertools.count()
        self._renderers: weakref.WeakSet[OffscreenRenderer] = weakref.WeakSet()
        self._thread = threading.Thread(target=self._loop, name="dempref-mujoco-gl", daemon=True)
        self._thread.start()
        # Registered after MuJoCo's own exit hook (which ends the EGL display), so it runs
        # first (last registered, first run): contexts are freed while EGL is alive.
        atexit.register(self._close_all)

    def on_thread(self) -> bool:
        return threading.current_thread() is self._thread

    def run(self, steps: Generator[None, None, Any], ticket: RenderTicket | None = None) -> Any:
        """Queue ``steps`` and wait for its return value (raising what it raised)."""
        if self.on_thread():  # called back from a job: run it here, at once
            return _drain(steps)
        job = _Job(next(self._seq), ticket or current_ticket(), steps)
        deadline = time.monotonic() + QUEUE_TIMEOUT
        with self._cond:
            while len(self._jobs) >= MAX_QUEUED:
                left = deadline - time.monotonic()
                if left <= 0:
                    steps.close()
                    raise RenderingUnavailable(
                        f"offscreen MuJoCo rendering is busy: {MAX_QUEUED} renders have been "
                        f"queued for {QUEUE_TIMEOUT:.0f} s; try again later."
                    )
                self._cond.wait(left)
            self._jobs.append(job)
            self._cond.notify_all()
        job.done.wait()
        if job.error is not None:
            raise job.error
        return job.result

    def post(self, steps: Generator[None, None, Any]) -> None:
        """Queue ``steps`` without waiting (freeing contexts); never blocks."""
        if self.on_thread():
            _drain(steps)
            return
        with self._cond:
            self._jobs.append(_Job(next(self._seq), RenderTicket(), steps))
            self._cond.notify_all()

    def _loop(self) -> None:
        while True:
            with self._cond:
                while not self._jobs:
                    self._cond.wait()
                job = min(self._jobs, key=lambda j: (j.ticket.priority, j.seq))
            if job.ticket.cancelled:
                job.steps.close()
                self._finish(job, error=RenderCancelled("the render was cancelled."))
                continue
            try:
                next(job.steps)
            except StopIteration as stop:
                self._finish(job, result=stop.value)
            except BaseException as exc:  # noqa: BLE001 - handed to the waiting caller
                self._finish(job, error=exc)

    def _finish(self, job: _Job, *, result: Any = None, error: BaseException | None = None) -> None:
        with self._cond:
            self._jobs.remove(job)
            self._cond.notify_all()
        job.result, job.error = result, error
        job.done.set()

    def track(self, renderer: OffscreenRenderer) -> None:
        self._renderers.add(renderer)

    def _close_all(self) -> None:
        def steps() -> Generator[None, None, None]:
            for renderer in list(self._renderers):
                renderer._free_all()
            yield

        if self._thread.is_alive():
            try:
                self.run(steps())
            except Exception:  # noqa: BLE001 - exiting: nothing left to report to
                pass


def _drain(steps: Generator[None, None, Any]) -> Any:
    try:
        while True:
            next(steps)
    except StopIteration as stop:
        return stop.value


_GL: _GLThread | None = None
_GL_LOCK = threading.Lock()


def _gl() -> _GLThread:
    """The process's GL thread, started on first use."""
    global _GL
    with _GL_LOCK:
        if _GL is None:
            _GL = _GLThread()
        return _GL


# ----- renderers -------------------------------------------------------------------------------
class OffscreenRenderer:
    """Frames of one model, drawn on the process's GL thread; safe from any thread.

    A :class:`mujoco.Renderer` (a GL context) is made on the GL thread per frame
    size on first use and reused; at most :data:`_SIZES_KEPT` sizes are kept.

    Args:
        model: the model to draw; its offscreen buffer is enlarged when a larger
            frame is asked for (this does not change the physics).
    """

    def __init__(self, model: mujoco.MjModel) -> None:
        self._model = model
        self._renderers: dict[tuple[int, int], mujoco.Renderer] = {}  # used on the GL thread only

    def _get(self, width: int, height: int) -> mujoco.Renderer:
        """The renderer of this size (on the GL thread)."""
        key = (width, height)
        if key in self._renderers:
            self._renderers[key] = self._renderers.pop(key)  # most recently used last
            return self._renderers[key]
        while len(self._renderers) >= _SIZES_KEPT:
            self._renderers.pop(next(iter(self._renderers))).close()
        buffer = self._model.vis.global_
        buffer.offwidth = max(int(buffer.offwidth), width)
        buffer.offheight = max(int(buffer.offheight), height)
        try:
            renderer = mujoco.Renderer(self._model, height=height, width=width)
        except Exception as exc:  # EGL / OSMesa / GLFW failures come as many types
            raise RenderingUnavailable(
                f"offscreen MuJoCo rendering is unavailable ({type(exc).__name__}: {exc}). "
                f"MUJOCO_GL={os.environ.get('MUJOCO_GL', '')!r}; on Debian/Ubuntu install the "
                "EGL/OpenGL libraries with `apt-get install libegl1 libgl1 libopengl0 "
                "libegl-mesa0 libgl1-mesa-dri`, or set MUJOCO_GL=osmesa before importing dempref."
            ) from exc
        self._renderers[key] = renderer
        _gl().track(self)
        return renderer

    def frames(
        self,
        data: mujoco.MjData,
        set_state: Callable[[mujoco.MjData, int], None],
        rows: Iterable[int],
        *,
        width: Any,
        height: Any,
        camera: str | int | mujoco.MjvCamera,
        shadows: bool = True,
        reflections: bool = True,
    ) -> list[np.ndarray]:
        """Draw one RGB frame ``(height, width, 3)`` uint8 per row of a trajectory.

        Runs on the GL thread; the caller waits (see the module docstring for the
        queue, and :mod:`dempref.domains.rendering` for priorities).

        Args:
            data: scratch data of the model, used on the GL thread only;
                ``set_state(data, row)`` writes the whole state of a row into it
                (positions at least) before each frame.
            rows: the rows to draw.
            width, height: frame size in pixels.
            camera: a camera name or id of the model, or a free camera.
            shadows, reflections: draw them (in software GL they take most of a
                frame's time: 95 ms against 11 ms for Tosser at 320 x 240 here).

        Raises:
            RenderingUnavailable: no GL context could be made, a frame failed, or
                the queue stayed full.
            RenderCancelled: the caller's ticket was cancelled.
        """
        width = check_positive_int("width", width)
        height = check_positive_int("height", height)
        if (
            isinstance(camera, str)
            and mujoco.mj_name2id(self._model, mujoco.mjtObj.mjOBJ_CAMERA, camera) < 0
        ):
            raise InputError(f"`camera` {camera!r} is not a camera of the model.")
        flags = {
            mujoco.mjtRndFlag.mjRND_SHADOW: bool(shadows),
            mujoco.mjtRndFlag.mjRND_REFLECTION: bool(reflections),
        }
        return _gl().run(self._frames(data, set_state, list(rows), width, height, camera, flags))

    def _frames(
        self,
        data: mujoco.MjData,
        set_state: Callable[[mujoco.MjData, int], None],
        rows: list[int],
        width: int,
        height: int,
        camera: str | int | mujoco.MjvCamera,
        flags: dict[Any, bool],
    ) -> Generator[None, None, list[np.ndarray]]:
        frames = []
        for row in rows:
            # Looked up every frame: a close() queued between two frames frees the renderer.
            renderer = self._get(width, height)
            try:
                set_state(data, row)
                mujoco.mj_forward(self._model, data)
                renderer.update_scene(data, camera=camera)
                for flag, on in flags.items():
                    renderer.scene.flags[flag] = on
                frames.append(renderer.render().copy())
            except DemprefError:
                raise
            except Exception as exc:  # EGL errors mid-render
                raise RenderingUnavailable(
                    f"offscreen MuJoCo rendering failed ({type(exc).__name__}: {exc})."
                ) from exc
            yield
        return frames

    def _free_all(self) -> None:
        """Free every GL context of this renderer (on the GL thread)."""
        while self._renderers:
            self._renderers.popitem()[1].close()

    def close(self) -> None:
        """Free the GL contexts (new ones are made on the next frame); from any thread."""
        if not self._renderers:
            return

        def steps() -> Generator[None, None, None]:
            self._free_all()
            yield

        _gl().run(steps())

    def __del__(self) -> None:
        # Collected in whatever thread dropped the last reference: free on the GL thread.
        renderers = getattr(self, "_renderers", None)
        if renderers and _GL is not None:

            def steps() -> Generator[None, None, None]:
                for renderer in renderers.values():
                    renderer.close()
                renderers.clear()
                yield

            _GL.post(steps())
