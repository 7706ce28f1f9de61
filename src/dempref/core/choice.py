r"""Human choice models: how a person with reward weights ``w`` answers a query.

A query is ``K`` trajectories with features ``F[k]``; the reward of option ``k``
is ``R_k = w . F[k]``. Each model maps weights ``W`` of shape ``(M, d)`` and
queries ``F`` of shape ``(n, K, d)`` to log-probabilities of shape
``(M, n, A)``: one row per weight sample, one column per query, one entry per
possible answer. Everything is computed in log space, so ``beta * R`` of 1e4
or more never overflows.

Answers are integers: the index of the chosen option, and for weak queries
:data:`ABOUT_EQUAL` (= 2) for "About Equal". A full ranking of ``K`` options
(:class:`Ranking`) is the index of the ranking, best option first, in the order
of ``itertools.permutations(range(K))``; :func:`ranking_to_answer` and
:func:`answer_to_ranking` convert.

Adding a model means one new class with ``name``, ``learnable`` (the parameters
a belief may sample, each with the upper end of its uniform prior),
``about_equal`` (its "About Equal" answer, or ``None``), ``n_answers``,
``check_options``, ``top_option``, ``answer_values`` / ``encode_answer``
(answers as a person gives them in JSON) and ``log_probs``, registered in
:data:`CHOICE_MODELS` (a live registry: a plugin registers its model there, or
through the entry-point group ``dempref.choice_models``). A model whose two-option
likelihood is exactly the strict or the weak closed form says so in ``pair_form``
(the belief and the fused kernels use the closed form then).

References:
    Bıyık, Losey, Palan, Landolfi, Shevchuk, Sadigh. *Learning Reward Functions
    from Diverse Sources of Human Feedback: Optimally Integrating Demonstrations
    and Preferences*, IJRR 2022. Eqs. (noisily_optimal) and
    (weak_noisily_optimal).
    Plackett, *The Analysis of Permutations*, JRSS C 1975; Luce, *Individual
    Choice Behavior*, 1959 (the ranking model).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from dataclasses import dataclass
from functools import cache
from typing import Any, ClassVar, Protocol

import numpy as np

from dempref.errors import InputError
from dempref.util._checks import check_choice, check_rationality
from dempref.util.registry import Lazy, Registry

ABOUT_EQUAL = 2
"""The answer that means "About Equal" in a weak query (options are 0 and 1)."""

BETA_PRIOR_MAX = 10.0
"""Upper end of the uniform prior of a learned ``beta`` (every model has one)."""

DELTA_PRIOR_MAX = 5.0
"""Upper end of the uniform prior of a learned ``delta`` (weak queries)."""


def _softplus(x: np.ndarray) -> np.ndarray:
    """``log(1 + exp(x))`` without overflow, in the dtype of ``x``."""
    return np.maximum(x, 0) + np.log1p(np.exp(-np.abs(x)))


def _strict_pair_terms(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Log-probabilities of options 0 and 1 of two-option strict queries, from the scaled
    reward gaps ``a = beta (R_1 - R_0)``."""
    log_p0 = -_softplus(a)
    return log_p0, log_p0 + a


