"""The paper's experiments, its Table 2 as printed, and the records of a reproduction.

What :mod:`pinftc.reproduce` runs and :mod:`pinftc.report` writes up both read from
here: the two experiments (docs/method.md section 7), the paper's scenario
(:func:`paper_scenario`), Table 2 and its metric keys (docs/method.md section 8), the run
keys of the tuned and fair gain sets, and the records a reproduction returns.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from pinftc.result import Result
from pinftc.scenario import Scenario
from pinftc.scenario_file import load_scenario_file

if TYPE_CHECKING:
    from pinftc.tuning import Budget  # lazy: the tuning stack is heavy

__all__ = [
    "EXPERIMENTS",
    "FAIR_SUFFIX",
    "PAPER_TABLE2",
    "TABLE2_METRICS",
    "TUNED_KEY",
    "Experiment",
    "FairRecord",
    "ReproduceSummary",
    "RunRecord",
    "paper_scenario",
]


@dataclass(frozen=True)
class Experiment:
    """One of the paper's two simulation experiments (docs/method.md section 7).

    Attributes:
        name: Key on the command line and in ``metrics.json``.
        fault_rate: Fault evolution rate ι [1/s] (S3).
        title: One-line description for the report.
        paper_figures: The paper's figure numbers for (tracking, errors, control).
    """

    name: str
    fault_rate: float
    title: str
    paper_figures: tuple[int, int, int]


EXPERIMENTS: dict[str, Experiment] = {
    "paper": Experiment(
        "paper",
        1.0,
        "the paper's experiment, fault rate ι = 1 1/s (our default; the paper gives none)",
        (3, 4, 5),
    ),
    "fault-rate-x10": Experiment(
        "fault-rate-x10",
        10.0,
        "fault rate increased ten-fold, ι = 10 1/s (Interpretation 6, docs/method.md)",
        (6, 7, 8),
    ),
}
"""The experiments :func:`pinftc.reproduce.reproduce` knows, by name."""

FAIR_SUFFIX = "-fair"
"""Suffix of the run keys of ``gains="fair"`` (``"ref25-fair"``)."""

TUNED_KEY = "aftsmc-tuned"
"""Run key of AFTSMC with the tuned gains (``gains="tuned"``)."""

TABLE2_METRICS: tuple[str, ...] = (
    "convergence_time_e1",
    "convergence_time_e2",
    "steady_state_error_e1",
    "steady_state_error_e2",
    "peak_u1",
    "peak_u2",
)
"""The metrics of the paper's Table 2, as our metric keys (docs/method.md section 8)."""

PAPER_TABLE2: dict[str, dict[str, float]] = {
    "convergence_time_e1": {"aftsmc": 0.143, "ref25": 0.378, "ref27": 0.512},
    "convergence_time_e2": {"aftsmc": 0.814, "ref25": 1.039, "ref27": 1.181},
    "steady_state_error_e1": {"aftsmc": 0.0036, "ref25": 0.0082, "ref27": 0.0080},
    "steady_state_error_e2": {"aftsmc": 0.0375, "ref25": 0.0448, "ref27": 0.0579},
    "peak_u1": {"aftsmc": 982.02, "ref25": 487.35, "ref27": 221.4},
    "peak_u2": {"aftsmc": 79.464, "ref25": 253.14, "ref27": 29.781},
}
"""The paper's Table 2 as printed (docs/method.md section 8), for side-by-side reporting."""


@dataclass
class RunRecord:
    """One simulated run of the reproduction.

    Attributes:
        experiment: Experiment name.
        key: Run key (controller name, or :data:`TUNED_KEY`).
        result: The simulated result.
        files: Paths written for it, relative to the output folder.
    """

    experiment: str
    key: str
    result: Result
    files: list[str] = field(default_factory=list)


@dataclass
class FairRecord:
    """The fair comparison of ``gains="fair"``: the gains' origin, each run against the budget.

    Attributes:
        source: ``"presets"`` (the shipped ``fair()`` gains) or ``"retuned"`` (searched
            in this run, ``DIR/tune/<controller>/``).
        trials: Completed trials per controller.
        seed: The search's seed.
        budget: The budget (:data:`pinftc.tuning.FAIR`).
        commands: Per controller, the ``pinftc tune`` command that regenerates its gains.
        constraints: ``{experiment: {controller: {constraint: value}}}`` (≤ 0: met).
        scores: ``{experiment: {controller: score [s]}}`` (the search's objective).
        recovery: ``{experiment: {controller: recovery time after the fault [s]}}``.
        budget_text: The budget in words, resolved on the first experiment.
    """

    source: str
    trials: int
    seed: int
    budget: Budget
    commands: dict[str, str]
    constraints: dict[str, dict[str, dict[str, float]]] = field(default_factory=dict)
    scores: dict[str, dict[str, float]] = field(default_factory=dict)
    recovery: dict[str, dict[str, float]] = field(default_factory=dict)
    budget_text: str = ""


@dataclass
class ReproduceSummary:
    """What :func:`pinftc.reproduce.reproduce` did.

    Attributes:
        out: The output folder.
        experiments: Experiment names, in run order.
        controllers: Run keys, in run order.
        gains: ``"paper"`` or ``"tuned"``.
        metrics: ``{experiment: {key: {metric: value}}}`` (NaN where undefined).
        runs: Every run, ``runs[experiment][key]``.
        scenarios: The scenario of each experiment.
        figures: Figure paths, relative to ``out``.
        viewer_files: Playback pages, relative to ``out``.
        viewer_note: Why there are no playback pages, or "" when there are.
        files: Every file written, relative to ``out``, sorted.
        fair: The fair comparison (``gains="fair"``), else None.
    """

    out: Path
    experiments: list[str]
    controllers: list[str]
    gains: str
    metrics: dict[str, dict[str, dict[str, float]]]
    runs: dict[str, dict[str, RunRecord]]
    scenarios: dict[str, Scenario]
    figures: list[str]
    viewer_files: list[str]
    viewer_note: str
    files: list[str]
    fair: FairRecord | None = None


def paper_scenario(
    *,
    fault_rate: float = 1.0,
    duration: float = 10.0,
    step: float = 5e-4,
    nominal_scale: float = 0.98,
) -> Scenario:
    """The paper's experiment (docs/method.md section 7), from ``scenarios/paper-two-link.toml``.

    Two-link arm (true masses 10, 1 kg; nominal ×0.98), q(0) = [0.5, 0.5], q̇(0) = 0,
    q_d = [sin 2t, cos 3t], τ_d = [2 sin πt, 4 sin πt], loss of effectiveness κ = 0.3 on both
    joints from T_k = 5 s at rate ι, BS3 with h = 5e-4 s for 10 s.

    Args:
        fault_rate: ι [1/s]; 1 for the paper's first experiment, 10 for Figures 6–8.
        duration: T [s] (shorter for quick tests).
        step: h [s].
        nominal_scale: Nominal-to-true inertia ratio.
    """
    base = load_scenario_file("paper-two-link").scenario
    return dataclasses.replace(
        base,
        nominal=base.robot.scaled(nominal_scale),
        faults=tuple(dataclasses.replace(f, rate=fault_rate) for f in base.faults),
        duration=duration,
        step=step,
        name="paper-two-link"
        if fault_rate == 1.0
        else f"paper-two-link (fault rate {fault_rate:g})",
    )
