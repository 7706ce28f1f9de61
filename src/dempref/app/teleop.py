"""Live keyboard teleoperation of simulator domains (Lunar Lander, Fetch), stepped on the server.

The browser cannot run Box2D or MuJoCo, so it asks the server to start an
episode (:meth:`TeleopManager.start`) and then to advance it, one request per
few control steps (:meth:`TeleopManager.step`), drawing the pose each answer
returns. Each episode has its own simulator (a Gymnasium environment reset
with the domain's fixed seed, or a MuJoCo ``MjData`` in Fetch's start state),
so a recorded action sequence rolls out exactly as
``domain.rollout_controls`` rolls it out later. The browser submits the
recorded per-step controls through the ordinary ``{"controls": ...}``
demonstration path when the person keeps one.

With a :class:`~dempref.app.store.Store`, every episode's steps are also kept in
the database, so that several server processes serve one episode as one process
would: a process that receives a step of an episode it has not simulated (or that
another process advanced meanwhile) rebuilds it by replaying the stored steps, which
is exact because the simulators are deterministic.

Resources are bounded: at most :data:`MAX_PER_SESSION` episodes per session
(starting another one closes the oldest), :data:`MAX_PER_CLIENT` per client
(the next one is a 429), :data:`MAX_EPISODES` in all (the next one is a 503),
and an episode idle for :data:`IDLE_SECONDS` is closed. Both refusals say in
``Retry-After`` when the oldest episode that holds the place would have been
idle long enough to close.
"""

from __future__ import annotations

import secrets
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dempref.app.errors import AppError, Conflict, NotFound
from dempref.app.security import TooManyRequests
from dempref.domains import Domain

MAX_PER_SESSION = 2
MAX_PER_CLIENT = 8
"""Most live episodes of one client (its address), so that one cannot hold them all."""
MAX_EPISODES = 32
IDLE_SECONDS = 120.0
MAX_REPEAT = 10
"""Most control steps one step request may advance (the action is held for each)."""


class Busy(AppError):
    """Every live episode is taken (503, with ``Retry-After``)."""

    status = 503


@dataclass
class Episode:
    """One live teleoperated episode."""

    id: str
    session_id: str
    domain: Domain
    sim: Any
    name: str = ""
    client: str = ""
    steps: list = field(default_factory=list)  # [action, count] pairs, as stored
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


SIMULATORS: dict[str, Callable[[Any], Any]] = {"lander": _LanderSim, "arm": _FetchSim}
"""The live simulator of each kind a domain's presentation may name
(:data:`dempref.domains.base.LIVE_SIMULATORS`; the page's half is ``static/teleop.js``)."""


def _make_sim(name: str, domain: Domain) -> Any:
    live = type(domain).presentation.live
    if live not in SIMULATORS:
        raise Conflict(
            f"domain {name!r} declares no live teleoperation the app has (its presentation's "
            f"`live` is {live!r}; the app has {', '.join(SIMULATORS)})."
        )
    return SIMULATORS[live](domain)


