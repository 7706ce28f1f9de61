r"""Fused float32 kernels of information gain and volume removal (numba).

Imported only through :mod:`dempref.core.kernels`, which says when they are used.
Each kernel scores queries ``start .. stop - 1`` of two-option queries in one
pass: per block of :data:`BLOCK` queries it loads the feature gaps once, then
for every belief sample computes ``x = beta (R_1 - R_0)``, the answer
probabilities and (for information gain) the per-sample answer entropy, and
accumulates their sums over the samples in registers and L1-sized buffers.
No ``(M, n, A)`` array is ever made.

Closed forms (``e = exp(-|x|)``, so every exponential is of a non-positive
number and nothing overflows):

* strict: ``p_1 = sigmoid(x)``; the entropy of the answer
  ``H = softplus(x) - x sigmoid(x) = log1p(e) + |x| e / (1 + e)``, a sum of two
  non-negative terms (no cancellation for large ``|x|``);
* weak, with ``z_0 = delta + x``, ``z_1 = delta - x``:
  ``p_0 = sigmoid(-z_0)``, ``p_1 = sigmoid(-z_1)``,
  ``p_= = (e^{2 delta} - 1) p_0 p_1``, ``-log p_k = softplus(z_k)`` and
  ``-log p_= = softplus(z_0) + softplus(z_1) - log(e^{2 delta} - 1)``.

The exponential and the logarithm are written here as short polynomials
(Cody–Waite range reduction for ``exp``, the ``atanh`` series for ``log1p``)
because the loop vectorizer of LLVM only turns arithmetic, not calls into
the C library, into SIMD code. Their relative error is below 1e-7, the order
of float32 rounding. Inputs ``|x|`` are clamped at 100: beyond it every
probability is 0 or 1 and every entropy term 0 to float32 precision.
"""

from __future__ import annotations

import math

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

BLOCK = 256
"""Queries per inner block: the gaps and accumulators of a block stay in L1."""

# No nnan/ninf: the inputs are clamped so no NaN or inf arises, and the flags
# would let LLVM drop the clamps. reassoc lets the sums over samples vectorize.
_FASTMATH = {"nsz", "arcp", "contract", "afn", "reassoc"}
# error_model="numpy": a float division must not check for zero (that check
# alone stops the vectorizer).
_KERNEL = {"nogil": True, "cache": True, "fastmath": _FASTMATH, "error_model": "numpy"}
_INLINE = {"inline": "always", "fastmath": _FASTMATH, "error_model": "numpy"}

_F = np.float32
_LN2 = _F(math.log(2.0))
_LN2_HI = _F(0.693359375)  # exact in 10 bits: k * _LN2_HI has no rounding error
_LN2_LO = _F(math.log(2.0) - 0.693359375)
_INV_LN2 = _F(1.0 / math.log(2.0))
_TINY = _F(1e-30)


@intrinsic
def _float_from_bits(typingctx, bits):  # noqa: ANN001, ANN201 (numba's intrinsic protocol)
    """Reinterpret an int32 as the float32 with those bits."""
    signature = types.float32(types.int32)

    def codegen(context, builder, sig, args):  # noqa: ANN001, ANN202
        return builder.bitcast(args[0], ir.FloatType())

    return signature, codegen


@intrinsic
def _bits_from_float(typingctx, value):  # noqa: ANN001, ANN201
    """Reinterpret a float32 as the int32 with its bits."""
    signature = types.int32(types.float32)

    def codegen(context, builder, sig, args):  # noqa: ANN001, ANN202
        return builder.bitcast(args[0], ir.IntType(32))

    return signature, codegen


@njit(**_INLINE)
def _exp_nonpositive(t: float) -> float:
    """``exp(t)`` for ``t <= 0``; values below ``exp(-87)`` come out as about ``exp(-87)``."""
    t = max(t, _F(-87.0))
    k = np.floor(t * _INV_LN2 + _F(0.5))  # float32, as is every operand below
    r = (t - k * _LN2_HI) - k * _LN2_LO  # |r| <= ln2 / 2
    p = _F(1.0 / 5040.0)
    p = p * r + _F(1.0 / 720.0)
    p = p * r + _F(1.0 / 120.0)
    p = p * r + _F(1.0 / 24.0)
    p = p * r + _F(1.0 / 6.0)
    p = p * r + _F(0.5)
    p = p * r + _F(1.0)
    p = p * r + _F(1.0)
    return p * _float_from_bits(np.int32(k + _F(127.0)) << np.int32(23))  # p * 2^k


