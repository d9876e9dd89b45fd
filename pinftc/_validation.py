"""Small validation helpers shared by the typed containers."""

from __future__ import annotations

import numbers
from typing import Any

import numpy as np

from pinftc.errors import ParameterError


def as_float_array(
    name: str, value: Any, error: type[ParameterError] = ParameterError
) -> np.ndarray:
    """``value`` as a float array; raises ``error`` (not a bare ValueError) if it is not numeric."""
    if isinstance(value, str):
        raise error(name, value, "a number or a sequence of numbers")
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise error(name, value, "a number or a sequence of numbers") from None


def as_finite_array(
    name: str, value: Any, error: type[ParameterError] = ParameterError
) -> np.ndarray:
    """``value`` as an at-least-1-D float array; raises ``error`` if not numeric or not finite."""
    arr = np.atleast_1d(as_float_array(name, value, error))
    if not np.all(np.isfinite(arr)):
        raise error(name, value, "finite")
    return arr


def is_real(value: Any) -> bool:
    """True for a real number (int, float, NumPy scalar), False for bool, str, None..."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def as_joint_vector(
    name: str, value: Any, n: int, error: type[ParameterError] = ParameterError
) -> np.ndarray:
    """Broadcast a scalar or length-``n`` sequence to a float array of shape ``(n,)``.

    Raises:
        ParameterError (or ``error``): wrong length, or not finite.
    """
    arr = as_float_array(name, value, error)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    elif arr.shape == (1,) and n != 1:
        arr = np.full(n, float(arr[0]))
    if arr.shape != (n,):
        raise error(name, value, f"a scalar or a sequence of length {n}")
    if not np.all(np.isfinite(arr)):
        raise error(name, value, "finite (no NaN or inf)")
    return arr


def check_range(
    name: str,
    arr: np.ndarray,
    *,
    low: float | None = None,
    high: float | None = None,
    low_open: bool = True,
    high_open: bool = True,
    error: type[ParameterError] = ParameterError,
) -> None:
    """Check every element of ``arr`` lies in the given interval; the message states it."""
    ok = np.ones(arr.shape, dtype=bool)
    if low is not None:
        ok &= arr > low if low_open else arr >= low
    if high is not None:
        ok &= arr < high if high_open else arr <= high
    if not np.all(ok):
        left = "(" if low_open else "["
        right = ")" if high_open else "]"
        lo = "-inf" if low is None else f"{low:g}"
        hi = "inf" if high is None else f"{high:g}"
        bad = arr[~ok]
        raise error(
            name, bad.tolist() if bad.size > 1 else float(bad[0]), f"in {left}{lo}, {hi}{right}"
        )


def check_finite(name: str, value: Any) -> float:
    """Return ``value`` as a float, raising if it is not a finite number."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ParameterError(name, value, "a finite number") from None
    if not np.isfinite(x):
        raise ParameterError(name, value, "a finite number")
    return x


def common_length(**values: Any) -> int:
    """The joint count shared by several per-joint arguments (scalars broadcast).

    Raises:
        ParameterError: two non-scalar arguments have different lengths (names both).
    """
    sizes = {name: np.atleast_1d(as_float_array(name, v)).size for name, v in values.items()}
    lengths = {size for size in sizes.values() if size != 1}
    if len(lengths) > 1:
        names = ", ".join(sizes)
        raise ParameterError(names, sizes, "scalars or sequences of one common length")
    return lengths.pop() if lengths else 1
