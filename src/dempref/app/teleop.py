"""Live keyboard teleoperation of simulator domains (Lunar Lander, Fetch), stepped on the server.

The browser cannot run Box2D or MuJoCo, so it asks the server to start an
episode (:meth:`TeleopManager.start`) and then to advance it, one request per
few control steps (:meth:`TeleopManager.step`), drawing the pose each answer
returns. Each episode has its own simulator (a Gymnasium environment reset
with the domain's fixed seed, or a MuJoCo ``MjData`` in Fetch's start state),
so a recorded action sequence rolls out exactly as
``domain.rollout_controls`` rolls it out later. Episodes live in memory only:
the browser submits the recorded per-step controls through the ordinary
``{"controls": ...}`` demonstration path when the person keeps one.

Resources are bounded: at most :data:`MAX_PER_SESSION` episodes per session
(starting another one closes the oldest), :data:`MAX_EPISODES` in all, and an
episode idle for :data:`IDLE_SECONDS` is closed.
"""

from __future__ import annotations

import secrets
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dempref.app.sessions import SERVER_TELEOP_DOMAINS as LIVE_DOMAINS
from dempref.app.sessions import AppError, Conflict, NotFound
from dempref.domains import Domain

MAX_PER_SESSION = 2
MAX_EPISODES = 32
IDLE_SECONDS = 120.0
MAX_REPEAT = 10
"""Most control steps one step request may advance (the action is held for each)."""


class Busy(AppError):
    status = 503


@dataclass
class Episode:
    """One live teleoperated episode."""

    id: str
    session_id: str
    domain: Domain
    sim: Any
    t: int = 0
    done: bool = False
    reason: str | None = None
    touched: float = field(default_factory=time.monotonic)
    lock: threading.Lock = field(default_factory=threading.Lock)


class _LanderSim:
    """A private LunarLander environment of the domain, reset with its seed."""

    def __init__(self, domain: Any) -> None:
        self.env = domain.make_env()
        self.env.reset(seed=domain.seed)
        self.dtype = domain.action_dtype

    def scene(self) -> dict[str, Any]:
        u = self.env.unwrapped
        terrain = [[float(p[0][0]), float(p[0][1])] for p in u.sky_polys]
        terrain.append([float(u.sky_polys[-1][1][0]), float(u.sky_polys[-1][1][1])])
        return {
            "kind": "lander",
            "width": float(u.sky_polys[-1][1][0]),
            "height": float(u.sky_polys[0][2][1]),
            "terrain": terrain,
            "helipad": [float(u.helipad_x1), float(u.helipad_x2), float(u.helipad_y)],
        }

    def pose(self) -> dict[str, Any]:
        u = self.env.unwrapped
        return {
            "x": float(u.lander.position[0]),
            "y": float(u.lander.position[1]),
            "angle": float(u.lander.angle),
            "legs": [bool(leg.ground_contact) for leg in u.legs],
        }

    def step(self, action: np.ndarray) -> bool:
        _, _, terminated, truncated, _ = self.env.step(action.astype(self.dtype))
        return bool(terminated or truncated)

    def close(self) -> None:
        self.env.close()


class _FetchSim:
    """Fetch's control step on a private ``MjData`` (the model is shared, read-only)."""

    def __init__(self, domain: Any) -> None:
        import mujoco

        self.domain = domain
        self.data = mujoco.MjData(domain.model)
        domain.stepper.reset(self.data, domain.start)
        self.grip = domain.start_gripper

    def scene(self) -> dict[str, Any]:
        s = self.domain.scene
        return {
            "kind": "fetch",
            "table": {"pos": list(s.table_pos), "half": list(s.table_half_size)},
            "obstacle": {"pos": list(s.obstacle_pos), "half": list(s.obstacle_half_size)},
            "goal": list(s.goal),
        }

    def pose(self) -> dict[str, Any]:
        return {"grip": [float(v) for v in self.grip]}

    def step(self, action: np.ndarray) -> bool:
        self.grip = self.domain.stepper.run(self.data, action[None, :])[1]
        return False

    def close(self) -> None:
        pass