@njit(**_INLINE)
def _atanh_series(s: float) -> float:
    """``2 atanh(s)`` for ``|s| <= 1/3``, i.e. ``log((1 + s) / (1 - s))``."""
    z = s * s
    p = _F(1.0 / 13.0)
    p = p * z + _F(1.0 / 11.0)
    p = p * z + _F(1.0 / 9.0)
    p = p * z + _F(1.0 / 7.0)
    p = p * z + _F(1.0 / 5.0)
    p = p * z + _F(1.0 / 3.0)
    p = p * z + _F(1.0)
    return _F(2.0) * s * p


@njit(**_INLINE)
def _log_positive(p: float) -> float:
    """``log(p)`` for a normal float32 ``p > 0``."""
    bits = _bits_from_float(p)
    k = _F((bits >> np.int32(23)) - np.int32(127))
    m = _float_from_bits((bits & np.int32(0x007FFFFF)) | np.int32(0x3F800000))  # p = m 2^k
    if m > _F(1.4142135):  # m in [1/sqrt 2, sqrt 2): the series argument stays small
        m = m * _F(0.5)
        k = k + _F(1.0)
    f = m - _F(1.0)
    return k * _LN2 + _atanh_series(f / (_F(2.0) + f))


@njit(**_INLINE)
def _neg_p_log_p(p: float) -> float:
    return -p * _log_positive(p) if p > _TINY else _F(0.0)


@njit(**_INLINE)
def _load_gaps(
    trajectories: np.ndarray, pairs: np.ndarray, lo: int, nb: int, gaps: np.ndarray
) -> None:
    """``gaps[j, i] = F[q, 1, j] - F[q, 0, j]`` (float64) for ``q = lo + i``; implicit pairs
    if none."""
    d = trajectories.shape[1]
    implicit = pairs.shape[0] == 0
    for i in range(nb):
        q = lo + i
        a = 2 * q if implicit else pairs[q, 0]
        b = 2 * q + 1 if implicit else pairs[q, 1]
        for j in range(d):
            gaps[j, i] = trajectories[b, j] - trajectories[a, j]


@njit(**_INLINE)
def _scaled_gaps(
    weights_t: np.ndarray, m: int, gaps: np.ndarray, nb: int, wide: np.ndarray, x: np.ndarray
) -> None:
    """``x[i] = sum_j weights_t[j, m] gaps[j, i]``: ``beta (R_1 - R_0)`` of sample ``m``,
    clamped to ``[-100, 100]``.

    Summed in float64 (in ``wide``), then rounded to float32: the reward gap may be a
    small difference of large rewards, whose float32 rounding would dominate the error
    of everything after it. The rounding is a pass of its own so that the loops after
    it run at float32 width.
    """
    w = weights_t[0, m]
    for i in range(nb):
        wide[i] = w * gaps[0, i]
    for j in range(1, weights_t.shape[0]):
        w = weights_t[j, m]
        for i in range(nb):
            wide[i] += w * gaps[j, i]
    for i in range(nb):
        x[i] = _F(min(max(wide[i], -100.0), 100.0))


SUM_EVERY = 16
"""Samples summed in float32 before the sums move to float64: a float32 sum of ``M`` like
terms drifts by up to ``M / 2`` ulp (4e-6 with ``M = 100``), one of 16 terms by 8 ulp."""


@njit(**_INLINE)
def _flush(partial: np.ndarray, total: np.ndarray, nb: int) -> None:
    """``total += partial`` (float32 into float64) and ``partial = 0``, rows of ``nb`` entries."""
    for k in range(partial.shape[0]):
        for i in range(nb):
            total[k, i] += partial[k, i]
            partial[k, i] = 0


