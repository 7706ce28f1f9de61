"""What a session has learned: the weights, the robot's choice, the belief plot, the export.

A session with a linear reward shows its belief over the weights. One with a GP
reward has no weight per feature: it shows the learned reward along each feature
and over the two that matter most (:mod:`dempref.learned`), and its weights
are each sample's least-squares linear fit (labelled as such).

The robot's choice is the trajectory best under the current estimate (a GP
reward: its posterior mean): optimized
over the domain's controls when :mod:`dempref.domains.trajopt` applies, else the best
of the query set. It is computed once per number of events and stored, and
computed ahead of time when a session finishes (:meth:`Results.warm`). The
result page does not wait for it: until it is stored, the result shows the best
trajectory of the query set, with ``optimizing`` (the share of the rollout
budget spent so far), and ``GET .../result/choice`` says when the optimized one
is there to replace it.
"""

from __future__ import annotations

import sqlite3
import threading
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np

from dempref.app.errors import AppError, BadRequest
from dempref.app.explain import feature_words
from dempref.app.facts import UPLOAD_PREFIX, domain_facts
from dempref.app.jobs import Counted, Job
from dempref.app.players import Players
from dempref.app.priority import Priority
from dempref.app.replay import Live, SessionLog
from dempref.app.resources import Resources
from dempref.app.store import Store
from dempref.errors import InputError
from dempref.learned import (
    agreement,
    dependence,
    summarize,
    sureness,
    top_two,
    weights_in_words,
)
from dempref.learner import Learner

OPTIMIZE_EVALUATIONS = {True: 4000, False: 600}
"""Rollouts of the robot's choice on the result page, by ``Domain.smooth``: the
simulator domains are 10-100 times slower per rollout (Fetch: 600 take about 6 s)."""

READING_SIZE = 2_000
"""Trajectories of the query set (a fixed draw) over which the learned reward is read
along each feature: the grids and the other features' medians."""

MAX_JOBS_KEPT = 1024
"""Robot choices (optimizations and best trajectories of the set) remembered in memory."""

OPTIMIZER = "#optimizer"
"""Suffix of the domain objects that optimize the robot's choice (see
:meth:`Results.robot_choice`)."""


