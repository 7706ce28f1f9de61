"""A plugin as a separate package would write it: a choice model, an acquisition, a
domain and a batch method dempref does not have, registered without editing dempref.

:func:`register` adds them to the live registries (a plugin's own import would); the
same objects are also reachable as entry points (``tests/test_plugins.py`` declares
them in a throw-away ``dist-info``, as ``pip install`` of a plugin package would).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from dempref.core.acquisition import ACQUISITIONS, Acquisition
from dempref.core.choice import CHOICE_MODELS, rewards
from dempref.domains import Domain, Trajectory
from dempref.domains.base import DOMAINS, Presentation
from dempref.errors import InputError
from dempref.queries.batch import BATCH_METHODS

CHOICE = "toy-logit"
ACQUISITION = "toy-entropy"
DOMAIN = "toy_line"
BATCH_METHOD = "toy-every-other"

TOY_BETA_MAX = 3.0
"""The toy model's own bound of a learned ``beta`` (the built-in models declare 10)."""


@dataclass(frozen=True)
class ToyLogit:
    """A person who picks an option with probability proportional to ``1 + exp(beta R)``:
    a softmax mixed with a uniform pick, so no closed form dempref knows."""

    name: ClassVar[str] = CHOICE
    learnable: ClassVar[dict[str, float]] = {"beta": TOY_BETA_MAX}
    about_equal: ClassVar[int | None] = None
    beta: float = 1.0

    def n_answers(self, n_options: int) -> int:
        return n_options

    def check_options(self, n_options: int) -> None:
        if n_options < 2:
            raise InputError(f"a {CHOICE} query has at least 2 options; got {n_options}.")

    def top_option(self, answer: int, n_options: int) -> int | None:
        return int(answer)

    def answer_values(self, n_options: int) -> list[Any]:
        return list(range(n_options))

    def encode_answer(self, value: Any, n_options: int) -> int:
        if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value < n_options:
            raise InputError(f"a {CHOICE} answer is an option's index; got {value!r}.")
        return value

    def log_probs(
        self, weights: np.ndarray, features: np.ndarray, *, beta: Any = None, delta: Any = None
    ) -> np.ndarray:
        b = np.asarray(self.beta if beta is None else beta, dtype=features.dtype)
        if b.ndim:
            b = b[:, None, None]
        scaled = b * rewards(weights, features)  # (M, n, K)
        log_weight = np.logaddexp(0.0, scaled)  # log(1 + exp(beta R))
        top = log_weight.max(axis=2, keepdims=True)
        log_norm = top + np.log(np.exp(log_weight - top).sum(axis=2, keepdims=True))
        return log_weight - log_norm


def predictive_entropy(p: np.ndarray, log_p: np.ndarray | None = None) -> np.ndarray:
    """Entropy (bits) of the answer under the mean prediction, ``(M, n, A) -> (n,)``."""
    mean = p.mean(axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        return -np.nansum(mean * np.log2(mean), axis=1)


TOY_ENTROPY = Acquisition(ACQUISITION, predictive_entropy, supports_stopping=False)


BATCH_CALLS: list[int] = []
"""The batch size of every call of :func:`every_other` (a test reads that it ran)."""


def every_other(distances: np.ndarray, values: np.ndarray, b: int, **_: Any) -> np.ndarray:
    """Every other one of the best ``2 b`` candidates (they come best first)."""
    BATCH_CALLS.append(b)
    return np.arange(0, 2 * b, 2)


class ToyLine(Domain):
    """A point on a line pushed by one control for 4 steps.

    ## Features
    ``(mean position, mean |control|)`` of the steps after the start.
    """

    name = DOMAIN
    title = "Toy: a point on a line"
    feature_names = ("position", "effort")
    horizon = 4
    dt = 0.25
    n_chunks = 2
    control_low = np.array([-1.0])
    control_high = np.array([1.0])
    speed = "fast"
    presentation = Presentation()  # frames from the server (none here), no tuned cost

    def rollout_controls(
        self, controls: np.ndarray, *, initial: np.ndarray | None = None
    ) -> Trajectory:
        controls = self.check_controls(controls)
        positions = np.concatenate([[0.0], np.cumsum(controls[:, 0]) * self.dt])
        return Trajectory(states=positions[:, None], controls=controls)

    def trajectory_features(self, trajectory: Trajectory) -> np.ndarray:
        states = np.asarray(trajectory.states, dtype=np.float64)
        controls = np.asarray(trajectory.controls, dtype=np.float64)
        return np.array([states[1:, 0].mean(), np.abs(controls).mean()])


def register() -> None:
    """Add the toy model, acquisition, domain and batch method to dempref's registries."""
    CHOICE_MODELS.register(CHOICE, ToyLogit)
    ACQUISITIONS.register(ACQUISITION, TOY_ENTROPY)
    DOMAINS.register(DOMAIN, ToyLine)
    BATCH_METHODS.register(BATCH_METHOD, every_other)


def unregister() -> None:
    """Take them out again."""
    CHOICE_MODELS.unregister(CHOICE)
    ACQUISITIONS.unregister(ACQUISITION)
    DOMAINS.unregister(DOMAIN)
    BATCH_METHODS.unregister(BATCH_METHOD)
