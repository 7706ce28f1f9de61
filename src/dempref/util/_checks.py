"""Validation of user input, done once at the boundary of the library.

The helpers raise :class:`~dempref.errors.InputError` with a message that names
the argument, shows what came and says what was expected, so that no NumPy
traceback, NaN or silently wrong answer reaches the user.
"""

from __future__ import annotations

import math
import numbers
from typing import Any

import numpy as np

from dempref.errors import InputError, InputTypeError

MAX_RATIONALITY = 1e6
"""Largest rationality ``beta`` (of answers or of demonstrations) and minimum perceivable
difference ``delta`` accepted. Nothing is lost by the bound: at ``beta = 1e6`` a reward
difference of 1e-3 already makes an answer certain to within ``e^-1000``. Above it lie
numbers the arithmetic cannot carry: ``beta`` times a reward gap in the float32 query
scan becomes infinite near 3.4e38 (1e39 and 1e300 gave NaN values and a failed search)."""


def as_float_array(
    name: str,
    value: Any,
    *,
    ndim: int | tuple[int, ...],
    shape_hint: str,
    dtype: type = np.float64,
    allow_empty: bool = False,
) -> np.ndarray:
    """Return ``value`` as a finite float array with the given number of dimensions.

    Args:
        name: the argument's name, for the message.
        value: anything array-like.
        ndim: the number (or the allowed numbers) of dimensions.
        shape_hint: the expected shape in words, e.g. ``"(n_queries, K, d)"``.
        dtype: the floating dtype to convert to.
        allow_empty: whether a zero-length first axis is accepted.

    Raises:
        InputError: if the value is not numeric (complex values included: their
            imaginary part would be dropped), has the wrong number of
            dimensions, is empty, or holds NaN or infinite entries.
    """
    if isinstance(value, np.ndarray) and np.iscomplexobj(value):
        raise InputError(
            f"`{name}` holds complex numbers; it must be a real array of shape {shape_hint}."
        )
    try:
        # A cast that makes NaN or infinity (text "nan", numbers beyond the dtype) is
        # reported by the finiteness check below, not as a NumPy warning.
        with np.errstate(invalid="ignore", over="ignore"):
            array = np.asarray(value, dtype=dtype)
    except (TypeError, ValueError, OverflowError) as exc:
        raise InputError(
            f"`{name}` must be a numeric array of shape {shape_hint}; "
            f"could not convert it to numbers ({exc})."
        ) from None
    allowed = (ndim,) if isinstance(ndim, int) else ndim
    if array.ndim not in allowed:
        raise InputError(
            f"`{name}` must be a {' or '.join(f'{k}-D' for k in allowed)} array of shape "
            f"{shape_hint}; got shape {array.shape}."
        )
    if not allow_empty and (array.size == 0 or array.shape[0] == 0):
        raise InputError(f"`{name}` is empty; expected shape {shape_hint} with at least one row.")
    # A sum is NaN or infinite if an entry is (or if finite entries overflow): checking it
    # first spares a boolean temporary the size of the array (38 MiB for 5,000,000 queries).
    with np.errstate(over="ignore", invalid="ignore"):
        total = array.sum()
    if not np.isfinite(total) and not np.all(np.isfinite(array)):
        bad = np.argwhere(~np.isfinite(array))[0]
        raise InputError(
            f"`{name}` holds NaN or infinite values (first at index {tuple(int(i) for i in bad)}); "
            "all entries must be finite."
        )
    return array


MAX_FEATURE = 1e100
"""Largest feature magnitude accepted: products of weights with differences of larger
features overflow float64 (to NaN likelihoods). Rescale such features."""


def check_feature_scale(name: str, array: np.ndarray) -> np.ndarray:
    """Return ``array`` after checking every entry is at most :data:`MAX_FEATURE` in size."""
    if array.size and float(np.max(np.abs(array))) > MAX_FEATURE:
        raise InputError(
            f"`{name}` holds values as large as {float(np.max(np.abs(array))):.3g}; features "
            f"must be at most {MAX_FEATURE:.0e} in magnitude. Rescale them (e.g. divide by "
            "their standard deviation)."
        )
    return array