def _weak_terms(a: np.ndarray, dl: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Log-probabilities of option 0, option 1 and About Equal of weak queries, from the
    scaled reward gaps ``a`` and ``delta`` (a scalar or per-sample ``(M, 1)``)."""
    log_p0 = -_softplus(dl + a)
    log_p1 = -_softplus(dl - a)
    with np.errstate(divide="ignore"):
        # log(e^{2 delta} - 1) = 2 delta + log(1 - e^{-2 delta}), stable for large delta.
        log_gap = 2 * dl + np.log(-np.expm1(-2 * np.asarray(dl)))
    # delta = 0 makes About Equal impossible: a huge finite log keeps p * log p = 0.
    log_gap = np.maximum(log_gap, np.finfo(a.dtype).min / 4)
    return log_p0, log_p1, log_gap + log_p0 + log_p1


def _per_sample(value: Any, dtype: np.dtype) -> np.ndarray | float:
    """A scalar stays a scalar; an array of shape ``(M,)`` broadcasts over ``(M, n)``."""
    array = np.asarray(value, dtype=dtype)
    return array[:, None] if array.ndim == 1 else array


def rewards(weights: np.ndarray, features: np.ndarray) -> np.ndarray:
    """Rewards ``R[m, q, k] = W[m] . F[q, k]``.

    Args:
        weights: ``(M, d)``.
        features: ``(n, K, d)``.

    Returns:
        ``(M, n, K)``.
    """
    n, k, d = features.shape
    flat = features.reshape(n * k, d) @ weights.T
    return flat.reshape(n, k, -1).transpose(2, 0, 1)


def pair_differences(weights: np.ndarray, features: np.ndarray) -> np.ndarray:
    """Reward differences ``R[m, q, 1] - R[m, q, 0]`` of two-option queries; ``(M, n)``."""
    return weights @ (features[:, 1, :] - features[:, 0, :]).T


class ChoiceModel(Protocol):
    """The protocol every choice model follows."""

    name: ClassVar[str]
    learnable: ClassVar[dict[str, float]]
    about_equal: ClassVar[int | None]
    beta: float
    # Optional: "strict" or "weak" when the model's two-option likelihood is exactly that
    # closed form (PAIR_FORMS), so the belief and the fused kernels may use it; else None.
    pair_form: ClassVar[str | None]

    def n_answers(self, n_options: int) -> int:
        """How many answers a query with ``n_options`` options has."""
        ...

    def check_options(self, n_options: int) -> None:
        """Raise :class:`InputError` if the model cannot ask queries of that size."""
        ...

    def top_option(self, answer: int, n_options: int) -> int | None:
        """The option an answer puts first, or ``None`` (About Equal)."""
        ...

    def answer_values(self, n_options: int) -> list[Any]:
        """Every answer as a person gives it in JSON, in the order of the integer answers."""
        ...

    def encode_answer(self, value: Any, n_options: int) -> int:
        """The integer answer of ``value`` as given in JSON (:meth:`answer_values`)."""
        ...

    def log_probs(
        self,
        weights: np.ndarray,
        features: np.ndarray,
        *,
        beta: Any = None,
        delta: Any = None,
    ) -> np.ndarray:
        """Log-probabilities ``(M, n, A)`` of every answer."""
        ...


@dataclass(frozen=True)
class Strict:
    r"""Strict preference: the person must pick one of ``K >= 2`` options.

    .. math:: P(q = k \mid Q, w) = \exp(\beta R_k) / \sum_j \exp(\beta R_j)

    Args:
        beta: rationality (inverse temperature), in ``[0, MAX_RATIONALITY]``
            (:data:`dempref.util._checks.MAX_RATIONALITY`); 0 answers at random.
    """

    name: ClassVar[str] = "strict"
    learnable: ClassVar[dict[str, float]] = {"beta": BETA_PRIOR_MAX}
    about_equal: ClassVar[int | None] = None
    pair_form: ClassVar[str | None] = "strict"
    beta: float = 1.0

    def __post_init__(self) -> None:
        check_rationality("beta", self.beta)

    def answer_values(self, n_options: int) -> list[Any]:
        """The chosen option's index."""
        return list(range(n_options))

    def encode_answer(self, value: Any, n_options: int) -> int:
        return _encode_listed(self, value, n_options)

    def n_answers(self, n_options: int) -> int:
        return n_options

    def check_options(self, n_options: int) -> None:
        if n_options < 2:
            raise InputError(f"strict queries need K >= 2 options; got K = {n_options}.")

    def top_option(self, answer: int, n_options: int) -> int | None:
        """The option ``answer`` puts first: the chosen one."""
        return int(answer)

    def log_probs(
        self,
        weights: np.ndarray,
        features: np.ndarray,
        *,
        beta: Any = None,
        delta: Any = None,
    ) -> np.ndarray:
        """Log-probabilities of picking each option.

        Args:
            weights: ``(M, d)``.
            features: ``(n, K, d)``.
            beta: overrides the model's ``beta``; a scalar or one value per
                sample, shape ``(M,)``, when beta is learned.
            delta: ignored (strict queries have no "About Equal").

        Returns:
            ``(M, n, K)``.
        """
        b = _per_sample(self.beta if beta is None else beta, features.dtype)
        if features.shape[1] == 2:
            a = b * pair_differences(weights, features)
            return np.stack(_strict_pair_terms(a), axis=-1)
        scaled = rewards(weights, features) * (b[..., None] if np.ndim(b) else b)
        top = scaled.max(axis=2, keepdims=True)
        shifted = scaled - top
        return shifted - np.log(np.exp(shifted).sum(axis=2, keepdims=True))


@dataclass(frozen=True)
class Weak:
    r"""Weak preference: two options and "About Equal" (answer :data:`ABOUT_EQUAL`).

    .. math::
        P(q = k) = 1 / (1 + \exp(\delta + \beta (R_{k'} - R_k))), \quad
        P(\Upsilon) = (e^{2\delta} - 1) P(q = 0) P(q = 1)

    The three probabilities sum to one; ``delta = 0`` gives the strict model
    (with an "About Equal" answer of probability zero).

    Args:
        beta: rationality, in ``[0, MAX_RATIONALITY]``.
        delta: minimum perceivable difference, in ``[0, MAX_RATIONALITY]``.
    """

    name: ClassVar[str] = "weak"
    learnable: ClassVar[dict[str, float]] = {"delta": DELTA_PRIOR_MAX, "beta": BETA_PRIOR_MAX}
    about_equal: ClassVar[int | None] = ABOUT_EQUAL
    pair_form: ClassVar[str | None] = "weak"
    beta: float = 1.0
    delta: float = 1.0

    def __post_init__(self) -> None:
        check_rationality("beta", self.beta)
        check_rationality("delta", self.delta)

    def answer_values(self, n_options: int) -> list[Any]:
        """Option 0, option 1, or ``"about_equal"``."""
        return [0, 1, "about_equal"]

    def encode_answer(self, value: Any, n_options: int) -> int:
        return _encode_listed(self, value, n_options)

    def n_answers(self, n_options: int) -> int:
        return 3

    def check_options(self, n_options: int) -> None:
        if n_options != 2:
            raise InputError(
                f"weak queries have exactly K = 2 options (plus About Equal); got K = {n_options}. "
                "Use the strict model for larger queries."
            )

    def top_option(self, answer: int, n_options: int) -> int | None:
        """The chosen option, or ``None`` for About Equal."""
        return None if answer == ABOUT_EQUAL else int(answer)

    def log_probs(
        self,
        weights: np.ndarray,
        features: np.ndarray,
        *,
        beta: Any = None,
        delta: Any = None,
    ) -> np.ndarray:
        """Log-probabilities of (option 0, option 1, About Equal).

        Args:
            weights: ``(M, d)``.
            features: ``(n, 2, d)``.
            beta, delta: override the model's values; scalars or ``(M,)``
                arrays when they are learned jointly with ``w``.

        Returns:
            ``(M, n, 3)``; when ``delta = 0`` the About Equal entry is a huge
            negative number (its probability is exactly 0).
        """
        b = _per_sample(self.beta if beta is None else beta, features.dtype)
        dl = _per_sample(self.delta if delta is None else delta, features.dtype)
        a = b * pair_differences(weights, features)
        return np.stack(_weak_terms(a, dl), axis=-1)


@dataclass(frozen=True)
class StrictHinge:
    r"""Strict two-option preference under a hinge likelihood (the DemPref authors' learner).

    The likelihood of an answer, as the belief weighs it, is a hinge on the scaled reward
    gap: with ``x = beta (R_chosen - R_other)``,

    .. math:: \log L(q \mid Q, w) = \min(0, x)

    so an answer consistent with ``w`` costs nothing and an inconsistent one costs
    linearly. It is not a probability: ``L(0) + L(1) = 1 + e^{-|x|} > 1``. The predictive
    probabilities that the acquisitions and a simulated person use are the hinge values
    normalized over the two answers,

    .. math:: P(q = k \mid Q, w) = L(k) / (L(0) + L(1)),

    which equal the likelihood up to a factor that depends on ``w`` (so a belief built from
    :meth:`log_probs` would differ from one built from :meth:`answer_log_likelihood`; the
    belief uses the latter).

    Args:
        beta: scale of the reward gap inside the hinge, ``>= 0`` (the authors used 5).
    """

    name: ClassVar[str] = "strict-hinge"
    learnable: ClassVar[dict[str, float]] = {}
    about_equal: ClassVar[int | None] = None
    pair_form: ClassVar[str | None] = None  # the hinge is no closed form of PAIR_FORMS
    same_question_as: ClassVar[str | None] = "strict"
    """A person answers it as a ``strict`` question; it differs only in how the learner
    weighs the answer, so an app offers ``strict`` and not this as a kind of question."""
    beta: float = 5.0

    def __post_init__(self) -> None:
        check_rationality("beta", self.beta)

    def answer_values(self, n_options: int) -> list[Any]:
        """The chosen option's index."""
        return list(range(n_options))

    def encode_answer(self, value: Any, n_options: int) -> int:
        return _encode_listed(self, value, n_options)

    def n_answers(self, n_options: int) -> int:
        return n_options

    def check_options(self, n_options: int) -> None:
        if n_options != 2:
            raise InputError(
                f"strict-hinge queries have exactly K = 2 options; got K = {n_options}. "
                "Use the strict model for larger queries."
            )

    def top_option(self, answer: int, n_options: int) -> int | None:
        """The chosen option."""
        return int(answer)

    def _gaps(self, weights: np.ndarray, features: np.ndarray, beta: Any) -> np.ndarray:
        self.check_options(features.shape[1])
        b = _per_sample(self.beta if beta is None else beta, features.dtype)
        return b * pair_differences(weights, features)

    def log_probs(
        self,
        weights: np.ndarray,
        features: np.ndarray,
        *,
        beta: Any = None,
        delta: Any = None,
    ) -> np.ndarray:
        """Normalized predictive log-probabilities of picking option 0 or 1.

        Args:
            weights: ``(M, d)``.
            features: ``(n, 2, d)``.
            beta: overrides the model's ``beta``; a scalar or ``(M,)``.
            delta: ignored.

        Returns:
            ``(M, n, 2)``.
        """
        a = self._gaps(weights, features, beta)  # beta (R_1 - R_0)
        log_total = np.log1p(np.exp(-np.abs(a)))  # log(L(0) + L(1)) = log(1 + e^{-|a|})
        return np.stack([np.minimum(0, -a) - log_total, np.minimum(0, a) - log_total], axis=-1)

    def answer_log_likelihood(
        self,
        weights: np.ndarray,
        features: np.ndarray,
        answers: np.ndarray,
        *,
        beta: Any = None,
        delta: Any = None,
    ) -> np.ndarray:
        """``sum_i min(0, beta (R_chosen - R_other))`` for every row of ``weights``; ``(M,)``.

        Args:
            weights: ``(M, d)``.
            features: ``(n, 2, d)`` the answered queries.
            answers: ``(n,)`` their answers (0 or 1).
            beta: overrides the model's ``beta``.
            delta: ignored.
        """
        a = self._gaps(weights, features, beta)
        sign = np.where(np.asarray(answers) == 1, 1.0, -1.0).astype(features.dtype)
        return np.minimum(0, sign * a).sum(axis=1)


PAIR_FORMS = ("strict", "weak")
"""Closed forms of a two-option likelihood a model may declare as its ``pair_form``:
:class:`Strict`'s logistic and :class:`Weak`'s with About Equal."""


def answered_log_likelihood(
    choice: ChoiceModel,
    weights: np.ndarray,
    features: np.ndarray,
    answers: np.ndarray,
    *,
    differences: np.ndarray | None = None,
    beta: Any = None,
    delta: Any = None,
) -> np.ndarray:
    """``sum_i log P(answers[i] | features[i], w)`` for every row of ``weights``.

    The same numbers as picking the answers out of :meth:`ChoiceModel.log_probs`, but
    two-option queries compute only the log-probability of the given answer: the belief
    sampler calls this at every step, where that is most of the cost.

    Args:
        choice: the choice model.
        weights: ``(M, d)``.
        features: ``(n, K, d)`` the answered queries.
        answers: ``(n,)`` their answers.
        differences: ``(d, n)`` ``features[:, 1] - features[:, 0]`` transposed, if the
            caller keeps it (two-option queries only).
        beta, delta: overrides, as in :meth:`ChoiceModel.log_probs`.

    Returns:
        ``(M,)``.
    """
    own = getattr(choice, "answer_log_likelihood", None)
    if own is not None:
        # A model whose likelihood is not its predictive probabilities says so itself.
        return own(weights, features, answers, beta=beta, delta=delta)
    form = getattr(choice, "pair_form", None)
    two_options = features.shape[1] == 2 and form in PAIR_FORMS
    if not two_options:
        log_p = choice.log_probs(weights, features, beta=beta, delta=delta)
        return np.take_along_axis(log_p, answers[None, :, None], axis=2)[..., 0].sum(axis=1)
    if differences is None:
        differences = (features[:, 1, :] - features[:, 0, :]).T
    b = _per_sample(choice.beta if beta is None else beta, features.dtype)
    a = b * (weights @ differences)
    if form == "strict":
        log_p0, log_p1 = _strict_pair_terms(a)
        return np.where(answers == 0, log_p0, log_p1).sum(axis=1)
    dl = _per_sample(choice.delta if delta is None else delta, features.dtype)
    log_p0, log_p1, log_about_equal = _weak_terms(a, dl)
    picked = np.where(answers == 0, log_p0, np.where(answers == 1, log_p1, log_about_equal))
    return picked.sum(axis=1)


MAX_RANKED_OPTIONS = 6
"""Largest ``K`` of a ranking query (``6! = 720`` answers)."""


@cache
def permutations(n_options: int) -> np.ndarray:
    """Every ranking of ``n_options`` options, best first, in ``itertools.permutations`` order.

    Returns:
        ``(K!, K)`` int64, read-only; row ``a`` is the ranking that answer ``a`` encodes.
    """
    table = np.array(list(itertools.permutations(range(n_options))), dtype=np.int64)
    table.flags.writeable = False
    return table


@cache
def _ranking_tables(n_options: int) -> tuple[tuple[tuple[int, ...], ...], np.ndarray]:
    """The subsets of two or more options, and which one each ranking's tail is.

    Returns:
        ``subsets``: option indices of each subset; ``tails``: ``(K!, K - 1)``,
        ``tails[a, i]`` the subset of options ranked ``i``-th or later by answer ``a``.
    """
    subsets = [
        c
        for size in range(2, n_options + 1)
        for c in itertools.combinations(range(n_options), size)
    ]
    index = {frozenset(c): s for s, c in enumerate(subsets)}
    tails = np.array(
        [
            [index[frozenset(order[i:])] for i in range(n_options - 1)]
            for order in permutations(n_options)
        ],
        dtype=np.int64,
    )
    return tuple(subsets), tails


def ranking_to_answer(ranking: Any) -> int:
    """The integer answer of a full ranking (option indices, best first).

    ``ranking_to_answer([0, 1, 2]) == 0`` and ``ranking_to_answer([2, 1, 0]) == 5``:
    the index of the ranking in ``itertools.permutations(range(K))`` order
    (the Lehmer code of the permutation).

    Raises:
        InputError: if ``ranking`` is not a permutation of ``0 .. K - 1``.
    """
    order = [int(v) for v in np.asarray(ranking).reshape(-1)]
    k = len(order)
    if k < 2 or sorted(order) != list(range(k)):
        raise InputError(
            f"`ranking` must list every option index 0 .. K - 1 once, best first (K >= 2); "
            f"got {list(order)}."
        )
    answer = 0
    remaining = list(range(k))
    for position, option in enumerate(order):
        rank = remaining.index(option)
        answer += rank * math.factorial(k - 1 - position)
        remaining.pop(rank)
    return answer


def answer_to_ranking(answer: int, n_options: int) -> tuple[int, ...]:
    """The ranking (option indices, best first) that the integer ``answer`` encodes.

    Raises:
        InputError: if ``answer`` is not in ``0 .. K! - 1``.
    """
    total = math.factorial(n_options)
    if (
        isinstance(answer, bool)
        or not isinstance(answer, int | np.integer)
        or not (0 <= answer < total)
    ):
        raise InputError(
            f"`answer` must be an integer in 0 .. {total - 1} (a ranking of K = {n_options} "
            f"options); got {answer!r}."
        )
    return tuple(int(v) for v in permutations(n_options)[int(answer)])


@dataclass(frozen=True)
class Ranking:
    r"""Full ranking of ``K`` options under the Plackett–Luce model.

    The person ranks the options best first; answer ``a`` is the ranking
    ``permutations(K)[a]`` (see :func:`ranking_to_answer`). With
    :math:`\pi` the ranking,

    .. math::
        P(\pi \mid Q, w) = \prod_{i=1}^{K} \frac{\exp(\beta R_{\pi_i})}
            {\sum_{j \geq i} \exp(\beta R_{\pi_j})}

    i.e. the best option is picked by the strict model, then the best of the
    rest, and so on. With ``K = 2`` it is exactly the strict model.

    Args:
        beta: rationality, ``>= 0``.

    References:
        Plackett 1975; Luce 1959. Used for reward learning by Myers et al.,
        *Learning Multimodal Rewards from Rankings*, CoRL 2021, and in APReL's
        ``FullRankingQuery``.
    """

    name: ClassVar[str] = "rank"
    learnable: ClassVar[dict[str, float]] = {"beta": BETA_PRIOR_MAX}
    about_equal: ClassVar[int | None] = None
    pair_form: ClassVar[str | None] = None
    beta: float = 1.0

    def __post_init__(self) -> None:
        check_rationality("beta", self.beta)

    def answer_values(self, n_options: int) -> list[Any]:
        """Every ranking (option indices, best first)."""
        return [list(r) for r in permutations(n_options).tolist()]

    def encode_answer(self, value: Any, n_options: int) -> int:
        """A ranking (a list of option indices, best first), or its integer answer."""
        if isinstance(value, list | tuple):
            if len(value) != n_options:
                raise InputError(
                    f"a ranking of K = {n_options} options lists {n_options} indices; "
                    f"got {list(value)!r}."
                )
            return ranking_to_answer(value)
        answer_to_ranking(value, n_options)  # checks the range
        return int(value)

    def n_answers(self, n_options: int) -> int:
        return math.factorial(n_options)

    def check_options(self, n_options: int) -> None:
        if not 2 <= n_options <= MAX_RANKED_OPTIONS:
            raise InputError(
                f"ranking queries need 2 <= K <= {MAX_RANKED_OPTIONS} options (K! answers); "
                f"got K = {n_options}."
            )

    def top_option(self, answer: int, n_options: int) -> int | None:
        """The option ranked first by ``answer``."""
        return int(permutations(n_options)[int(answer), 0])

    def log_probs(
        self,
        weights: np.ndarray,
        features: np.ndarray,
        *,
        beta: Any = None,
        delta: Any = None,
    ) -> np.ndarray:
        """Log-probabilities of every ranking.

        Args:
            weights: ``(M, d)``.
            features: ``(n, K, d)``.
            beta: overrides the model's ``beta``; a scalar or ``(M,)``.
            delta: ignored.

        Returns:
            ``(M, n, K!)``, rankings in :func:`permutations` order.
        """
        k = features.shape[1]
        self.check_options(k)
        b = _per_sample(self.beta if beta is None else beta, features.dtype)
        scaled = rewards(weights, features) * (b[..., None] if np.ndim(b) else b)
        # Every denominator is the log-sum-exp of the options not yet ranked: a subset of
        # the K options. Each subset's is computed once, not once per ranking, and on
        # (M, n) slices: NumPy is slow at reducing a last axis of K <= 6 entries.
        options = [scaled[..., j] for j in range(k)]
        subsets, tails = _ranking_tables(k)
        lse = []
        for members in subsets:
            top = options[members[0]]
            for j in members[1:]:
                top = np.maximum(top, options[j])
            lse.append(top + np.log(sum(np.exp(options[j] - top) for j in members)))
        log_p = np.empty(scaled.shape[:2] + (len(tails),), dtype=scaled.dtype)
        for answer, order in enumerate(permutations(k)):
            # the last option's factor is 1
            log_p[..., answer] = sum(
                options[order[i]] - lse[tails[answer, i]] for i in range(k - 1)
            )
        return log_p


def _check_model(name: str, model: Any) -> None:
    missing = [
        attribute
        for attribute in ("learnable", "about_equal", "n_answers", "check_options", "log_probs")
        if not hasattr(model, attribute)
    ]
    if not isinstance(model, type) or not dataclasses.is_dataclass(model) or missing:
        raise InputError(
            f"choice model {name!r} must be a dataclass following the ChoiceModel protocol "
            f"(dempref.core.choice.ChoiceModel); got {model!r}"
            + (f", which lacks {', '.join(missing)}." if missing else ".")
        )
    if getattr(model, "name", None) != name:
        raise InputError(
            f"choice model {name!r} must be registered under its `name`; its class says "
            f"{getattr(model, 'name', None)!r}."
        )


CHOICE_MODELS: Registry[type] = Registry(
    "choice model", argument="query", group="dempref.choice_models", check=_check_model
)
"""Choice models by name (a live :class:`~dempref.util.registry.Registry`; plugins join it
through the entry-point group ``dempref.choice_models``)."""
CHOICE_MODELS.register("strict", Strict)
CHOICE_MODELS.register("weak", Weak)
CHOICE_MODELS.register("rank", Ranking)
CHOICE_MODELS.register("strict-hinge", StrictHinge)
CHOICE_MODELS.register("graded", Lazy("dempref.core.graded:Graded"))  # imported when asked for


def model_parameters(name: str) -> tuple[str, ...]:
    """The parameters of the choice model called ``name`` (e.g. ``("beta", "delta")``)."""
    check_choice("query", name, CHOICE_MODELS)
    return tuple(f.name for f in dataclasses.fields(CHOICE_MODELS[name]))


def make_choice_model(name: str, **params: float) -> ChoiceModel:
    """Return the choice model called ``name`` (``"strict"``, ``"weak"`` or ``"rank"``).

    Raises:
        InputError: for an unknown name, or a parameter the model does not have.
    """
    accepted = model_parameters(name)
    unknown = sorted(set(params) - set(accepted))
    if unknown:
        raise InputError(
            f"the {name!r} choice model has no parameter {', '.join(map(repr, unknown))}; "
            f"it takes {', '.join(accepted)}."
        )
    return CHOICE_MODELS[name](**params)


def _encode_listed(model: ChoiceModel, value: Any, n_options: int) -> int:
    """The position of ``value`` among the model's :meth:`answer_values`."""
    values = model.answer_values(n_options)
    for answer, listed in enumerate(values):
        if type(value) is type(listed) and value == listed:
            return answer
    raise InputError(
        f"a {model.name} query with K = {n_options} is answered with one of "
        f"{', '.join(map(repr, values))}; got {value!r}."
    )


def check_answers(model: ChoiceModel, answers: Any, n_options: int) -> np.ndarray:
    """Return ``answers`` as an int array after checking each is a valid answer.

    Raises:
        InputError: if an answer is not an integer in ``0 .. n_answers - 1``.
    """
    array = np.asarray(answers)
    n_answers = model.n_answers(n_options)
    valid = {
        "weak": "0 or 1, or 2 (ABOUT_EQUAL)",
        "rank": f"0 .. {n_answers - 1}, a ranking's index (see ranking_to_answer)",
    }.get(model.name, f"0 .. {n_answers - 1}")
    if array.size and not np.issubdtype(array.dtype, np.integer):
        if not np.issubdtype(array.dtype, np.floating) or np.any(array != np.round(array)):
            raise InputError(f"answers must be integers ({valid}); got {answers!r}.")
    array = array.astype(np.int64)
    if np.any((array < 0) | (array >= n_answers)):
        bad = array[(array < 0) | (array >= n_answers)][0]
        raise InputError(
            f"answer {int(bad)} is out of range for a {model.name} query with K = {n_options}; "
            f"expected {valid}."
        )
    return array
