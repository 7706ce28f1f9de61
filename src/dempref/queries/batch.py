r"""Batch query selection: ``b`` queries to ask at once (e.g. for crowdsourcing).

Every method first keeps the ``reduced_size`` (``B``, default 100) best
candidates by an :class:`~dempref.core.objective.Objective`, the acquisition
function minus cost (:func:`top_candidates`), then picks ``b`` of them (the
random baseline, :func:`select_random_batch`, draws the ``B`` candidates
uniformly instead, :func:`random_candidates`):

* ``greedy``: the ``b`` best (what one-at-a-time selection would rank first);
  the queries are often near-duplicates that carry the same information;
* ``medoids``: cluster the ``B`` candidates into ``b`` groups by k-medoids
  and ask each group's medoid;
* ``boundary-medoids``: the medoids among the candidates on the convex hull
  of the feature differences :math:`\psi = \Phi(\xi_1) - \Phi(\xi_2)` (``K = 2``);
* ``successive-elimination``: repeatedly drop, of the two closest remaining
  candidates, the one with the lower value, until ``b`` remain;
* ``dpp``: the (greedy) mode of a determinantal point process whose kernel
  trades the candidates' values against their similarity,
  :math:`L_{ij} = s_i s_j \exp(-D_{ij}^2 / 2R^2)`, :math:`s_i = v_i^\gamma`.

Distances between queries (:func:`query_distances`) compare what a query
asks: the options' features relative to the query's mean feature (the answer
depends only on differences), minimized over the order of the options. For
``K = 2`` this is :math:`\tfrac12 \min(\lVert\psi-\psi'\rVert, \lVert\psi+\psi'\rVert)
\cdot \sqrt2`, the distance of Bıyık & Sadigh made independent of which option
is shown first.

Everything is deterministic given the objective (whose random draws, for
Thompson sampling, are made once when it is made), and the random baseline
given its ``rng``.

References:
    Bıyık, Sadigh, *Batch Active Preference-Based Learning of Reward
    Functions*, CoRL 2018 (greedy, medoids, boundary medoids, successive
    elimination).
    Bıyık, Wang, Anari, Sadigh, *Batch Active Learning Using Determinantal
    Point Processes*, arXiv 1906.07975, 2019 (DPP).
    Chen, Zhang, Zhou, *Fast Greedy MAP Inference for Determinantal Point
    Process*, NeurIPS 2018 (the incremental greedy mode).
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from typing import Any

import numpy as np

from dempref.core.objective import Objective, Selection
from dempref.core.search import DEFAULT_CHUNK
from dempref.core.stopping import ConstantCost, CostFunction
from dempref.errors import InputError
from dempref.queries.sets import QuerySet
from dempref.util._checks import check_choice, check_positive_int
from dempref.util.registry import Registry
from dempref.util.seeding import RngLike, as_generator

DEFAULT_REDUCED_SIZE = 100
"""Candidates kept by the acquisition before a batch method picks ``b`` of them."""


# ----- candidates --------------------------------------------------------------------------
def top_candidates(
    query_set: QuerySet,
    objective: Objective,
    n_top: int,
    *,
    exclude: Any = None,
    chunk_size: int = DEFAULT_CHUNK,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The ``n_top`` candidates of highest ``objective`` (value minus cost), best first.

    Scored in float64 chunks. Ties go to the lower index.

    Returns:
        ``(indices, values, costs)``, each ``(n_top,)`` (fewer if the set,
        less the excluded queries, is smaller).
    """
    check_positive_int("n_top", n_top)
    objective.choice.check_options(query_set.n_options)
    n = query_set.n_queries
    allowed = _allowed(n, exclude)
    kept_index = np.zeros(0, dtype=np.int64)
    kept_value = np.zeros(0)
    kept_cost = np.zeros(0)
    for start in range(0, n, chunk_size):
        stop = min(start + chunk_size, n)
        features = query_set.chunk(start, stop, np.float64)
        values = np.asarray(objective.values(features), dtype=float)
        costs = np.asarray(objective.costs(features), dtype=float)
        index = np.arange(start, stop)[allowed[start:stop]]
        values, costs = values[allowed[start:stop]], costs[allowed[start:stop]]
        kept_index = np.concatenate([kept_index, index])
        kept_value = np.concatenate([kept_value, values])
        kept_cost = np.concatenate([kept_cost, costs])
        if len(kept_index) > n_top:
            order = _best_first(kept_value - kept_cost, kept_index)[:n_top]
            kept_index, kept_value, kept_cost = (
                kept_index[order],
                kept_value[order],
                kept_cost[order],
            )
    order = _best_first(kept_value - kept_cost, kept_index)
    return kept_index[order], kept_value[order], kept_cost[order]


