"""The media service: what the browser's player shows for a trajectory, rendered once per
session and stored; the owner of every render and render ahead of time.

Two kinds of player (:meth:`Players.player`):

* ``"drawn"``: the browser draws the trajectory itself from its states
  (Driver's road, LDS's state plots, Lunar Lander's scene and poses): nothing
  is rendered on the server, and the page can put both options of a question
  on one scale.
* ``"strip"``: frames rendered on the server (Tosser, Fetch: MuJoCo on the GL
  thread) at a size and rate suited to the web (the render options of the
  domain's :class:`~dempref.domains.base.Presentation`), sent as one JPEG grid
  (:mod:`dempref.util.media`). Uploaded sets' strips were made when they were
  uploaded.

Which kind a domain gets is what its presentation declares (a ``drawer``, or none).

Renders are deduplicated: a key (``t<i>`` a trajectory of the query set,
``d<k>`` a demonstration, ``r<n>`` the robot's choice) rendered or being
rendered is never rendered twice. A trajectory of a generated query set is the
same trajectory in every session of its domain and seed (every stage and size
of the set starts with the same trajectories), so its media are stored once
for all of them (:func:`media_owner`): a trajectory another session has shown
plays at once. :meth:`Players.prerender` starts one ahead of
time, in the foreground (the open question) or in the background (a
speculative next question); a request for it then waits for that render and
promotes it to the foreground. A render that fails is remembered, so that the
page says why and a gallery pick of it is refused
(:meth:`Players.failure`).
"""

from __future__ import annotations

import sqlite3
import threading
from collections import OrderedDict
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dempref.app.drawing import drawn_player
from dempref.app.errors import NotFound as MediaMissing
from dempref.app.errors import Unavailable as MediaUnavailable
from dempref.app.facts import domain_facts
from dempref.app.resources import UPLOAD_PREFIX, Resources
from dempref.domains.base import Notable
from dempref.domains.rendering import (
    BACKGROUND,
    FOREGROUND,
    RenderCancelled,
    RenderTicket,
    render_ticket,
)
from dempref.errors import DemprefError
from dempref.util import media

MAX_DRAWN_CACHED = 512
"""Drawn players kept in memory (they are cheap to recompute)."""

MAX_SHOWN = 1024
"""Sessions whose page's media :meth:`Players.show` remembers (the most recent ones)."""


def media_owner(session_id: str, config: dict[str, Any], key: str) -> str:
    """Under which name ``key``'s media are stored: a trajectory ``t<i>`` of a generated
    query set, under its domain, seed and dempref version (shared by every session that
    shows it); anything else, under the session."""
    from dempref.queries.generation import dempref_version

    domain = config["domain"]
    if key.startswith("t") and not domain.startswith(UPLOAD_PREFIX):
        return f"set:{domain}:seed{int(config['query_seed'])}:{dempref_version()}"
    return session_id


@dataclass
class _Render:
    """A render in progress; its ticket is shared with whoever waits for it."""

    ticket: RenderTicket
    future: Future = field(default_factory=Future)