class TeleopManager:
    """Live teleoperation episodes in memory, bounded in number and idle time."""

    def __init__(
        self,
        *,
        max_per_session: int = MAX_PER_SESSION,
        max_episodes: int = MAX_EPISODES,
        idle_seconds: float = IDLE_SECONDS,
    ) -> None:
        self.max_per_session = max_per_session
        self.max_episodes = max_episodes
        self.idle_seconds = idle_seconds
        self._episodes: dict[str, Episode] = {}
        self._lock = threading.Lock()

    def _close(self, episode: Episode) -> None:
        self._episodes.pop(episode.id, None)
        with episode.lock:
            if episode.reason != "closed":
                episode.done, episode.reason = True, "closed"
                episode.sim.close()

    def _expire(self) -> None:
        now = time.monotonic()
        for episode in list(self._episodes.values()):
            if now - episode.touched > self.idle_seconds:
                self._close(episode)

    def start(self, session_id: str, domain_name: str, domain: Domain) -> dict[str, Any]:
        """Start an episode; returns its id, the scene to draw and the first pose."""
        if domain_name not in LIVE_DOMAINS:
            raise Conflict(f"domain {domain_name!r} has no live teleoperation on the server.")
        sim = _LanderSim(domain) if domain_name == "lunar_lander" else _FetchSim(domain)
        with self._lock:
            self._expire()
            own = sorted(
                (e for e in self._episodes.values() if e.session_id == session_id),
                key=lambda e: e.touched,
            )
            for episode in own[: max(0, len(own) - self.max_per_session + 1)]:
                self._close(episode)
            if len(self._episodes) >= self.max_episodes:
                sim.close()
                raise Busy("too many live teleoperation episodes; try again in a minute.")
            episode = Episode(secrets.token_hex(8), session_id, domain, sim)
            self._episodes[episode.id] = episode
        return {
            "teleop_id": episode.id,
            "dt": float(domain.dt),
            "horizon": int(domain.horizon),
            "control_low": domain.control_low.tolist(),
            "control_high": domain.control_high.tolist(),
            "max_repeat": MAX_REPEAT,
            "scene": sim.scene(),
            "pose": sim.pose(),
        }

    def _get(self, session_id: str, teleop_id: str) -> Episode:
        with self._lock:
            self._expire()
            episode = self._episodes.get(teleop_id)
        if episode is None or episode.session_id != session_id:
            raise NotFound(f"teleoperation episode {teleop_id!r} does not exist (or expired).")
        return episode

    def step(
        self, session_id: str, teleop_id: str, action: list[float], repeat: int = 1
    ) -> dict[str, Any]:
        """Hold ``action`` for ``repeat`` control steps (fewer if the episode ends).

        Returns the steps ``applied``, the step count ``t``, one pose per applied
        step, and ``done`` with its ``reason`` (``"ended"``: the episode
        terminated; ``"horizon"``: ``horizon`` steps were taken).
        """
        episode = self._get(session_id, teleop_id)
        checked = episode.domain.check_controls([action], allow_short=True)[0]
        with episode.lock:
            if episode.done:
                raise Conflict(f"teleoperation episode {teleop_id!r} has ended ({episode.reason}).")
            episode.touched = time.monotonic()
            poses = []
            horizon = episode.domain.horizon
            for _ in range(repeat):
                ended = episode.sim.step(checked)
                episode.t += 1
                poses.append(episode.sim.pose())
                if ended or episode.t >= horizon:
                    episode.done = True
                    episode.reason = "ended" if ended else "horizon"
                    break
            return {
                "applied": len(poses),
                "t": episode.t,
                "poses": poses,
                "done": episode.done,
                "reason": episode.reason,
            }

    def stop(self, session_id: str, teleop_id: str) -> None:
        """Close an episode (the browser is done with it)."""
        episode = self._get(session_id, teleop_id)
        with self._lock:
            self._close(episode)

    def close(self) -> None:
        with self._lock:
            for episode in list(self._episodes.values()):
                self._close(episode)

    def __len__(self) -> int:
        return len(self._episodes)