@njit(**_KERNEL)
def strict_pair_scores(
    trajectories: np.ndarray,
    pairs: np.ndarray,
    weights_t: np.ndarray,
    start: int,
    stop: int,
    information: bool,
    out: np.ndarray,
) -> None:
    """Information gain (bits) or volume removal of strict two-option queries.

    Args:
        trajectories: ``(T, d)`` float64 option features.
        pairs: ``(n, 2)`` int64 rows of ``trajectories`` per query, or
            ``(0, 2)``: query ``q`` is rows ``2q, 2q + 1``.
        weights_t: ``(d, M)`` float64, ``beta_m w_m`` as columns.
        start, stop: the queries scored.
        information: information gain if true, else volume removal.
        out: ``(stop - start,)`` float32, written.
    """
    d, n_samples = weights_t.shape
    gaps = np.empty((d, BLOCK))
    wide = np.empty(BLOCK)
    x = np.empty(BLOCK, np.float32)
    partial = np.zeros((3, BLOCK), np.float32)  # sums of p_0, p_1, H over a few samples
    total = np.empty((3, BLOCK))
    for lo in range(start, stop, BLOCK):
        nb = min(BLOCK, stop - lo)
        _load_gaps(trajectories, pairs, lo, nb, gaps)
        total[:] = 0
        for m in range(n_samples):
            _scaled_gaps(weights_t, m, gaps, nb, wide, x)
            if information:
                for i in range(nb):
                    xi = x[i]
                    ax = abs(xi)
                    e = _exp_nonpositive(-ax)
                    # One division for 1/(1+e) and e/(2+e) (the log1p argument).
                    r = _F(1.0) / ((_F(1.0) + e) * (_F(2.0) + e))
                    high = (_F(2.0) + e) * r  # sigmoid(|x|)
                    low = e * high  # sigmoid(-|x|)
                    partial[0, i] += low if xi >= 0 else high
                    partial[1, i] += high if xi >= 0 else low
                    partial[2, i] += _atanh_series(e * (_F(1.0) + e) * r) + ax * low
            else:
                for i in range(nb):
                    xi = x[i]
                    e = _exp_nonpositive(-abs(xi))
                    high = _F(1.0) / (_F(1.0) + e)
                    low = e * high
                    partial[0, i] += low if xi >= 0 else high
                    partial[1, i] += high if xi >= 0 else low
            if m % SUM_EVERY == SUM_EVERY - 1 or m == n_samples - 1:
                _flush(partial, total, nb)
        for i in range(nb):
            p0 = total[0, i] / n_samples
            p1 = total[1, i] / n_samples
            if information:
                h = _neg_p_log_p(_F(p0)) + _neg_p_log_p(_F(p1)) - total[2, i] / n_samples
                out[lo - start + i] = max(h, 0.0) * _INV_LN2
            else:
                out[lo - start + i] = 1.0 - (p0 * p0 + p1 * p1)


@njit(**_KERNEL)
def weak_pair_scores(
    trajectories: np.ndarray,
    pairs: np.ndarray,
    weights_t: np.ndarray,
    delta: np.ndarray,
    gap: np.ndarray,
    log_gap: np.ndarray,
    start: int,
    stop: int,
    information: bool,
    out: np.ndarray,
) -> None:
    """Information gain (bits) or volume removal of weak queries (A, B, About Equal).

    Args:
        trajectories, pairs, weights_t, start, stop, information, out: as
            :func:`strict_pair_scores`.
        delta: ``(M,)`` float32 minimum perceivable difference per sample.
        gap: ``(M,)`` float32 ``e^{2 delta} - 1`` (finite).
        log_gap: ``(M,)`` float32 ``log(e^{2 delta} - 1)``, 0 where ``delta = 0``
            (About Equal then has probability 0 and its term vanishes).
    """
    d, n_samples = weights_t.shape
    gaps = np.empty((d, BLOCK))
    wide = np.empty(BLOCK)
    x = np.empty(BLOCK, np.float32)
    partial = np.zeros((4, BLOCK), np.float32)  # sums of p_0, p_1, p_=, H
    total = np.empty((4, BLOCK))
    for lo in range(start, stop, BLOCK):
        nb = min(BLOCK, stop - lo)
        _load_gaps(trajectories, pairs, lo, nb, gaps)
        total[:] = 0
        for m in range(n_samples):
            _scaled_gaps(weights_t, m, gaps, nb, wide, x)
            dm = delta[m]
            cm = gap[m]
            lm = log_gap[m]
            if information:
                for i in range(nb):
                    z0 = min(max(dm + x[i], _F(-100.0)), _F(100.0))
                    z1 = min(max(dm - x[i], _F(-100.0)), _F(100.0))
                    e0 = _exp_nonpositive(-abs(z0))
                    e1 = _exp_nonpositive(-abs(z1))
                    r0 = _F(1.0) / ((_F(1.0) + e0) * (_F(2.0) + e0))
                    r1 = _F(1.0) / ((_F(1.0) + e1) * (_F(2.0) + e1))
                    i0 = (_F(2.0) + e0) * r0  # 1 / (1 + e0)
                    i1 = (_F(2.0) + e1) * r1
                    p0 = e0 * i0 if z0 >= 0 else i0  # sigmoid(-z0)
                    p1 = e1 * i1 if z1 >= 0 else i1
                    s0 = max(z0, _F(0.0)) + _atanh_series(e0 * (_F(1.0) + e0) * r0)
                    s1 = max(z1, _F(0.0)) + _atanh_series(e1 * (_F(1.0) + e1) * r1)
                    pe = cm * p0 * p1
                    partial[0, i] += p0
                    partial[1, i] += p1
                    partial[2, i] += pe
                    partial[3, i] += p0 * s0 + p1 * s1 + pe * (s0 + s1 - lm)
            else:
                for i in range(nb):
                    z0 = min(max(dm + x[i], _F(-100.0)), _F(100.0))
                    z1 = min(max(dm - x[i], _F(-100.0)), _F(100.0))
                    e0 = _exp_nonpositive(-abs(z0))
                    e1 = _exp_nonpositive(-abs(z1))
                    i0 = _F(1.0) / (_F(1.0) + e0)
                    i1 = _F(1.0) / (_F(1.0) + e1)
                    p0 = e0 * i0 if z0 >= 0 else i0
                    p1 = e1 * i1 if z1 >= 0 else i1
                    partial[0, i] += p0
                    partial[1, i] += p1
                    partial[2, i] += cm * p0 * p1
            if m % SUM_EVERY == SUM_EVERY - 1 or m == n_samples - 1:
                _flush(partial, total, nb)
        for i in range(nb):
            p0 = total[0, i] / n_samples
            p1 = total[1, i] / n_samples
            pe = total[2, i] / n_samples
            if information:
                h = (
                    _neg_p_log_p(_F(p0))
                    + _neg_p_log_p(_F(p1))
                    + _neg_p_log_p(_F(pe))
                    - total[3, i] / n_samples
                )
                out[lo - start + i] = max(h, 0.0) * _INV_LN2
            else:
                out[lo - start + i] = 1.0 - (p0 * p0 + p1 * p1 + pe * pe)


