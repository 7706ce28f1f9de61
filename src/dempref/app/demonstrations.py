"""A session's demonstrations: given by parameters, per-step controls, or a gallery pick.

Demonstrations come before the questions (Theorem 2 of the DemPref paper). A
teleoperated demonstration arrives as per-step controls (an episode cut short
coasts with zero controls); on domains without teleoperation the person picks
one of the robot's random tries from a gallery of the query set's trajectories.
Each demonstration is committed before the call returns, and the first question
under the new prior is computed ahead of time.
"""

from __future__ import annotations

import sqlite3
from typing import Any

import numpy as np

from dempref.app.errors import BadRequest, Conflict
from dempref.app.facts import UPLOAD_PREFIX
from dempref.app.players import Players
from dempref.app.questions import Questions
from dempref.app.replay import SessionLog
from dempref.app.resources import Resources
from dempref.app.store import Store


class Demonstrations:
    """Takes a session's demonstrations and offers the gallery to pick them from.

    Args:
        store: the database (the events).
        resources: domains and query sets.
        log: the sessions in memory.
        players: the media service (a gallery's animations are rendered ahead of time,
            and a pick whose animation failed is refused).
        questions: the first question under the new prior is computed ahead of time.
    """

    def __init__(
        self,
        store: Store,
        resources: Resources,
        log: SessionLog,
        players: Players,
        questions: Questions,
    ) -> None:
        self.store = store
        self.resources = resources
        self.log = log
        self.players = players
        self.questions = questions

    def add(
        self,
        session_id: str,
        *,
        params: Any = None,
        controls: Any = None,
        trajectory: int | None = None,
    ) -> dict[str, Any]:
        """Condition on one demonstration (given by params, per-step controls or a trajectory
        of the query set), committed before returning."""
        live = self.log.live(session_id)
        given = [x is not None for x in (params, controls, trajectory)]
        if sum(given) != 1:
            raise BadRequest("give exactly one of `params`, `controls` or `trajectory`.")
        if trajectory is not None:
            failed = self.players.failure(session_id, f"t{trajectory}")
            if failed is not None:
                raise Conflict(
                    "this try was not kept: its animation could not be shown, so you could "
                    f"not see what you picked ({failed}) Pick another one."
                )
        with live.lock:
            self.log.refresh(live)
            if live.done_reason is not None:
                raise Conflict("the session is finished; it takes no more demonstrations.")
            if live.n_answers:
                raise Conflict(
                    "demonstrations come before the questions (Theorem 2 of the DemPref paper);"
                    " this session has already answered questions."
                )
            payload = self._payload(live.config, params, controls, trajectory)
            seq = live.n_events + 1
            try:
                self.store.append_event(session_id, "demonstration", payload, expect_seq=seq)
            except sqlite3.IntegrityError:
                self.log.refresh(live)
                raise Conflict(
                    "the session changed meanwhile (another window or server); reload it."
                ) from None
            self.log.apply(live, seq, "demonstration", payload)
            self.questions.speculate(live, None)  # the first question under the new prior
        return {
            "n_demonstrations": live.n_demonstrations,
            "features": payload["features"],
            "key": f"d{live.n_demonstrations}",
            "description": self.resources.describe(
                live.config,
                payload["features"],
                self.players.notable(session_id, f"d{live.n_demonstrations}"),
            ),
        }

    def _payload(
        self, config: dict[str, Any], params: Any, controls: Any, trajectory: int | None
    ) -> dict[str, Any]:
        query_set = self.resources.query_set(config)
        if trajectory is not None:
            n = len(query_set.trajectory_features)
            if not 0 <= trajectory < n:
                raise BadRequest(f"`trajectory` must be in 0 .. {n - 1}; got {trajectory}.")
            features = query_set.trajectory_features[trajectory]
            return {"source": "trajectory", "trajectory": trajectory, "features": features.tolist()}
        if config["domain"].startswith(UPLOAD_PREFIX):
            raise BadRequest("an uploaded trajectory set takes demonstrations as `trajectory`.")
        domain = self.resources.domain(config["domain"])
        with self.resources.domain_lock(config["domain"]):
            if params is not None:
                checked = domain.check_params(params)[0]
                features = domain.features(checked)
                payload = {"source": "params", "params": checked.tolist()}
            else:
                checked = domain.check_controls(controls, allow_short=True)
                if len(checked) < domain.horizon:  # an episode cut short coasts: zero controls
                    pad = np.zeros((domain.horizon - len(checked), domain.n_control))
                    checked = np.concatenate(
                        [checked, np.clip(pad, domain.control_low, domain.control_high)]
                    )
                features = domain.trajectory_features(domain.rollout_controls(checked))
                payload = {"source": "controls", "controls": checked.tolist()}
        if not np.all(np.isfinite(features)):
            raise BadRequest("this demonstration has non-finite features; try another.")
        payload["features"] = np.asarray(features, dtype=float).tolist()
        return payload

    def gallery(self, session_id: str, n: int = 6) -> dict[str, Any]:
        """``n`` random trajectories of the query set to pick a demonstration from."""
        live = self.log.live(session_id)
        features = live.learner.query_set.trajectory_features
        rng = np.random.default_rng([live.config["seed"], 1_000_000 + live.n_demonstrations])
        picks = rng.choice(len(features), size=min(n, len(features)), replace=False)
        names = self.resources.feature_names(live.config)
        self.players.show(session_id, live.config, [f"t{int(i)}" for i in picks])
        return {
            "trajectories": [
                {
                    "trajectory": int(i),
                    "player_url": f"/api/sessions/{session_id}/media/t{int(i)}",
                    "media_url": f"/api/sessions/{session_id}/media/t{int(i)}/animation.gif",
                    "features": dict(zip(names, features[i].tolist(), strict=True)),
                    "description": self.resources.describe(
                        live.config, features[i], self.players.notable(session_id, f"t{int(i)}")
                    ),
                }
                for i in picks
            ]
        }