class TeleopManager:
    """Live teleoperation episodes, bounded in number and idle time.

    Args:
        store: keep each episode's steps in this database (several processes); ``None``
            keeps episodes in this process only.
        domains: the domain of a name, to rebuild an episode another process started
            (with ``store``).
    """

    def __init__(
        self,
        *,
        max_per_session: int = MAX_PER_SESSION,
        max_per_client: int = MAX_PER_CLIENT,
        max_episodes: int = MAX_EPISODES,
        idle_seconds: float = IDLE_SECONDS,
        store: Any = None,
        domains: Callable[[str], Domain] | None = None,
    ) -> None:
        if store is not None and domains is None:
            raise ValueError("a stored TeleopManager needs `domains` to rebuild episodes.")
        self.max_per_session = max_per_session
        self.max_per_client = max_per_client
        self.max_episodes = max_episodes
        self.idle_seconds = idle_seconds
        self.store = store
        self.domains = domains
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
        if self.store is not None:
            self.store.delete_teleop([], idle_before=time.time() - self.idle_seconds)

    def _load(self, client: str | None) -> tuple[int, float | None]:
        """Live episodes (of ``client``, or all) and when the oldest would close if idle
        (seconds from now)."""
        if self.store is not None:
            count, touched = self.store.teleop_load(client)
            return count, None if touched is None else touched + self.idle_seconds - time.time()
        episodes = [e for e in self._episodes.values() if client is None or e.client == client]
        if not episodes:
            return 0, None
        oldest = min(e.touched for e in episodes)
        return len(episodes), oldest + self.idle_seconds - time.monotonic()

    def start(
        self, session_id: str, domain_name: str, domain: Domain, *, client: str = ""
    ) -> dict[str, Any]:
        """Start an episode of ``client`` (its address); returns its id, the scene to draw
        and the first pose.

        Raises:
            TooManyRequests: ``client`` holds :data:`MAX_PER_CLIENT` episodes (429).
            Busy: :data:`MAX_EPISODES` episodes are live (503).
        """
        if domain.teleoperation != "server":
            raise Conflict(f"domain {domain_name!r} has no live teleoperation on the server.")
        sim = _make_sim(domain_name, domain)
        with self._lock:
            self._expire()
            if self.store is None:
                own = [
                    e.id
                    for e in sorted(self._episodes.values(), key=lambda e: e.touched)
                    if e.session_id == session_id
                ]
            else:
                own = self.store.teleop_ids(session_id)
            oldest = own[: max(0, len(own) - self.max_per_session + 1)]
            for teleop_id in oldest:
                if teleop_id in self._episodes:
                    self._close(self._episodes[teleop_id])
            if self.store is not None:
                self.store.delete_teleop(oldest)
            held, retry = self._load(client)
            if held >= self.max_per_client:
                sim.close()
                raise TooManyRequests(
                    f"this client has {held} live teleoperation episodes open, the most one "
                    f"may hold ({self.max_per_client}); close one (DELETE its episode) or "
                    "wait for an idle one to close.",
                    retry or 1.0,
                )
            total, retry = self._load(None)
            if total >= self.max_episodes:
                sim.close()
                raise Busy(
                    f"all {self.max_episodes} live teleoperation episodes are taken; try again "
                    f"in {max(1, round(retry or 1))} s.",
                    retry_after=retry or 1.0,
                )
            episode = Episode(
                secrets.token_hex(8), session_id, domain, sim, domain_name, client=client
            )
            if self.store is not None:
                self.store.put_teleop(episode.id, session_id, domain_name, client)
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

    def _missing(self, teleop_id: str) -> NotFound:
        return NotFound(f"teleoperation episode {teleop_id!r} does not exist (or expired).")

    def _get(self, session_id: str, teleop_id: str) -> Episode:
        with self._lock:
            self._expire()
            episode = self._episodes.get(teleop_id)
            if episode is None and self.store is not None:
                row = self.store.teleop(teleop_id)
                if row is not None and row["session_id"] == session_id:
                    # Started by another process: simulate it here from the stored steps.
                    domain = self.domains(row["domain"])
                    sim = _make_sim(row["domain"], domain)
                    episode = Episode(teleop_id, session_id, domain, sim, row["domain"], t=-1)
                    self._episodes[teleop_id] = episode
        if episode is None or episode.session_id != session_id:
            raise self._missing(teleop_id)
        return episode

    def _catch_up(self, episode: Episode) -> None:
        """Bring the episode to the stored state (another process may have stepped it)."""
        row = self.store.teleop(episode.id)
        if row is None or row["session_id"] != episode.session_id:
            raise self._missing(episode.id)
        if row["t"] != episode.t or row["reason"] != (episode.reason if episode.done else None):
            episode.sim.close()
            episode.sim = _make_sim(episode.name, episode.domain)
            for action, count in row["steps"]:
                for _ in range(count):
                    episode.sim.step(np.asarray(action, dtype=float))
            episode.steps = [list(step) for step in row["steps"]]
            episode.t = row["t"]
            episode.done, episode.reason = row["reason"] is not None, row["reason"]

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
            if self.store is not None:
                self._catch_up(episode)
            if episode.done:
                raise Conflict(f"teleoperation episode {teleop_id!r} has ended ({episode.reason}).")
            episode.touched = time.monotonic()
            before = episode.t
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
            episode.steps.append([[float(v) for v in checked], len(poses)])
            if self.store is not None and not self.store.advance_teleop(
                teleop_id, before, episode.steps, episode.t, episode.reason
            ):
                episode.t = -1  # stale: the next request replays the stored steps
                raise Conflict(
                    f"teleoperation episode {teleop_id!r} was stepped or closed by another "
                    "request at the same time; this step was not applied."
                )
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
            if self.store is not None:
                self.store.delete_teleop([teleop_id])

    def close(self) -> None:
        """Close this process's simulators (stored episodes stay for other processes)."""
        with self._lock:
            for episode in list(self._episodes.values()):
                self._close(episode)

    def __len__(self) -> int:
        return len(self._episodes)
