"""Simulated users: true reward weights answering by the choice model."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dempref.core.choice import ChoiceModel
from dempref.errors import InputError
from dempref.util._checks import MAX_RATIONALITY, as_float_array
from dempref.util.seeding import RngLike, as_generator, unit_sphere

DEFAULT_BETA = 1.0
"""Rationality of a simulated person's answers unless told otherwise: the paper's choice
model, ``P(k) ∝ exp(R_k)`` (and the app's model of a person)."""

NOISELESS = math.inf
"""``beta`` of a simulated person who always picks the better option."""

_LIMIT_BETA = 1e200
"""The finite stand-in for ``beta = inf``: every choice model depends on ``beta`` through
``beta (R_k - R_j)``, so at this scale any reward gap above ~1e-150 is decided with
certainty, while an exact tie keeps the model's own tie probabilities (for a weak query,
``P(A) = P(B) = 1 / (1 + e^delta)`` and About Equal the rest): the limit as ``beta``
grows, computed by the model's own log-space formula."""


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
            ``delta``, and ``beta`` unless ``beta`` is given).
        rng: Generator or seed for the answers.
        beta: the user's rationality, overriding ``choice.beta`` (keyword only);
            :data:`NOISELESS` (``math.inf``) for a user who always picks the option of
            higher true reward (an exact tie is answered as the model answers a tie:
            at random between the options, or by the weak model's About Equal rule).
        n_wrong: answers so far that picked an option of lower true reward.
        n_about_equal: "About Equal" answers so far.
    """

    weights: np.ndarray
    choice: ChoiceModel
    rng: Any = None
    n_wrong: int = 0
    n_about_equal: int = 0
    beta: float | None = field(default=None, kw_only=True)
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
        self.beta = check_user_beta(self.beta)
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

    @property
    def rationality(self) -> float:
        """The beta the user answers with: ``beta`` if given, else the choice model's."""
        return float(self.choice.beta) if self.beta is None else self.beta

    @classmethod
    def random(cls, d: int, choice: ChoiceModel, *, rng: RngLike = None) -> SimulatedUser:
        """A user with weights uniform on the unit sphere of R^d, drawn from ``rng``."""
        generator = as_generator(rng)
        return cls(unit_sphere(1, d, rng=generator)[0], choice, generator)

    def answer_probabilities(self, query: np.ndarray) -> np.ndarray:
        """Probabilities of every answer to ``query`` ``(K, d)``."""
        query = self._check_query(query)
        beta = self.rationality
        beta = _LIMIT_BETA if math.isinf(beta) else beta
        log_p = self.choice.log_probs(self.weights[None], query[None], beta=beta)[0, 0]
        p = np.exp(log_p)
        return p / p.sum()

    def true_rewards(self, query: np.ndarray) -> np.ndarray:
        """True rewards ``w* . Phi`` ``(K,)`` of a query's options ``(K, d)``."""
        return self._check_query(query) @ self.weights

    def best_trajectories(self, features: np.ndarray, n: int) -> np.ndarray:
        """Indices of the ``n`` trajectories of ``features`` ``(N, d)`` with the highest true
        reward, best first: the user's demonstrations from a trajectory set."""
        from dempref.domains.trajopt import best_in_set  # one ranking of a set, shared with trajopt

        features = self._check_query(features)
        if n > len(features):
            raise InputError(f"cannot demonstrate {n} trajectories from a set of {len(features)}.")
        return best_in_set(features, self.weights, n)


def check_user_beta(beta: Any) -> float | None:
    """Return a simulated user's ``beta`` (``None``: the choice model's) after checking it is
    a number ``>= 0`` or ``math.inf``."""
    if beta is None:
        return None
    try:
        value = float(beta)
    except (TypeError, ValueError):
        value = math.nan
    if isinstance(beta, bool) or math.isnan(value) or value < 0:
        raise InputError(
            f"the simulated user's `beta` must be a number >= 0, or inf for a user who always "
            f"picks the better option; got {beta!r}."
        )
    if MAX_RATIONALITY < value < math.inf:
        raise InputError(
            f"the simulated user's `beta` must be at most {MAX_RATIONALITY:g} (beyond it every "
            f"answer is already certain), or inf for a user who always picks the better "
            f"option; got {beta!r}."
        )
    return value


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