# ----- float64 rescoring ------------------------------------------------------------------
# The finalists of a scan are scored again in float64: the same closed forms, without the
# approximations that may cost accuracy (fast-math here only reorders sums, and the C
# library's log1p is used), so only the near-ties among them need the NumPy reference.
# The exponential is a polynomial again, accurate to about 2 ulp: strict volume removal
# can leave 10^5 finalists, and a vectorized exp scores them several times faster.
_EXACT = {"nogil": True, "cache": True, "fastmath": {"reassoc", "contract"}, "error_model": "numpy"}
_EXACT_INLINE = {"inline": "always", **{k: v for k, v in _EXACT.items() if k != "cache"}}
_LN2_HI64 = 6.93147180369123816490e-01  # fdlibm's split: k * _LN2_HI64 is exact
_LN2_LO64 = 1.90821492927058770002e-10


@intrinsic
def _double_from_bits(typingctx, bits):  # noqa: ANN001, ANN201
    """Reinterpret an int64 as the float64 with those bits."""
    signature = types.float64(types.int64)

    def codegen(context, builder, sig, args):  # noqa: ANN001, ANN202
        return builder.bitcast(args[0], ir.DoubleType())

    return signature, codegen


@njit(**_EXACT_INLINE)
def _exp_nonpositive64(t: float) -> float:
    """``exp(t)`` for ``t <= 0`` in float64 (``t`` below -708 counts as -708)."""
    t = max(t, -708.0)
    k = np.floor(t / math.log(2.0) + 0.5)
    r = (t - k * _LN2_HI64) - k * _LN2_LO64
    p = 1.0 / 6227020800.0  # Taylor series to r^13 / 13!: error below 1e-17 for |r| <= ln2/2
    for c in (
        1.0 / 479001600.0,
        1.0 / 39916800.0,
        1.0 / 3628800.0,
        1.0 / 362880.0,
        1.0 / 40320.0,
        1.0 / 5040.0,
        1.0 / 720.0,
        1.0 / 120.0,
        1.0 / 24.0,
        1.0 / 6.0,
        0.5,
        1.0,
        1.0,
    ):
        p = p * r + c
    return p * _double_from_bits(np.int64(k + 1023.0) << np.int64(52))


