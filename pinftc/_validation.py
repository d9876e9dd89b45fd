"""Small validation helpers shared by the typed containers.

Booleans are not numbers here: ``True`` where a number is expected (``dt=True``) is a
typed error, never 1.0.
"""

from __future__ import annotations

import numbers
import os
import warnings
from collections.abc import Mapping
from typing import Any

import numpy as np

from pinftc.errors import ParameterError, PinftcWarning


def as_float_array(
    name: str, value: Any, error: type[ParameterError] = ParameterError
) -> np.ndarray:
    """``value`` as a float array; raises ``error`` (not a bare ValueError) if it is not numeric.

    Strings and booleans (also inside sequences or as a boolean array) are refused.
    """
    if isinstance(value, (str, bool, np.bool_)) or _holds_bool(value):
        raise error(name, value, "a number or a sequence of numbers (not a bool or a string)")
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise error(name, value, "a number or a sequence of numbers") from None


def _holds_bool(value: Any) -> bool:
    """True for a boolean array or a (nested) list/tuple with a bool in it."""
    if isinstance(value, np.ndarray):
        return value.dtype == np.bool_
    if isinstance(value, (list, tuple)):
        return any(isinstance(x, (bool, np.bool_)) or _holds_bool(x) for x in value)
    return False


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
    """Return ``value`` as a float, raising if it is not a finite number (a bool is not)."""
    if isinstance(value, (bool, np.bool_)):
        raise ParameterError(name, value, "a finite number (not a bool)")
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


MAX_NESTING = 32
"""Deepest nesting of tables and lists accepted in a document (scenario, campaign, stored
run, fault dict); a valid scenario nests about 6 deep (``faults[0].fault.windows[0]``)."""


def nesting_depth(value: Any, limit: int = MAX_NESTING) -> int:
    """How deep ``value`` nests mappings and lists/tuples (a scalar is 0), counted iteratively.

    Stops as soon as the depth passes ``limit`` (returns ``limit + 1``), so a hostile
    document thousands deep costs no recursion and little time.
    """
    deepest = 0
    stack: list[tuple[Any, int]] = [(value, 0)]
    while stack:
        node, depth = stack.pop()
        if isinstance(node, Mapping):
            children: Any = node.values()
        elif isinstance(node, (list, tuple)):
            children = node
        else:
            continue
        depth += 1
        if depth > limit:
            return limit + 1
        deepest = max(deepest, depth)
        stack.extend((child, depth) for child in children)
    return deepest


def nesting_problem(value: Any, limit: int = MAX_NESTING) -> str | None:
    """None when ``value`` nests at most ``limit`` deep, else a message stating the limit."""
    if nesting_depth(value, limit) <= limit:
        return None
    return f"nests tables/lists more than {limit} deep (the limit; a scenario needs about 6)"


def cores() -> int:
    """The cores this process may run on (its CPU affinity where known, else os.cpu_count())."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # not on every platform
        return max(1, os.cpu_count() or 1)


def clamp_to_cores(name: str, value: int) -> int:
    """``value`` (already checked >= 1), at most :func:`cores`; a PinftcWarning if clamped.

    More CPU-bound processes or threads than cores only compete for them, and thousands
    exhaust the machine (process table, OpenMP's thread stacks) before any work is done.
    """
    limit = cores()
    if value <= limit:
        return int(value)
    warnings.warn(
        f"{name} = {value} is more than the {limit} cores of this machine; using {limit}",
        PinftcWarning,
        stacklevel=3,
    )
    return limit