def random_candidates(
    query_set: QuerySet,
    n_top: int,
    *,
    cost: CostFunction | None = None,
    exclude: Any = None,
    rng: RngLike = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The random baseline's candidates: ``n_top`` distinct uniform picks, value 0.

    One draw of ``rng`` (``choice`` without replacement) among the queries not excluded.

    Returns:
        ``(indices, values, costs)``, each ``(n_top,)`` (fewer if fewer are left), in
        the order drawn.
    """
    check_positive_int("n_top", n_top)
    cost = cost or ConstantCost(0.0)
    pool = np.flatnonzero(_allowed(query_set.n_queries, exclude))
    picks = as_generator(rng).choice(pool, size=min(n_top, len(pool)), replace=False)
    costs = cost(query_set.take(picks))
    return picks.astype(np.int64), np.zeros(len(picks)), np.asarray(costs, dtype=float)


def _allowed(n: int, exclude: Any) -> np.ndarray:
    """``(n,)`` mask of the queries that may be asked."""
    allowed = np.ones(n, dtype=bool)
    if exclude is not None and len(np.atleast_1d(exclude)):
        allowed[np.asarray(exclude, dtype=np.int64)] = False
    if not allowed.any():
        raise InputError("every query of the set is excluded; nothing is left to ask.")
    return allowed


def _best_first(objective: np.ndarray, index: np.ndarray) -> np.ndarray:
    """Order of decreasing objective, ties by increasing index."""
    return np.lexsort((index, -objective))


# ----- distances ---------------------------------------------------------------------------
def query_distances(features: Any) -> np.ndarray:
    r"""Distances ``(B, B)`` between queries ``(B, K, d)``.

    .. math:: D(Q, Q') = \min_\sigma \lVert C(Q) - C(Q')_\sigma \rVert_F

    with :math:`C(Q)` the options' features minus their mean (what the
    answer depends on) and :math:`\sigma` ranging over the orders of the
    options (a query does not change when its options are shown in another
    order). ``K! <= 24`` orders for ``K <= 4``.
    """
    array = np.asarray(features, dtype=np.float64)
    if array.ndim != 3:
        raise InputError(f"`features` must have shape (B, K, d); got shape {array.shape}.")
    b, k, d = array.shape
    centred = (array - array.mean(axis=1, keepdims=True)).reshape(b, k * d)
    sq = np.einsum("ij,ij->i", centred, centred)
    best = np.full((b, b), np.inf)
    for order in itertools.permutations(range(k)):
        permuted = (array[:, order] - array.mean(axis=1, keepdims=True)).reshape(b, k * d)
        sq_dist = sq[:, None] + sq[None, :] - 2 * centred @ permuted.T
        best = np.minimum(best, sq_dist)
    out = np.sqrt(np.maximum(best, 0))
    out = np.minimum(out, out.T)  # exact symmetry despite rounding
    np.fill_diagonal(out, 0.0)
    return out


# ----- the methods (on the B candidates; return positions into them) --------------------------
def greedy(distances: np.ndarray, values: np.ndarray, b: int, **_: Any) -> np.ndarray:
    """The ``b`` best candidates (they come best first)."""
    return np.arange(b)


def medoids(distances: np.ndarray, values: np.ndarray, b: int, **_: Any) -> np.ndarray:
    """k-medoids (Voronoi iteration) of the candidates into ``b`` clusters; their medoids.

    Initialized deterministically by farthest-first traversal from the best
    candidate; iterates assignment and medoid update until nothing changes
    (at most 100 rounds). Bıyık & Sadigh 2018, "Medoids".
    """
    return _kmedoids(distances, b)


def _kmedoids(distances: np.ndarray, b: int, max_rounds: int = 100) -> np.ndarray:
    chosen = [0]
    nearest = distances[0].copy()
    for _ in range(1, b):
        nearest_masked = nearest.copy()
        nearest_masked[chosen] = -1.0
        nxt = int(np.argmax(nearest_masked))
        chosen.append(nxt)
        nearest = np.minimum(nearest, distances[nxt])
    centres = np.array(chosen)
    for _ in range(max_rounds):
        assign = np.argmin(distances[:, centres], axis=1)
        assign[centres] = np.arange(b)  # a medoid belongs to its own cluster
        new = centres.copy()
        for c in range(b):
            members = np.flatnonzero(assign == c)
            within = distances[np.ix_(members, members)].sum(axis=1)
            new[c] = members[np.argmin(within)]
        if np.array_equal(new, centres):
            break
        centres = new
    return centres


def boundary_medoids(
    distances: np.ndarray, values: np.ndarray, b: int, *, features: np.ndarray, **_: Any
) -> np.ndarray:
    r"""Medoids of the candidates on the convex hull of :math:`\pm\psi`; ``K = 2`` only.

    Bıyık & Sadigh 2018, "Boundary medoids": queries on the boundary of the
    set of feature differences cut the belief most. Both signs of
    :math:`\psi` enter the hull (a query's options may be shown in either
    order). When fewer than ``b`` candidates lie on the hull, the best of the
    others fill the batch.
    """
    from scipy.spatial import ConvexHull, QhullError

    if features.shape[1] != 2:
        raise InputError(
            f"boundary medoids need two-option queries (K = 2); got K = {features.shape[1]}. "
            "Use medoids, successive-elimination or dpp."
        )
    psi = features[:, 0] - features[:, 1]
    points = np.concatenate([psi, -psi])
    try:
        hull = ConvexHull(points)
    except QhullError:
        try:
            hull = ConvexHull(points, qhull_options="QJ")  # joggle degenerate (flat) sets
        except QhullError:
            return greedy(distances, values, b)
    boundary = np.unique(hull.vertices % len(psi))
    if len(boundary) <= b:
        rest = np.setdiff1d(np.arange(len(psi)), boundary)  # ascending = best first
        return np.concatenate([boundary, rest[: b - len(boundary)]])
    picked = _kmedoids(distances[np.ix_(boundary, boundary)], b)
    return boundary[picked]


def successive_elimination(
    distances: np.ndarray, values: np.ndarray, b: int, **_: Any
) -> np.ndarray:
    """Drop, of the two closest candidates left, the lower-valued one, until ``b`` remain.

    Bıyık & Sadigh 2018, "Successive elimination". Ties of value drop the
    later (lower-ranked) candidate.
    """
    alive = np.ones(len(values), dtype=bool)
    d = distances.copy()
    np.fill_diagonal(d, np.inf)
    while alive.sum() > b:
        i, j = np.unravel_index(np.argmin(d), d.shape)
        drop = j if (values[i] > values[j] or (values[i] == values[j] and i < j)) else i
        alive[drop] = False
        d[drop, :] = np.inf
        d[:, drop] = np.inf
    return np.flatnonzero(alive)


def dpp(
    distances: np.ndarray, values: np.ndarray, b: int, *, gamma: float = 1.0, **_: Any
) -> np.ndarray:
    r"""Greedy mode of the DPP with kernel :math:`L_{ij} = s_i s_j e^{-D_{ij}^2/2R^2}`.

    Bıyık, Wang, Anari, Sadigh 2019. ``s_i = v_i^gamma`` are the candidates'
    values (shifted to be positive when some are negative, e.g. for Thompson
    sampling); higher ``gamma`` favours value over diversity. The bandwidth
    ``R`` is the median distance between candidates (deterministic; the
    authors' code draws it at random). The greedy mode adds, one at a time,
    the candidate that most increases :math:`\det L_S`, with the incremental
    Cholesky update of Chen et al. 2018.
    """
    v = np.asarray(values, dtype=np.float64)
    if v.min() < 0:
        v = v - v.min()
    s = (v + 1e-12 * max(1.0, float(v.max()))) ** gamma
    off = distances[~np.eye(len(v), dtype=bool)]
    positive = off[off > 0]
    radius = float(np.median(positive)) if len(positive) else 1.0
    kernel = np.exp(-np.square(distances) / (2 * radius**2)) * s[:, None] * s[None, :]
    n = len(v)
    gains = np.diag(kernel).copy()
    factors = np.zeros((b, n))
    chosen: list[int] = []
    for step in range(b):
        masked = gains.copy()
        masked[chosen] = -np.inf
        j = int(np.argmax(masked))
        chosen.append(j)
        if step == b - 1:
            break
        root = np.sqrt(max(gains[j], 1e-300))
        e = (kernel[j] - factors[:step].T @ factors[:step, j]) / root
        factors[step] = e
        gains = gains - np.square(e)
    return np.array(chosen)


def _check_method(name: str, method: Any) -> None:
    if not callable(method):
        raise InputError(
            f"batch method {name!r} must be a function (distances, values, b, *, features, "
            f"gamma) -> positions; got {method!r}."
        )


BATCH_METHODS: Registry[Callable[..., np.ndarray]] = Registry(
    "batch method", argument="batch_method", group="dempref.batch_methods", check=_check_method
)
"""Batch methods by CLI name: ``(distances, values, b, *, features, gamma) -> positions``
(a live :class:`~dempref.util.registry.Registry`; plugins join it through the entry-point group
``dempref.batch_methods``)."""
BATCH_METHODS.register("greedy", greedy)
BATCH_METHODS.register("medoids", medoids)
BATCH_METHODS.register("boundary-medoids", boundary_medoids)
BATCH_METHODS.register("successive-elimination", successive_elimination)
BATCH_METHODS.register("dpp", dpp)


def select_batch(
    query_set: QuerySet,
    objective: Objective,
    *,
    batch_size: int,
    method: str = "greedy",
    reduced_size: int = DEFAULT_REDUCED_SIZE,
    gamma: float = 1.0,
    exclude: Any = None,
) -> list[Selection]:
    """``batch_size`` distinct queries to ask at once, best objective first.

    Args:
        query_set, objective, exclude: as for :func:`dempref.core.search.select_query`.
        batch_size: ``b``, the number of queries.
        method: a key of :data:`BATCH_METHODS`.
        reduced_size: ``B >= b``, the candidates the method picks from.
        gamma: the DPP's value exponent.

    Returns:
        ``b`` :class:`~dempref.core.objective.Selection` (fewer only if fewer queries
        are left to ask).

    Raises:
        InputError: for an unknown method, ``b < 1`` or ``reduced_size < b``.
    """
    size = _check_batch(batch_size, method, reduced_size, gamma)
    candidates = top_candidates(query_set, objective, size, exclude=exclude)
    return _pick(query_set, candidates, batch_size, method, gamma)


def select_random_batch(
    query_set: QuerySet,
    *,
    batch_size: int,
    method: str = "greedy",
    reduced_size: int = DEFAULT_REDUCED_SIZE,
    gamma: float = 1.0,
    cost: CostFunction | None = None,
    exclude: Any = None,
    rng: RngLike = None,
) -> list[Selection]:
    """The random baseline's batch: the method of :func:`select_batch` applied to
    uniformly drawn candidates (:func:`random_candidates`), value 0.

    Args:
        query_set, batch_size, method, reduced_size, gamma, exclude: as for
            :func:`select_batch`.
        cost: cost function ``(n, K, d) -> (n,)``; default zero.
        rng: Generator or seed of the draw.
    """
    size = _check_batch(batch_size, method, reduced_size, gamma)
    candidates = random_candidates(query_set, size, cost=cost, exclude=exclude, rng=rng)
    return _pick(query_set, candidates, batch_size, method, gamma)


def _check_batch(batch_size: int, method: str, reduced_size: int, gamma: float) -> int:
    """Validate the batch arguments; the number of candidates to keep."""
    check_positive_int("batch_size", batch_size)
    check_choice("batch_method", method, BATCH_METHODS)
    check_positive_int("reduced_size", reduced_size)
    if reduced_size < batch_size:
        raise InputError(
            f"`reduced_size` ({reduced_size}) must be at least `batch_size` ({batch_size}): "
            "the batch is picked among the reduced_size best candidates."
        )
    if not np.isfinite(gamma) or gamma < 0:
        raise InputError(f"`gamma` must be a finite number >= 0; got {gamma!r}.")
    return reduced_size if method != "greedy" else batch_size


def _pick(
    query_set: QuerySet,
    candidates: tuple[np.ndarray, np.ndarray, np.ndarray],
    batch_size: int,
    method: str,
    gamma: float,
) -> list[Selection]:
    """The method's ``batch_size`` picks among ``(indices, values, costs)``, in their order."""
    index, values, costs = candidates
    b = min(batch_size, len(index))
    features = query_set.take(index)
    distances = query_distances(features) if method != "greedy" else np.zeros((0, 0))
    positions = BATCH_METHODS[method](distances, values - costs, b, features=features, gamma=gamma)
    positions = np.sort(np.asarray(positions, dtype=np.int64))  # best objective first
    return [
        Selection(int(index[i]), float(values[i]), float(costs[i]), float(values[i] - costs[i]))
        for i in positions
    ]
