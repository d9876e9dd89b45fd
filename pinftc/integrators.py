"""Fixed-step explicit Runge–Kutta tableaus (docs/method.md §7)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pinftc.errors import UnknownNameError

__all__ = ["INTEGRATORS", "ButcherTableau", "get_integrator", "stage_sum"]


@dataclass(frozen=True)
class ButcherTableau:
    """An explicit Runge–Kutta method.

    Attributes:
        name: Registry key.
        a: Strictly lower-triangular stage matrix, shape (s, s).
        b: Weights, shape (s,).
        c: Nodes, shape (s,).
        order: Classical order of accuracy.
    """

    name: str
    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    order: int

    @property
    def stages(self) -> int:
        """Number of stages s."""
        return int(self.b.size)


INTEGRATORS: dict[str, ButcherTableau] = {
    "euler": ButcherTableau("euler", np.zeros((1, 1)), np.array([1.0]), np.array([0.0]), 1),
    # Bogacki–Shampine 3 (MATLAB/Simulink "ode3"), docs/method.md §7.
    "bs3": ButcherTableau(
        "bs3",
        np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [0.0, 0.75, 0.0]]),
        np.array([2.0 / 9.0, 1.0 / 3.0, 4.0 / 9.0]),
        np.array([0.0, 0.5, 0.75]),
        3,
    ),
    "rk4": ButcherTableau(
        "rk4",
        np.array([[0, 0, 0, 0], [0.5, 0, 0, 0], [0, 0.5, 0, 0], [0, 0, 1.0, 0]], dtype=float),
        np.array([1.0, 2.0, 2.0, 1.0]) / 6.0,
        np.array([0.0, 0.5, 0.5, 1.0]),
        4,
    ),
}
"""Integrators by name: ``euler``, ``bs3``, ``rk4``."""


def get_integrator(name: str) -> ButcherTableau:
    """Look up an integrator; raises :class:`UnknownNameError` listing the valid ones."""
    try:
        return INTEGRATORS[name]
    except KeyError:
        raise UnknownNameError("integrator", name, INTEGRATORS) from None


def stage_sum(weights: np.ndarray, derivs: list[np.ndarray], count: int) -> np.ndarray:
    """Σ_j weights[j] D_j over the first ``count`` stage derivatives, skipping zero weights.

    The increment of an explicit Runge-Kutta stage (``weights`` a row of ``a``) or of the
    step (``weights`` = ``b``); shared by every Python-side integration loop.
    """
    out: np.ndarray | None = None
    for j in range(count):
        w = weights[j]
        if w == 0.0:
            continue
        term = w * derivs[j]
        out = term if out is None else out + term
    return out if out is not None else np.zeros_like(derivs[0])
