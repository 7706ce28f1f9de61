r"""Graded preferences: "A is much better / slightly better / about equal / ... / B much better".

The person answers a two-option query with one of five ordered grades. The model is an
ordinal logit (a cumulative-link model) over the scaled reward gap
``g = beta (R_B - R_A)`` of option B (index 1) over option A (index 0): with the four cut
points ``-tau_2 < -tau_1 < tau_1 < tau_2``, ``tau_1 = delta`` and
``tau_2 = delta + margin``,

.. math:: P(a \le k \mid Q, w) = \sigma(\theta_k - g), \qquad
    \theta = (-\tau_2, -\tau_1, \tau_1, \tau_2),

so answer 0 ("A much better") is likely when A's reward is far above B's, and answer 4
("B much better") when B's is. The person perceives ``g`` plus logistic noise and reports
the band it falls in; the middle band ``[-delta, delta]`` is "About Equal".

Merging the grades gives the weak model exactly: ``P(0) + P(1)``, ``P(2)`` and
``P(3) + P(4)`` are :class:`~dempref.core.choice.Weak`'s option A, About Equal and option B
with the same ``beta`` and ``delta`` (the weak model is the three-band ordinal logit with
cut points ``-delta, delta``). So ``delta = 0`` merges to the strict model, and a graded
answer says at least what a weak one does, plus how much.

References:
    McCullagh, *Regression Models for Ordinal Data*, JRSS B 1980 (the cumulative logit).
    Bıyık et al., IJRR 2022, eq. (weak_noisily_optimal) (the three-band case).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from dempref.core.choice import (
    BETA_PRIOR_MAX,
    DELTA_PRIOR_MAX,
    pair_differences,
)
from dempref.errors import InputError
from dempref.util._checks import MAX_RATIONALITY, check_number, check_rationality

ABOUT_EQUAL = 2
"""The graded answer "About Equal" (the middle of the five)."""

ANSWER_VALUES = (
    "a_much_better",
    "a_slightly_better",
    "about_equal",
    "b_slightly_better",
    "b_much_better",
)
"""The five answers as a person gives them in JSON, in the order of the integer answers."""


def _log_sigmoids(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    r"""``(log sigma(x), log sigma(-x))`` without overflow or cancellation, in the dtype of
    ``x``: ``min(x, 0) - l`` and ``-max(x, 0) - l`` with ``l = log(1 + e^{-|x|})``."""
    shared = np.log1p(np.exp(-np.abs(x)))
    return np.minimum(x, 0) - shared, -np.maximum(x, 0) - shared


def _log_band_width(width: Any, dtype: np.dtype) -> Any:
    r"""``log(1 - e^{-width})`` of a band's width ``>= 0``: finite for width 0 (a huge
    negative number, so that ``p log p = 0`` in the acquisitions, as for the weak model)."""
    with np.errstate(divide="ignore"):
        value = np.log(-np.expm1(-np.asarray(width, dtype=dtype)))
    return np.maximum(value, np.finfo(dtype).min / 4)


def _per_sample(value: Any, dtype: np.dtype) -> Any:
    """A scalar stays a scalar; one value per sample ``(M,)`` broadcasts over ``(M, n)``."""
    array = np.asarray(value, dtype=dtype)
    return array[:, None] if array.ndim == 1 else array


@dataclass(frozen=True)
class Graded:
    r"""Graded preference between two options: five ordered answers, an ordinal logit.

    Answers, with ``g = beta (R_1 - R_0)`` and ``L(x) = log sigma(x)``:

    ====  =====================  ==================================================
    a     meaning                ``log P(a)``
    ====  =====================  ==================================================
    0     A much better          ``L(-tau_2 - g)``
    1     A slightly better      ``L(-tau_1 - g) + L(g + tau_2) + log(1 - e^{-margin})``
    2     About Equal            ``L(tau_1 - g) + L(g + tau_1) + log(1 - e^{-2 delta})``
    3     B slightly better      ``L(tau_2 - g) + L(g - tau_1) + log(1 - e^{-margin})``
    4     B much better          ``L(g - tau_2)``
    ====  =====================  ==================================================

    with ``tau_1 = delta`` and ``tau_2 = delta + margin``. Each middle band uses
    ``sigma(b) - sigma(a) = sigma(b) sigma(-a) (1 - e^{-(b - a)})``, so no probability is
    a difference of two nearly equal numbers, and ``|beta R|`` of 1e6 stays finite.

    Defaults: ``delta = 1`` is the weak model's default, so merging the grades of a
    default graded person gives exactly a default weak person (``Weak()``);
    ``margin = 2`` puts "much" at a perceived gap of 3, three times the About Equal
    half-width and a little more than one standard deviation of the logistic noise
    (``pi / sqrt(3) = 1.81``) beyond it: for two equal options a person says "much
    better" (either way) with probability ``2 sigma(-3) = 0.095``, and for a gap of
    ``g = 3`` half the time. These are reasoned choices, not fitted to answers.

    Args:
        beta: rationality, in ``[0, MAX_RATIONALITY]``; 0 answers every grade with the
            probabilities of a tie.
        delta: half-width of the About Equal band ``tau_1``, in ``[0, MAX_RATIONALITY]``
            (0 makes About Equal impossible).
        margin: how far beyond ``delta`` the "much" threshold ``tau_2`` lies, in
            ``(0, MAX_RATIONALITY]``.

    Learned parameters: ``beta`` and ``delta`` (``Belief(learn=...)``), as for the weak
    model; ``margin`` is fixed (the belief samples only ``delta``, ``beta`` and
    ``beta_D``).
    """

    name: ClassVar[str] = "graded"
    learnable: ClassVar[dict[str, float]] = {"delta": DELTA_PRIOR_MAX, "beta": BETA_PRIOR_MAX}
    about_equal: ClassVar[int | None] = ABOUT_EQUAL
    pair_form: ClassVar[str | None] = None  # no closed form of the belief or fused kernels
    beta: float = 1.0
    delta: float = 1.0
    margin: float = 2.0

    def __post_init__(self) -> None:
        check_rationality("beta", self.beta)
        check_rationality("delta", self.delta)
        check_number("margin", self.margin, low=0.0, high=MAX_RATIONALITY)
        if not self.margin > 0:
            raise InputError(
                f"`margin` must be > 0 (the 'slightly better' answers need a band of "
                f"their own); got {self.margin!r}."
            )

    def answer_values(self, n_options: int) -> list[Any]:
        """The five grades (:data:`ANSWER_VALUES`), from "A much better" to "B much better"."""
        return list(ANSWER_VALUES)

    def encode_answer(self, value: Any, n_options: int) -> int:
        """A grade of :data:`ANSWER_VALUES`, or its integer answer 0 .. 4."""
        if isinstance(value, str) and value in ANSWER_VALUES:
            return ANSWER_VALUES.index(value)
        if isinstance(value, int | np.integer) and not isinstance(value, bool) and 0 <= value < 5:
            return int(value)
        raise InputError(
            f"a graded query is answered with one of {', '.join(map(repr, ANSWER_VALUES))} "
            f"or its index 0 .. 4; got {value!r}."
        )

    def n_answers(self, n_options: int) -> int:
        return len(ANSWER_VALUES)

    def check_options(self, n_options: int) -> None:
        if n_options != 2:
            raise InputError(
                f"graded queries have exactly K = 2 options (answered by five grades); got "
                f"K = {n_options}. Use the strict or ranking model for larger queries."
            )

    def top_option(self, answer: int, n_options: int) -> int | None:
        """The option the grade prefers (0 for answers 0, 1; 1 for 3, 4), ``None`` for 2."""
        if answer == ABOUT_EQUAL:
            return None
        return 0 if answer < ABOUT_EQUAL else 1

    def log_probs(
        self,
        weights: np.ndarray,
        features: np.ndarray,
        *,
        beta: Any = None,
        delta: Any = None,
    ) -> np.ndarray:
        """Log-probabilities of the five grades.

        Args:
            weights: ``(M, d)``.
            features: ``(n, 2, d)``.
            beta, delta: override the model's values; scalars or ``(M,)`` arrays when
                they are learned jointly with ``w``.

        Returns:
            ``(M, n, 5)``, answers in the order of :data:`ANSWER_VALUES`; with
            ``delta = 0`` the About Equal entry is a huge negative number (probability 0).
        """
        self.check_options(features.shape[1])
        dtype = features.dtype
        b = _per_sample(self.beta if beta is None else beta, dtype)
        tau1 = _per_sample(self.delta if delta is None else delta, dtype)
        margin = np.asarray(self.margin, dtype=dtype)
        tau2 = tau1 + margin
        g = b * pair_differences(weights, features)  # beta (R_1 - R_0), (M, n)
        # The four cut points enter only through g - theta_k: one sigmoid pair each.
        up2, down2 = _log_sigmoids(g + tau2)  # log sigma(g + tau_2), log sigma(-tau_2 - g)
        up1, down1 = _log_sigmoids(g + tau1)
        up_1, down_1 = _log_sigmoids(g - tau1)
        up_2, down_2 = _log_sigmoids(g - tau2)
        log_slight = _log_band_width(margin, dtype)
        log_equal = _log_band_width(2 * tau1, dtype)
        return np.stack(
            [
                down2,
                down1 + up2 + log_slight,
                down_1 + up1 + log_equal,
                down_2 + up_1 + log_slight,
                up_2,
            ],
            axis=-1,
        )
