"""Plumbing shared by the MuJoCo domains (tosser, fetch): import, state layout, rendering.

Importing this module imports :mod:`mujoco`. On Linux it first sets
``MUJOCO_GL=egl`` unless the variable is already set, so that offscreen
rendering works without a display (headless servers, CI). The variable is read
by MuJoCo when it is first imported, so it only takes effect if this module is
imported before anything else imports ``mujoco``; set it yourself otherwise.
"""

from __future__ import annotations

import atexit
import functools
import os
import sys
import weakref
from collections.abc import Callable, Iterable
from typing import Any

import numpy as np

from dempref._checks import check_positive_int
from dempref.errors import DemprefError, DependencyNotInstalled, InputError

if sys.platform.startswith("linux"):
    os.environ.setdefault("MUJOCO_GL", "egl")

try:
    import mujoco
    import mujoco.rollout  # noqa: F401  (the native multithreaded batch rollout)
except ImportError:  # pragma: no cover - depends on the installation
    raise DependencyNotInstalled("mujoco", "domains") from None

__all__ = ["OffscreenRenderer", "RenderingUnavailable", "mujoco", "qpos_slice", "frame_stride"]


class RenderingUnavailable(DemprefError, RuntimeError):
    """No OpenGL context could be made for offscreen rendering."""


def qpos_slice(model: mujoco.MjModel) -> slice:
    """Where ``qpos`` sits in a ``mjSTATE_FULLPHYSICS`` state vector (after the time)."""
    start = mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_TIME)
    return slice(start, start + model.nq)


def frame_stride(dt: float, fps: Any) -> int:
    """Number of simulation states between two frames shown at ``fps`` frames per second."""
    fps = check_positive_int("fps", fps)
    return max(1, round(1.0 / (fps * dt)))


class OffscreenRenderer:
    """A :class:`mujoco.Renderer` made on first use, reused while the size stays the same.

    Args:
        model: the model to draw; its offscreen buffer is enlarged when a larger
            frame is asked for (this does not change the physics).
    """

    def __init__(self, model: mujoco.MjModel) -> None:
        self._model = model
        self._renderer: mujoco.Renderer | None = None
        self._size: tuple[int, int] | None = None
        self._at_exit: Callable[[], None] | None = None

    def _get(self, width: int, height: int) -> mujoco.Renderer:
        if self._renderer is not None and self._size == (width, height):
            return self._renderer
        self.close()
        buffer = self._model.vis.global_
        buffer.offwidth = max(int(buffer.offwidth), width)
        buffer.offheight = max(int(buffer.offheight), height)
        try:
            self._renderer = mujoco.Renderer(self._model, height=height, width=width)
        except Exception as exc:  # EGL / OSMesa / GLFW failures come as many types
            raise RenderingUnavailable(
                f"offscreen MuJoCo rendering is unavailable ({type(exc).__name__}: {exc}). "
                f"MUJOCO_GL={os.environ.get('MUJOCO_GL', '')!r}; on Debian/Ubuntu install the "
                "EGL/OpenGL libraries with `apt-get install libegl1 libgl1 libopengl0 "
                "libegl-mesa0 libgl1-mesa-dri`, or set MUJOCO_GL=osmesa before importing dempref."
            ) from exc
        self._size = (width, height)
        # Free the GL context before MuJoCo's own exit hook terminates the EGL display
        # (exit hooks run last-registered first), so that exiting prints no EGL errors.
        self._at_exit = functools.partial(_close_if_alive, weakref.ref(self))
        atexit.register(self._at_exit)
        return self._renderer

    def frames(
        self,
        data: mujoco.MjData,
        set_state: Callable[[mujoco.MjData, int], None],
        rows: Iterable[int],
        *,
        width: Any,
        height: Any,
        camera: str | int | mujoco.MjvCamera,
    ) -> list[np.ndarray]:
        """Draw one RGB frame ``(height, width, 3)`` uint8 per row of a trajectory.

        Args:
            data: scratch data of the model; ``set_state(data, row)`` writes the
                state of a row into it (positions at least).
            rows: the rows to draw.
            width, height: frame size in pixels.
            camera: a camera name or id of the model, or a free camera.
        """
        width = check_positive_int("width", width)
        height = check_positive_int("height", height)
        if (
            isinstance(camera, str)
            and mujoco.mj_name2id(self._model, mujoco.mjtObj.mjOBJ_CAMERA, camera) < 0
        ):
            raise InputError(f"`camera` {camera!r} is not a camera of the model.")
        renderer = self._get(width, height)
        frames = []
        for row in rows:
            set_state(data, row)
            mujoco.mj_forward(self._model, data)
            renderer.update_scene(data, camera=camera)
            frames.append(renderer.render().copy())
        return frames

    def close(self) -> None:
        """Free the GL context (a new one is made on the next frame)."""
        if self._renderer is not None:
            self._renderer.close()
        self._renderer = None
        self._size = None
        if self._at_exit is not None:
            atexit.unregister(self._at_exit)
            self._at_exit = None


def _close_if_alive(ref: weakref.ReferenceType[OffscreenRenderer]) -> None:
    renderer = ref()
    if renderer is not None:
        renderer.close()