@njit(**_EXACT_INLINE)
def _exact_neg_p_log_p(p: float) -> float:
    return -p * math.log(p) if p > 0.0 else 0.0


@njit(**_EXACT_INLINE)
def _exact_rewards(
    trajectories: np.ndarray, pairs: np.ndarray, q: int, weights_t: np.ndarray, x: np.ndarray
) -> None:
    """``x[m] = beta_m w_m . (F[q, 1] - F[q, 0])`` for every sample, in float64."""
    a, b = pairs[q, 0], pairs[q, 1]
    x[:] = 0.0
    for j in range(weights_t.shape[0]):
        g = trajectories[b, j] - trajectories[a, j]
        for m in range(weights_t.shape[1]):
            x[m] += weights_t[j, m] * g


@njit(**_EXACT)
def strict_pair_scores_exact(
    trajectories: np.ndarray,
    pairs: np.ndarray,
    weights_t: np.ndarray,
    information: bool,
    out: np.ndarray,
) -> None:
    """Float64 values of the queries ``pairs`` ``(n, 2)``; ``weights_t`` ``(d, M)`` float64."""
    n_samples = weights_t.shape[1]
    x = np.empty(n_samples)
    for q in range(pairs.shape[0]):
        _exact_rewards(trajectories, pairs, q, weights_t, x)
        sum0 = 0.0
        sum1 = 0.0
        for m in range(n_samples):
            e = _exp_nonpositive64(-abs(x[m]))
            high = 1.0 / (1.0 + e)
            low = e * high
            sum1 += high if x[m] >= 0 else low
            sum0 += low if x[m] >= 0 else high
        p0 = sum0 / n_samples
        p1 = sum1 / n_samples
        if not information:
            out[q] = 1.0 - (p0 * p0 + p1 * p1)
            continue
        sum_h = 0.0
        for m in range(n_samples):
            ax = abs(x[m])
            e = math.exp(-ax)
            sum_h += math.log1p(e) + ax * e / (1.0 + e)
        h = _exact_neg_p_log_p(p0) + _exact_neg_p_log_p(p1) - sum_h / n_samples
        out[q] = max(h, 0.0) / math.log(2.0)


@njit(**_EXACT)
def weak_pair_scores_exact(
    trajectories: np.ndarray,
    pairs: np.ndarray,
    weights_t: np.ndarray,
    delta: np.ndarray,
    gap: np.ndarray,
    log_gap: np.ndarray,
    information: bool,
    out: np.ndarray,
) -> None:
    """Float64 values of weak queries ``pairs`` ``(n, 2)``; arguments as the float32 kernel's."""
    n_samples = weights_t.shape[1]
    x = np.empty(n_samples)
    for q in range(pairs.shape[0]):
        _exact_rewards(trajectories, pairs, q, weights_t, x)
        sum0 = 0.0
        sum1 = 0.0
        sum_eq = 0.0
        for m in range(n_samples):
            z0 = delta[m] + x[m]
            z1 = delta[m] - x[m]
            e0 = _exp_nonpositive64(-abs(z0))
            e1 = _exp_nonpositive64(-abs(z1))
            p0 = e0 / (1.0 + e0) if z0 >= 0 else 1.0 / (1.0 + e0)
            p1 = e1 / (1.0 + e1) if z1 >= 0 else 1.0 / (1.0 + e1)
            sum0 += p0
            sum1 += p1
            sum_eq += gap[m] * p0 * p1
        p0 = sum0 / n_samples
        p1 = sum1 / n_samples
        pe = sum_eq / n_samples
        if not information:
            out[q] = 1.0 - (p0 * p0 + p1 * p1 + pe * pe)
            continue
        sum_h = 0.0
        for m in range(n_samples):
            z0 = delta[m] + x[m]
            z1 = delta[m] - x[m]
            s0 = max(z0, 0.0) + math.log1p(math.exp(-abs(z0)))  # -log p_0
            s1 = max(z1, 0.0) + math.log1p(math.exp(-abs(z1)))
            q0 = math.exp(-s0)
            q1 = math.exp(-s1)
            sum_h += q0 * s0 + q1 * s1 + gap[m] * q0 * q1 * (s0 + s1 - log_gap[m])
        h = (
            _exact_neg_p_log_p(p0)
            + _exact_neg_p_log_p(p1)
            + _exact_neg_p_log_p(pe)
            - sum_h / n_samples
        )
        out[q] = max(h, 0.0) / math.log(2.0)