class Results:
    """The result page and the export of sessions.

    Args:
        store: the database (the robot's choice and the plot are stored per session).
        resources: domains and query sets.
        log: the sessions in memory.
        players: the media service (the robot's choice is rendered ahead of time).
        priority: a finished session's result is computed as foreground work.
    """

    def __init__(
        self,
        store: Store,
        resources: Resources,
        log: SessionLog,
        players: Players,
        priority: Priority,
    ) -> None:
        self.store = store
        self.resources = resources
        self.log = log
        self.players = players
        self.priority = priority
        self._pool = ThreadPoolExecutor(1, thread_name_prefix="dempref-result")
        self._lock = threading.Lock()
        self._jobs: dict[tuple[str, str], Job] = {}

    def close(self) -> None:
        """Drop the results not computed yet."""
        self._pool.shutdown(wait=False, cancel_futures=True)

    def warm(self, session_id: str) -> None:
        """Compute the result page's robot choice now, in the background (the session is
        finished), after rendering the best trajectory of the set that the page shows first."""
        self._pool.submit(self._warm, session_id)

    def _warm(self, session_id: str) -> None:
        try:
            live = self.log.live(session_id)
            self.players.prerender(live.id, live.config, self._best_of_set(live)["key"])
            self._learned(live)  # the page's figures, ready when it asks
            self._start(live)
        except (AppError, InputError, sqlite3.Error, RuntimeError):
            pass  # computed again, with the error shown, when the page asks

    def _memo(self, live: Live, kind: str, compute: Any) -> Any:
        """``compute()`` once per session, number of events and ``kind``: a caller that
        comes while another computes it waits for that one (kept in memory)."""
        name = (live.id, f"{kind}{live.n_events}")
        with self._lock:
            found = self._jobs.get(name)
            owner = found is None
            if owner:
                found = self._jobs[name] = Job(0)
        if owner:
            try:
                found.future.set_result(compute())
            except BaseException as exc:  # noqa: BLE001 - the next caller computes again
                with self._lock:
                    self._jobs.pop(name, None)
                found.future.set_exception(exc)
        return found.future.result()

    def _learned(self, live: Live) -> dict[str, Any]:
        """The figures of what the session learned: its weights (a GP reward: their linear
        fits) and point estimate, and a GP reward's reading along each feature."""

        def compute() -> dict[str, Any]:
            learner = live.learner
            weights = learner.linear_weights()
            names = self.resources.feature_names(live.config)
            # A reward not linear in the features (a GP) is read along each feature.
            gp = not learner.reward.spec.linear_in_features
            reading = _reading_set(learner)
            words = feature_words(live.config["domain"], names)
            beta = float(getattr(learner.choice, "beta", 1.0))
            return {
                "weights": weights,
                "estimate": learner.estimate(),
                "features": summarize(
                    learner.reward_samples, reading, names, words=words, beta=beta
                )
                if gp
                else None,
                "weights_in_words": None
                if gp
                else weights_in_words(weights, reading, names, words=words, beta=beta),
                "sureness": sureness(
                    agreement(learner.reward_samples(reading), learner.mean_reward(reading))
                ),
            }

        return self._memo(live, "l", compute)

    def _start(self, live: Live) -> Job:
        """The optimization of the session's choice at its number of events, started now
        (in the background) unless it runs or ran."""
        name = (live.id, f"r{live.n_events}")
        with self._lock:
            job = self._jobs.get(name)
            if job is not None:
                return job
            domain = live.config["domain"]
            smooth = not domain.startswith(UPLOAD_PREFIX) and bool(domain_facts(domain).smooth)
            job = self._jobs[name] = Job(OPTIMIZE_EVALUATIONS[smooth])
            while len(self._jobs) > MAX_JOBS_KEPT:  # the oldest (stored, or recomputed)
                oldest = next(iter(self._jobs))
                if not self._jobs[oldest].future.done():
                    break
                del self._jobs[oldest]
        self._pool.submit(self._optimize, live, job)
        return job

    def _optimize(self, live: Live, job: Job) -> None:
        try:
            with self.priority.foreground():  # someone is about to look at it
                choice = self.robot_choice(live, job)
                self.players.prerender(live.id, live.config, choice["key"])
        except BaseException as exc:  # noqa: BLE001 - handed to whoever waits for it
            job.future.set_exception(exc)
        else:
            job.future.set_result(choice)

    def choice(self, session_id: str, *, wait: bool = False) -> dict[str, Any]:
        """The trajectory the robot now chooses, as the result page shows it: the optimized
        one once stored (or, with ``wait``, once computed), else the best of the query set
        with ``optimizing``: ``{"fraction"}`` of the optimizer's rollout budget spent."""
        live = self.log.live(session_id)
        return self._public(live, self._choice(live, wait=wait))

    def _choice(self, live: Live, *, wait: bool) -> dict[str, Any]:
        stored = self.store.media(live.id, f"r{live.n_events}", "choice")
        if stored is not None:
            return stored[1]
        job = self._start(live)
        if wait or job.future.done():
            try:
                return job.future.result()
            except (AppError, InputError, sqlite3.Error):
                return self._best_of_set(live)  # the optimizer failed: the set's best stays
        return {**self._best_of_set(live), "optimizing": {"fraction": round(job.fraction, 3)}}

    def _public(self, live: Live, choice: dict[str, Any]) -> dict[str, Any]:
        names = self.resources.feature_names(live.config)
        base = f"/api/sessions/{live.id}/media/{choice['key']}"
        return {
            "source": choice["source"],
            "features": dict(zip(names, choice["features"], strict=True)),
            "player_url": base,
            "media_url": f"{base}/animation.gif",
            "description": self.resources.describe(
                live.config, choice["features"], self.players.notable(live.id, choice["key"])
            ),
            "optimizing": choice.get("optimizing"),
        }

    def result(self, session_id: str, *, wait: bool = False) -> dict[str, Any]:
        """The learned weights with their spread (a GP reward: its linear fits, and the
        reward along each feature), and the trajectory the robot now chooses (see
        :meth:`choice`; ``wait``: the optimized one)."""
        live = self.log.live(session_id)
        learner = live.learner
        learned = self._learned(live)
        weights = learned["weights"]
        names = self.resources.feature_names(live.config)
        choice = self._public(live, self._choice(live, wait=wait))
        gp = not learner.reward.spec.linear_in_features
        return {
            "reward": learner.reward.spec.name,
            "linear_in_features": not gp,
            "feature_names": names,
            "estimate": learned["estimate"].tolist(),
            "weights_are": "linear fits of the learned reward" if gp else "belief samples",
            "mean": weights.mean(axis=0).tolist(),
            "std": weights.std(axis=0).tolist(),
            "quantiles": {
                q: np.quantile(weights, float(q), axis=0).tolist()
                for q in ("0.05", "0.25", "0.5", "0.75", "0.95")
            },
            "samples": weights.tolist(),
            "features": learned["features"],
            "weights_in_words": learned["weights_in_words"],
            "sureness": learned["sureness"],
            "robot_choice": choice,
            "plot_url": f"/api/sessions/{session_id}/result/"
            + ("reward.png" if gp else "weights.png"),
            "n_answers": live.n_answers,
            "n_demonstrations": live.n_demonstrations,
            "done": live.done_reason is not None,
            "reason": live.done_reason,
        }

    def robot_choice(self, live: Live, job: Job | None = None) -> dict[str, Any]:
        """The trajectory best under the current estimate: optimized over the domain's
        controls when :mod:`dempref.domains.trajopt` applies, else the best of the query set
        (cached in the store per number of events; ``job`` counts the rollouts)."""
        key = f"r{live.n_events}"
        with self.resources.lock(f"choice/{live.id}/{key}"):  # once, if asked twice at once
            cached = self.store.media(live.id, key, "choice")
            if cached is not None:
                return cached[1]
            choice = self._robot_choice(live, key, job or Job(0))
            self.store.put_media(live.id, key, "choice", b"", choice)
        return choice

    def _best_of_set(self, live: Live) -> dict[str, Any]:
        """The trajectory of the query set best under the posterior-mean reward (computed
        once per number of events)."""

        def compute() -> dict[str, Any]:
            learner = live.learner
            trajectories = learner.query_set.trajectory_features
            best = int(np.argmax(learner.mean_reward(trajectories)))
            return {
                "source": "best of the query set",
                "key": f"t{best}",
                "features": trajectories[best].tolist(),
            }

        return self._memo(live, "b", compute)

    def _robot_choice(self, live: Live, key: str, job: Job) -> dict[str, Any]:
        learner = live.learner
        rewards_of = learner.mean_reward  # the posterior-mean reward, of either model
        choice = dict(self._best_of_set(live))
        if not live.config["domain"].startswith(UPLOAD_PREFIX):
            from dempref.domains.trajopt import optimize_trajectory

            # Its own domain object, so that hundreds of rollouts do not hold up the
            # animations and teleoperation of other sessions on the shared one.
            name = live.config["domain"]
            domain = self.resources.domain(name + OPTIMIZER)
            # A linear reward is optimized by its weights (the estimate), another by itself.
            target: dict[str, Any] = (
                {"weights": learner.samples.mean_direction()}
                if learner.reward.spec.linear_in_features
                else {"reward": rewards_of}
            )
            with self.resources.domain_lock(name + OPTIMIZER):
                optimized = optimize_trajectory(
                    Counted(domain, job),  # type: ignore[arg-type]  # a Domain, counted
                    **target,
                    n_restarts=2,
                    max_evaluations=OPTIMIZE_EVALUATIONS[bool(domain.smooth)],
                    rng=np.random.default_rng([live.config["seed"], live.n_events, 2]),
                )
            found, kept = rewards_of(np.stack([optimized.features, choice["features"]]))
            if found > kept:
                choice = {
                    "source": "optimized under the learned reward",
                    "key": key,
                    "params": np.asarray(optimized.params).tolist(),
                    "features": np.asarray(optimized.features).tolist(),
                }
        return choice

    def weights_plot(self, session_id: str) -> bytes:
        """PNG of the belief over the weights (stored per number of events)."""
        from dempref.app.plots import weights_png

        live = self.log.live(session_id)
        if not live.learner.reward.spec.linear_in_features:
            raise BadRequest(
                f"this session's reward is {live.learner.reward.spec.title}, which has no "
                f"weight per feature; its plot is /api/sessions/{session_id}/result/reward.png."
            )
        key = f"p{live.n_events}"
        stored = self.store.media(session_id, key, "png")
        if stored is not None:
            return stored[0]
        names = self.resources.feature_names(live.config)
        data = weights_png(
            live.learner.samples.weights, names, feature_words(live.config["domain"], names)
        )
        self.store.put_media(session_id, key, "png", data, {})
        return data

    def reward_plot(self, session_id: str) -> bytes:
        """PNG of the learned reward along each feature and over the two that matter most
        (stored per number of events); for any reward."""
        from dempref.app.plots import reward_png

        live = self.log.live(session_id)
        key = f"g{live.n_events}"
        stored = self.store.media(session_id, key, "png")
        if stored is not None:
            return stored[0]
        names = self.resources.feature_names(live.config)
        rewards, trajectories = live.learner.reward_samples, _reading_set(live.learner)
        summary = summarize(
            rewards,
            trajectories,
            names,
            words=feature_words(live.config["domain"], names),
            beta=float(getattr(live.learner.choice, "beta", 1.0)),
        )
        pair = top_two(summary)
        data = reward_png(
            summary,
            None
            if pair is None
            else ((names[pair[0]], names[pair[1]]), dependence(rewards, trajectories, pair)),
        )
        self.store.put_media(session_id, key, "png", data, {})
        return data

    def export(self, session_id: str) -> dict[str, Any]:
        """Everything of a session (:func:`dempref.app.export.export_session`)."""
        from dempref.app.export import export_session

        return export_session(session_id, self.store, self.resources, self.log)


def _reading_set(learner: Learner) -> np.ndarray:
    """The trajectories the result page reads the learned reward over (the same at every
    visit)."""
    return learner.query_set.reference_trajectories(READING_SIZE, rng=0)