class Players:
    """Player metadata and media files of a session's trajectories.

    Args:
        store: the app's store (media are stored per session and key).
        resources: domains and query sets.
        prerender: render ahead of time (:meth:`prerender`); otherwise only on request.
        threads: foreground renders ahead of time at once.
    """

    def __init__(
        self, store: Any, resources: Resources, *, prerender: bool = True, threads: int = 2
    ) -> None:
        self.store = store
        self.resources = resources
        self.enabled = prerender
        self._lock = threading.Lock()
        self._renders: dict[tuple[str, str], _Render] = {}
        self._failures: dict[tuple[str, str], str] = {}
        self._drawn: OrderedDict[tuple[str, str], dict[str, Any]] = OrderedDict()
        self._notable: OrderedDict[tuple[str, str], list[Notable]] = OrderedDict()
        self._shown: OrderedDict[str, set[tuple[str, str]]] = OrderedDict()
        self._pool = ThreadPoolExecutor(threads, thread_name_prefix="dempref-render")

    def close(self) -> None:
        self._pool.shutdown(wait=False, cancel_futures=True)

    # ----- trajectories of media keys --------------------------------------------------------
    def _config(self, session_id: str) -> dict[str, Any]:
        row = self.store.session(session_id)
        if row is None:
            raise MediaMissing(f"session {session_id!r} does not exist.")
        return row.config

    def trajectory(self, session_id: str, config: dict[str, Any], key: str) -> Any:
        """The rollout named by a media key: ``t<i>`` (query set), ``d<k>`` (demonstration),
        ``r<n>`` (robot's choice)."""
        name = config["domain"]
        domain = self.resources.domain(name)
        kind, number = key[0], int(key[1:])
        if kind == "t":  # (its set may still be loading: not under the simulator's lock)
            params = self.resources.trajectory_params(config, number)
            if params is None:
                raise MediaMissing(f"media {key!r} does not exist.")
            with self.resources.domain_lock(name):
                return domain.rollout(params)
        with self.resources.domain_lock(name):
            if kind == "d":
                payload = self._demonstration(session_id, key)
                if payload["source"] == "params":
                    return domain.rollout(np.asarray(payload["params"]))
                if payload["source"] == "controls":
                    return domain.rollout_controls(np.asarray(payload["controls"]))
        if kind == "d":
            return self.trajectory(session_id, config, f"t{payload['trajectory']}")
        choice = self.store.media(session_id, key, "choice")
        if choice is None or "params" not in choice[1]:
            raise MediaMissing(f"media {key!r} does not exist.")
        with self.resources.domain_lock(name):
            return domain.rollout(np.asarray(choice[1]["params"]))

    def _demonstration(self, session_id: str, key: str) -> dict[str, Any]:
        demos = [e for e in self.store.events(session_id) if e.kind == "demonstration"]
        number = int(key[1:])
        if not 1 <= number <= len(demos):
            raise MediaMissing(f"media {key!r} does not exist.")
        return demos[number - 1].payload

    # ----- what a person notices ---------------------------------------------------------------
    def notable(self, session_id: str, key: str) -> list[Notable]:
        """What a person notices in ``key``'s trajectory (:meth:`Domain.notable`): none for
        an uploaded set or a trajectory that cannot be rolled out."""
        cache_key = (session_id, key)
        with self._lock:
            if cache_key in self._notable:
                self._notable.move_to_end(cache_key)
                return self._notable[cache_key]
        config = self._config(session_id)
        if config["domain"].startswith(UPLOAD_PREFIX):
            return []
        try:
            trajectory = self.trajectory(session_id, config, key)
        except (MediaMissing, DemprefError):
            return []
        found = list(self.resources.domain(config["domain"]).notable(trajectory))
        with self._lock:
            self._notable[cache_key] = found
            while len(self._notable) > MAX_DRAWN_CACHED:
                self._notable.popitem(last=False)
        return found

    # ----- players -----------------------------------------------------------------------------
    @staticmethod
    def drawn(config: dict[str, Any]) -> bool:
        """Whether the browser draws this session's trajectories itself."""
        return domain_facts(config["domain"]).presentation.drawer is not None

    def player(self, session_id: str, key: str) -> dict[str, Any]:
        """What the browser's player needs to show ``key`` (``kind`` ``drawn`` or ``strip``)."""
        config = self._config(session_id)
        if self.drawn(config):
            return self._drawn_player(session_id, config, key)
        _, meta = self.media(session_id, key, "strip")
        return {"kind": "strip", **meta}

    def _drawn_player(self, session_id: str, config: dict[str, Any], key: str) -> dict[str, Any]:
        cache_key = (media_owner(session_id, config, key), key)
        with self._lock:
            if cache_key in self._drawn:
                self._drawn.move_to_end(cache_key)
                return self._drawn[cache_key]
        name = config["domain"]
        domain = self.resources.domain(name)
        trajectory = self.trajectory(session_id, config, key)
        meta = drawn_player(domain, trajectory)
        with self._lock:
            self._drawn[cache_key] = meta
            while len(self._drawn) > MAX_DRAWN_CACHED:
                self._drawn.popitem(last=False)
        return meta

    # ----- strips and files ----------------------------------------------------------------
    def media(self, session_id: str, key: str, kind: str) -> tuple[bytes, dict[str, Any]]:
        """Media ``kind`` (``strip``, ``gif``, ``mp4``) of ``key``, rendered once and stored."""
        config = self._config(session_id)
        if config["domain"].startswith(UPLOAD_PREFIX):
            if key.startswith("d"):
                key = f"t{self._demonstration(session_id, key)['trajectory']}"
            if not key.startswith("t"):
                raise MediaMissing(f"media {key!r} does not exist.")
            stored_kind = "strip" if kind == "strip" else "original"
            stored = self.store.trajectory_media(
                config["domain"][len(UPLOAD_PREFIX) :], int(key[1:]), stored_kind
            )
            if stored is None:
                raise MediaMissing(f"media {key!r} does not exist.")
            return stored
        owner = media_owner(session_id, config, key)
        stored = self.store.media(owner, key, kind)
        if stored is not None:
            return stored
        if kind == "strip":
            return self._strip(session_id, config, key, FOREGROUND)
        frames, fps = self._frames(session_id, config, key)
        data, meta = (
            (media.gif(frames, fps), {"fps": fps})
            if kind == "gif"
            else (
                media.mp4(frames, fps),
                {"fps": fps},
            )
        )
        self.store.put_media(owner, key, kind, data, meta)
        return data, meta

    def _frames(self, session_id: str, config: dict[str, Any], key: str) -> tuple[list, float]:
        name = config["domain"]
        domain = self.resources.domain(name)
        trajectory = self.trajectory(session_id, config, key)
        try:
            frames = domain.render(trajectory, **type(domain).presentation.render_options)
        except NotImplementedError:
            raise MediaMissing(f"domain {name!r} cannot draw its trajectories.") from None
        # Renderers may draw fewer frames than states (tosser): keep the real duration.
        return media.subsample(frames, (len(trajectory.states) - 1) * domain.dt)

    def _strip(
        self, session_id: str, config: dict[str, Any], key: str, priority: int
    ) -> tuple[bytes, dict[str, Any]]:
        """The strip of ``key``: stored, or joined while it renders, or rendered now."""
        owner = media_owner(session_id, config, key)
        name = (owner, key)
        while True:
            stored = self.store.media(owner, key, "strip")
            if stored is not None:
                return stored
            with self._lock:
                render = self._renders.get(name)
                owner = render is None
                if owner:
                    render = self._renders[name] = _Render(RenderTicket(priority))
                elif priority == FOREGROUND:
                    render.ticket.promote()
                    render.ticket.cancelled = False  # someone waits for it now
            if owner:
                self._run(session_id, config, key, render)
            try:
                return render.future.result()
            except RenderCancelled:
                if priority != FOREGROUND:
                    raise
                # dropped before we promoted it: render it ourselves

    def _run(self, session_id: str, config: dict[str, Any], key: str, render: _Render) -> None:
        owner = media_owner(session_id, config, key)
        name = (owner, key)
        try:
            stored = self.store.media(owner, key, "strip")
            if stored is not None:  # finished between our look and our claim
                render.future.set_result(stored)
                return
            with render_ticket(render.ticket):
                frames, fps = self._frames(session_id, config, key)
            data, meta = media.strip(frames, fps)
            self.store.put_media(owner, key, "strip", data, meta)
        except RenderCancelled as exc:
            render.future.set_exception(exc)
        except MediaMissing as exc:
            render.future.set_exception(exc)
        except (DemprefError, sqlite3.Error, OSError) as exc:
            message = (
                f"the animation of this trajectory could not be made ({exc}). "
                "Reload the page to try again."
            )
            with self._lock:
                self._failures[name] = message
            render.future.set_exception(MediaUnavailable(message))
        else:
            with self._lock:
                self._failures.pop(name, None)
            render.future.set_result((data, meta))
        finally:
            with self._lock:
                self._renders.pop(name, None)

    # ----- ahead of time ---------------------------------------------------------------------
    def prerender(self, session_id: str, config: dict[str, Any], key: str) -> None:
        """Start making ``key``'s player now, in the foreground (someone will want it soon)."""
        if not self.enabled or config["domain"].startswith(UPLOAD_PREFIX):
            return
        self._pool.submit(self._ahead, session_id, config, key, FOREGROUND)

    def show(self, session_id: str, config: dict[str, Any], keys: list[str]) -> None:
        """The session's page shows ``keys`` now (a gallery, a question's options): start
        making their players in the foreground (:meth:`prerender`), and serve the renders
        of what the page showed before, and no other session's page shows, after them
        (someone who leaves the gallery for the first question waits for its options,
        not for the gallery's tries)."""
        names = {(media_owner(session_id, config, key), key) for key in keys}
        with self._lock:
            before = self._shown.pop(session_id, set())
            self._shown[session_id] = names
            while len(self._shown) > MAX_SHOWN:
                self._shown.popitem(last=False)
            elsewhere = set().union(*self._shown.values())
            for name in before - elsewhere:
                render = self._renders.get(name)
                if render is not None:
                    render.ticket.demote()
        for key in keys:
            self.prerender(session_id, config, key)

    def render_ahead(self, session_id: str, key: str) -> None:
        """Make ``key``'s player in this thread at background priority (speculation)."""
        row = self.store.session(session_id)
        if row is None or row.config["domain"].startswith(UPLOAD_PREFIX):
            return
        self._ahead(session_id, row.config, key, BACKGROUND)

    def first_stage_renders(
        self, config: dict[str, Any]
    ) -> tuple[str, Iterator[Callable[[], None]]] | None:
        """The renders of every trajectory of a generated set's first stage, one step each,
        at background priority, with the name they are stored under; None when the domain's
        players are drawn by the page (nothing to render) or the set has no stages."""
        stages = config.get("stages")
        if not self.enabled or self.drawn(config) or not stages:
            return None
        n_first = int(stages[0]["trajectories"])
        owner = media_owner("", config, "t0")

        def steps() -> Iterator[Callable[[], None]]:
            for index in range(n_first):
                yield lambda key=f"t{index}": self._ahead("", config, key, BACKGROUND)

        return owner, steps()

    def _ahead(self, session_id: str, config: dict[str, Any], key: str, priority: int) -> None:
        try:
            if self.drawn(config):
                self._drawn_player(session_id, config, key)
            else:
                self._strip(session_id, config, key, priority)
            self.notable(session_id, key)  # for the question's explanation, ahead too
        except (DemprefError, sqlite3.Error):
            pass  # remembered as a failure (shown when the page asks), or cancelled

    def cancel_background(self, session_id: str, keys: set[str]) -> None:
        """Drop the background renders of these keys that nobody waits for."""
        row = self.store.session(session_id)
        if row is None:
            return
        with self._lock:
            for key in keys:
                render = self._renders.get((media_owner(session_id, row.config, key), key))
                if render is not None and render.ticket.priority == BACKGROUND:
                    render.ticket.cancel()

    def failure(self, session_id: str, key: str) -> str | None:
        """Why ``key``'s animation could not be made, if it failed."""
        row = self.store.session(session_id)
        owner = session_id if row is None else media_owner(session_id, row.config, key)
        with self._lock:
            return self._failures.get((owner, key))
