"""Simulated users: true reward weights answering by the choice model."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dempref._checks import as_float_array
from dempref.choice import ChoiceModel
from dempref.errors import InputError
from dempref.seeding import RngLike, as_generator, unit_sphere

CALIBRATED_BETA = 5.0
"""Rationality of the simulated users of the CLI and the experiments (and the learner's
model of them): the value whose learning curves come closest to the DemPref authors' saved
runs (``dempref experiment calibration``); at 1, learning runs at about half their speed."""


class _Answering:
    """How a simulated user answers and is judged, given its ``true_rewards``, ``choice``,
    ``answer_probabilities``, generator and counters."""

    choice: ChoiceModel
    n_wrong: int
    n_about_equal: int
    _generator: np.random.Generator

    def true_rewards(self, query: np.ndarray) -> np.ndarray:
        """True rewards ``(K,)`` of a query's options ``(K, d)``."""
        raise NotImplementedError

    def answer_probabilities(self, query: np.ndarray) -> np.ndarray:
        """Probabilities of every answer to ``query`` ``(K, d)``."""
        raise NotImplementedError

    def is_wrong(self, query: np.ndarray, answer: int) -> bool:
        """Whether ``answer`` put first an option whose true reward is below another's.

        For a ranking, the option ranked first is judged; About Equal is never wrong.
        """
        top = _top_option(self.choice, answer, len(query))
        if top is None:
            return False
        rewards = self.true_rewards(query)
        return bool(rewards[top] < rewards.max())

    def __call__(self, query: np.ndarray) -> int:
        """Answer ``query`` ``(K, d)``, counting wrong and About Equal answers."""
        p = self.answer_probabilities(np.asarray(query, dtype=np.float64))
        answer = int(self._generator.choice(len(p), p=p))
        self.n_wrong += self.is_wrong(query, answer)
        self.n_about_equal += answer == self.choice.about_equal
        return answer


@dataclass(eq=False)
class SimulatedUser(_Answering):
    """A simulated person with true weights ``w*`` who answers by sampling ``choice``.

    Attributes:
        weights: ``(d,)`` true reward weights.
        choice: the choice model the user answers by (with the user's own
            ``beta`` and ``delta``).
        rng: Generator or seed for the answers.
        n_wrong: answers so far that picked an option of lower true reward.
        n_about_equal: "About Equal" answers so far.
    """

    weights: np.ndarray
    choice: ChoiceModel
    rng: Any = None
    n_wrong: int = 0
    n_about_equal: int = 0
    _generator: np.random.Generator = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self.weights = as_float_array("true_weights", self.weights, ndim=1, shape_hint="(d,)")
        with np.errstate(over="ignore"):
            norm = np.linalg.norm(self.weights)
        if not norm > 0:
            raise InputError("`true_weights` must not be the zero vector.")
        if not np.isfinite(norm):
            raise InputError(
                f"`true_weights` are too large to normalize (as large as "
                f"{np.max(np.abs(self.weights)):.3g}); only their direction matters: scale them "
                "down (e.g. divide by the largest)."
            )
        self._generator = as_generator(self.rng)

    def _check_query(self, query: np.ndarray) -> np.ndarray:
        """``query`` ``(K, d)`` (or trajectories ``(N, d)``) with the user's ``d``."""
        array = np.asarray(query, dtype=np.float64)
        if array.ndim != 2 or array.shape[1] != len(self.weights):
            raise InputError(
                f"this user has d = {len(self.weights)} true weights, but the features it is "
                f"asked about have shape {array.shape} (expected (K, {len(self.weights)})); "
                "give the user one weight per feature of the query set."
            )
        return array

    @classmethod
    def random(cls, d: int, choice: ChoiceModel, *, rng: RngLike = None) -> SimulatedUser:
        """A user with weights uniform on the unit sphere of R^d, drawn from ``rng``."""
        generator = as_generator(rng)
        return cls(unit_sphere(1, d, rng=generator)[0], choice, generator)

    def answer_probabilities(self, query: np.ndarray) -> np.ndarray:
        """Probabilities of every answer to ``query`` ``(K, d)``."""
        query = self._check_query(query)
        log_p = self.choice.log_probs(self.weights[None], query[None])[0, 0]
        p = np.exp(log_p)
        return p / p.sum()

    def true_rewards(self, query: np.ndarray) -> np.ndarray:
        """True rewards ``w* . Phi`` ``(K,)`` of a query's options ``(K, d)``."""
        return self._check_query(query) @ self.weights

    def best_trajectories(self, features: np.ndarray, n: int) -> np.ndarray:
        """Indices of the ``n`` trajectories of ``features`` ``(N, d)`` with the highest true
        reward, best first: the user's demonstrations from a trajectory set."""
        from dempref.trajopt import best_in_set  # one ranking of a set, shared with trajopt

        features = self._check_query(features)
        if n > len(features):
            raise InputError(f"cannot demonstrate {n} trajectories from a set of {len(features)}.")
        return best_in_set(features, self.weights, n)


def _top_option(choice: ChoiceModel, answer: int, n_options: int) -> int | None:
    """The option ``answer`` puts first; models without ``top_option`` answer by index."""
    top_option = getattr(choice, "top_option", None)
    if top_option is not None:
        return top_option(answer, n_options)
    return None if answer == getattr(choice, "about_equal", None) else int(answer)


@dataclass(eq=False)
class RewardUser(_Answering):
    """A simulated person whose true reward is any function of the trajectory features,
    answering by sampling ``choice`` on those rewards (e.g. a nonlinear ground truth).

    Attributes:
        reward: ``(N, d) -> (N,)`` true rewards of trajectory features.
        choice: the choice model the user answers by.
        rng: Generator or seed for the answers.
        n_wrong: answers so far that picked an option of lower true reward.
        n_about_equal: "About Equal" answers so far.
    """

    reward: Callable[[np.ndarray], np.ndarray]
    choice: ChoiceModel
    rng: Any = None
    n_wrong: int = 0
    n_about_equal: int = 0
    _generator: np.random.Generator = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self._generator = as_generator(self.rng)

    def rewards(self, features: np.ndarray) -> np.ndarray:
        """True rewards ``(N,)`` of features ``(N, d)``."""
        values = np.asarray(self.reward(np.asarray(features, dtype=np.float64)), dtype=np.float64)
        if values.shape != (len(features),) or not np.all(np.isfinite(values)):
            raise InputError(
                f"the user's `reward` must map ({len(features)}, d) features to "
                f"({len(features)},) finite rewards; got shape {values.shape}."
            )
        return values

    def answer_probabilities(self, query: np.ndarray) -> np.ndarray:
        """Probabilities of every answer to ``query`` ``(K, d)``."""
        # A choice model scores w . F; rewards as one feature with weight 1 are the same.
        rewards = self.true_rewards(query)
        log_p = self.choice.log_probs(np.ones((1, 1)), rewards[None, :, None])[0, 0]
        p = np.exp(log_p)
        return p / p.sum()

    def true_rewards(self, query: np.ndarray) -> np.ndarray:
        """True rewards ``(K,)`` of a query's options ``(K, d)``."""
        return self.rewards(query)

    def best_trajectories(self, features: np.ndarray, n: int) -> np.ndarray:
        """Indices of the ``n`` trajectories of ``features`` ``(N, d)`` with the highest true
        reward, best first."""
        if n > len(features):
            raise InputError(f"cannot demonstrate {n} trajectories from a set of {len(features)}.")
        return np.argsort(-self.rewards(features), kind="stable")[:n]
