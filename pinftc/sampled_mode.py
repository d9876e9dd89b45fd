"""Sampled mode: a digital controller with a zero-order hold (docs/method.md §3).

A :class:`~pinftc.scenario.Scenario` whose ``mode`` is a :class:`SampledMode` runs the
controller every period T_c on measured (optionally noisy) states, with q̈ from a backward
difference, while the plant integrates at the scenario's step.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

from pinftc._validation import is_real

__all__ = ["SampledMode"]


@dataclass(frozen=True)
class SampledMode:
    """A digital controller: period T_c, zero-order hold, q̈ by backward difference (method §3).

    Attributes:
        period: T_c [s]; a whole multiple of the integration step.
        acceleration_filter: Time constant of a first-order low-pass on the backward
            difference [s] (0: unfiltered).
        position_noise: Std of Gaussian noise on measured q [rad].
        velocity_noise: Std of Gaussian noise on measured q̇ [rad/s].
        seed: Seed of the noise generator (runs are reproducible).
    """

    period: float = 1e-3
    acceleration_filter: float = 0.0
    position_noise: float = 0.0
    velocity_noise: float = 0.0
    seed: int = 0

    def problems(self, step: float) -> list[str]:
        """Every invalid field, as messages."""
        out = []
        if not (is_real(self.period) and math.isfinite(self.period) and self.period > 0):
            out.append(f"mode.period must be > 0 [s], got {self.period!r}")
        elif step > 0 and abs(self.period / step - round(self.period / step)) > 1e-9:
            out.append(
                f"mode.period must be a whole multiple of the step {step:g} s, got {self.period:g}"
            )
        for name in ("acceleration_filter", "position_noise", "velocity_noise"):
            value = getattr(self, name)
            if not (is_real(value) and math.isfinite(value) and value >= 0):
                out.append(f"mode.{name} must be >= 0, got {value!r}")
        if not (
            isinstance(self.seed, numbers.Integral)
            and not isinstance(self.seed, bool)
            and self.seed >= 0
        ):
            out.append(f"mode.seed must be an integer >= 0, got {self.seed!r}")
        return out