def check_nonnegative(name: str, value: Any) -> float | np.ndarray:
    """Return ``value`` (a number or an array) after checking it is finite and >= 0."""
    array = np.asarray(value, dtype=np.float64)
    if not np.all(np.isfinite(array)) or np.any(array < 0):
        raise InputError(f"`{name}` must be a finite number >= 0; got {value!r}.")
    return float(array) if array.ndim == 0 else array


def is_real(value: Any) -> bool:
    """Whether ``value`` is a real number (Python or NumPy; not a bool, not a string)."""
    return isinstance(value, numbers.Real | np.integer | np.floating) and not isinstance(
        value, bool | np.bool_
    )


def shown(value: Any, limit: int = 40) -> str:
    """``repr(value)``, cut short if it is long (an integer of 400 digits)."""
    text = repr(value)
    return text if len(text) <= limit else f"{text[: limit // 2]}... ({len(text)} characters)"


def check_number(
    name: str, value: Any, *, low: float = -math.inf, high: float = math.inf, why: str = ""
) -> float:
    """Return ``value`` as a float after checking it is a finite real number in
    ``[low, high]`` (``why`` says what the upper bound is for).

    Raises:
        InputTypeError: it is not a number (a string, a bool, ``None``).
        InputError: it is NaN, infinite or out of the range.
    """
    if not is_real(value):
        raise InputTypeError(
            f"`{name}` must be a number in [{low:g}, {high:g}]; got {type(value).__name__} "
            f"{shown(value)}."
        )
    try:
        number = float(value)
    except OverflowError:  # an integer beyond float64, e.g. 10**400
        number = math.inf
    if not math.isfinite(number) or not low <= number <= high:
        raise InputError(
            f"`{name}` must be a finite number in [{low:g}, {high:g}]; got {shown(value)}." + why
        )
    return number


def check_rationality(name: str, value: Any) -> float | np.ndarray:
    """Return ``beta``, ``beta_D`` or ``delta`` (a number, or one per sample) after checking
    it is real, finite and in ``[0, MAX_RATIONALITY]``."""
    why = f" Above {MAX_RATIONALITY:.0e} answers are already certain and the arithmetic overflows."
    if isinstance(value, np.ndarray) and value.ndim:
        if value.dtype.kind not in "iuf":
            raise InputTypeError(f"`{name}` must hold numbers; got an array of {value.dtype}.")
        if not np.all(np.isfinite(value)) or np.any((value < 0) | (value > MAX_RATIONALITY)):
            raise InputError(
                f"`{name}` must hold finite numbers in [0, {MAX_RATIONALITY:g}]." + why
            )
        return value
    return check_number(name, value, low=0.0, high=MAX_RATIONALITY, why=why)


def check_index(name: str, value: Any, size: int | None = None) -> int:
    """Return ``value`` as an int after checking it is an integer index (not a bool, not a
    float: 1.5 or 2.0 would be truncated or taken silently) in ``0 .. size - 1``.

    Raises:
        InputTypeError: it is not an integer.
        InputError: it is negative or not below ``size``.
    """
    span = "an integer index >= 0" if size is None else f"an integer index in 0 .. {size - 1}"
    if isinstance(value, bool | np.bool_) or not isinstance(value, int | np.integer):
        raise InputTypeError(f"`{name}` must be {span}; got {type(value).__name__} {value!r}.")
    if value < 0 or (size is not None and value >= size):
        raise InputError(f"`{name}` must be {span}; got {value}.")
    return int(value)


def check_positive_int(name: str, value: Any, *, minimum: int = 1) -> int:
    """Return ``value`` as an int after checking it is an integer >= ``minimum``."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise InputError(f"`{name}` must be an integer >= {minimum}; got {value!r}.")
    if value < minimum:
        raise InputError(f"`{name}` must be an integer >= {minimum}; got {value}.")
    return int(value)


def check_choice(name: str, value: str, options: Any) -> str:
    """Return ``value`` after checking it is one of ``options``."""
    if value not in options:
        listed = ", ".join(repr(o) for o in options)
        raise InputError(f"`{name}` must be one of {listed}; got {value!r}.")
    return value
