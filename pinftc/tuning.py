"""Fair gain tuning: a seeded, resumable Optuna search of one controller's gains under a budget.

:func:`tune` searches the gains a controller's gains class declares in its
``search_space`` (log-uniform ranges, :class:`pinftc.controllers.SearchRange`) on one
scenario or a small set of them, so the gains must hold over several faults. Everything
not searched keeps the starting gain set's values (the scenario file's entry for the
controller, else the class's default: the paper's gains for AFTSMC).

The procedure, stated once (the report and the shipped ``fair()`` presets cite it):

* **Budget** (:class:`Budget`), a trial is *feasible* when, in every scenario, the run
  completes and (1) every peak commanded |τ_i| is at most the effort limit of joint i (the
  URDF's, unless given); (2) the chattering index (the commanded torque's total variation
  per second, docs/method.md) is at most a cap, by default 2 × that of the starting gains
  on the same scenario; (3) the run's outcome is *recovered* by the campaigns' rule
  (:meth:`pinftc.Result.outcome`, :mod:`pinftc.outcome`) with ``Criteria(band, hold)``,
  band the convergence band ``band_e1`` of the scenario's metrics and hold its metrics
  window: max_i |e1_i| ≤ band at every sample of the last ``hold`` seconds (a scenario
  without a fault is judged on that final window too; :func:`recovery_time` gives the
  time the error takes to return after the fault); (4) e1 converged into that band
  before the fault.
* **Objective** (lower is better): the geometric mean over the scenarios of
  ``t_c · max(ē, 1e-4 rad) / 1e-4 rad`` [s], with t_c the convergence time of e1 (floored
  at one integration step) and ē the largest |e1| from the fault onset to the end
  (``post_fault_peak_e1``). The 1e-4 rad floor is one count of a 16-bit joint encoder
  (2π / 2^16 = 9.6e-5 rad): below it an error is not measurable, so a run that tracks
  within it is only rewarded for converging faster.
* **Sampler**: Optuna's TPE with the constraints set on each trial
  (``Trial.set_constraint``; constrained TPE: feasible trials rank by the objective,
  infeasible ones by their total violation). Chosen over CMA-ES because
  Optuna's CMA-ES takes no constraints (an infeasible run could only be a penalty, which
  distorts its covariance), needs far more than 100 evaluations in 5–7 dimensions to adapt,
  and TPE works on log-scale ranges directly. The starting gains are enqueued as trial 0
  when they lie in the search space, so the result is never worse than them.
* **Reproducibility**: trials are asked in batches of ``batch`` (default 2), each from a
  TPE sampler seeded with (``seed``, trial number), and told in order; the sequence of
  trials is therefore a function of the seed and the stored history only, the same for
  any executor (:mod:`pinftc.campaign.executors`: in this process, local worker
  processes or a Dask cluster; results come back in completion order and are told in
  trial order).
* **Storage**: the study lives in ``DIR/study.db`` (Optuna's SQLite RDB storage). Every
  completed trial is committed when it is told; a search killed at any point resumes
  when rerun with the same arguments: trials left running by the dead process are
  evaluated again with their stored parameters (a batch cut short is completed first),
  and the count continues; the resumed study is the uninterrupted one, except when the
  kill fell while a trial's parameters were being stored (its missing ones are then
  drawn again, from the same seeded sampler).

Output folder: ``best.toml`` (a ``[controllers.<name>]`` snippet for scenario files,
docs/scenario-format.md, marked infeasible when no trial met the budget), ``pareto.png``
(convergence time vs chattering vs peak torque), ``trials.csv``, ``summary.json`` and
``study.db``. ``DIR`` must be new, empty, or the folder of an earlier search (its
``study.db`` marked with :data:`STUDY_APPLICATION_ID`): pinftc never writes into a file it
did not create, and checks the budget before it creates ``study.db``.
"""

from __future__ import annotations

import contextlib
import csv
import fcntl
import functools
import hashlib
import io
import json
import math
import os
import sqlite3
import sys
import warnings
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from pinftc._toml import toml_comment, toml_key, toml_string
from pinftc.controllers import AFTSMCGains, Gains
from pinftc.controllers.registry import controller_class
from pinftc.errors import GainError, OutputError, ParameterError, PinftcWarning
from pinftc.outcome import Criteria
from pinftc.result import atomic_write_text
from pinftc.scenario import Scenario
from pinftc.scenario_file import ScenarioFile, load_scenario_file
from pinftc.simulator import simulate

if TYPE_CHECKING:
    from pinftc.campaign.executors import Executor

__all__ = [
    "CONSTRAINTS",
    "DEFAULT_BATCH",
    "DEFAULT_TRIALS",
    "E1_FLOOR",
    "FAIR",
    "STUDY_APPLICATION_ID",
    "Budget",
    "FairProcedure",
    "ResolvedBudget",
    "TuneResult",
    "campaign_scenarios",
    "evaluate_gains",
    "gains_snippet",
    "is_campaign",
    "outcome_row",
    "pareto_mask",
    "pareto_points",
    "recovery_time",
    "resolve_budget",
    "trial_terms",
    "tune",
]

E1_FLOOR = 1e-4
"""Position errors below this are not told apart [rad]: one count of a 16-bit encoder."""

DEFAULT_TRIALS = 100
"""Trials of a search when not given."""

DEFAULT_BATCH = 2
"""Trials asked of the sampler before any of them is told (fixes the sequence)."""

CONSTRAINTS: tuple[str, ...] = ("effort", "chattering", "recovered", "converged")
"""The budget's constraints, in the order given to the sampler (feasible: all ≤ 0)."""

_VIOLATION = 1e3  # constraint value of a run that did not complete
_FAILED_OBJECTIVE = 50.0  # ln-objective of such a run (worse than any completed run)
_STUDY = "pinftc-tune"
_OPTUNA_HINT = (
    "pinftc tune needs Optuna: python -m pip install 'pinftc[tune]' (or: pip install optuna)"
)


def _optuna() -> Any:
    try:
        import optuna
    except ModuleNotFoundError as exc:
        if exc.name != "optuna":
            raise
        raise ParameterError("tuning backend", "optuna", _OPTUNA_HINT) from None
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    return optuna


# --------------------------------------------------------------------------- budget
@dataclass(frozen=True)
class Budget:
    """The constraints a tuned gain set must meet (module docstring, "Budget").

    Attributes:
        effort: Peak |τ_i| allowed per joint [N m]; None: the URDF effort limits of each
            scenario's arm.
        chattering: Chattering-index cap [N m/s], the same in every scenario; None:
            ``chattering_factor`` × that of the starting gains on each scenario.
        chattering_factor: See ``chattering``.
        band: Recovery band on max_i |e1_i| [rad]; None: each scenario's ``band_e1``.
    """

    effort: tuple[float, ...] | None = None
    chattering: float | None = None
    chattering_factor: float = 2.0
    band: float | None = None

    def __post_init__(self) -> None:
        if self.effort is not None:
            values = tuple(self.effort) if not isinstance(self.effort, (int, float)) else ()
            if not values or not all(_positive(x) for x in values):
                raise ParameterError("budget effort", self.effort, "positive finite N m, per joint")
            object.__setattr__(self, "effort", tuple(float(x) for x in values))
        for name in ("chattering", "chattering_factor", "band"):
            value = getattr(self, name)
            if value is not None and not _positive(value):
                raise ParameterError(f"budget {name}", value, "a finite number > 0")

    @classmethod
    def parse(cls, items: Sequence[str]) -> Budget:
        """A budget from ``KEY=VALUE`` items (the ``--budget`` option).

        Keys: ``effort`` (``urdf`` or ``1500,500`` N m), ``chattering`` (a cap in N m/s, or
        ``2x`` for a factor of the starting gains'), ``band`` (rad).

        Raises:
            ParameterError: an unknown key or a bad value (named).
        """
        kwargs: dict[str, Any] = {}
        for item in items:
            key, sep, value = item.partition("=")
            key, value = key.strip(), value.strip()
            try:
                if not sep:
                    raise ValueError
                if key == "effort":
                    if value != "urdf":
                        kwargs["effort"] = tuple(float(x) for x in value.split(","))
                elif key == "chattering":
                    if value.endswith("x"):
                        kwargs["chattering_factor"] = float(value[:-1])
                    else:
                        kwargs["chattering"] = float(value)
                elif key == "band":
                    kwargs["band"] = float(value)
                else:
                    raise ParameterError(
                        "--budget", item, "KEY=VALUE with KEY one of effort, chattering, band"
                    )
            except ValueError:
                raise ParameterError(
                    "--budget",
                    item,
                    "effort=urdf|N,N,..  chattering=CAP|FACTORx  band=RAD (numbers)",
                ) from None
        return cls(**kwargs)


@dataclass(frozen=True)
class ResolvedBudget:
    """A :class:`Budget` made concrete for a set of scenarios (one entry per scenario).

    Attributes:
        effort: Per scenario, the peak |τ_i| allowed per joint [N m].
        chattering: Per scenario, the chattering-index cap [N m/s].
        band: Per scenario, the recovery band [rad].
        window: Per scenario, the final window the error must stay in the band [s].
    """

    effort: tuple[tuple[float, ...], ...]
    chattering: tuple[float, ...]
    band: tuple[float, ...]
    window: tuple[float, ...]

    def describe(self) -> str:
        """One line for reports and ``best.toml``."""

        def join(values: Sequence[float]) -> str:
            unique = sorted(set(values))
            return ", ".join(f"{x:.4g}" for x in unique)

        efforts = sorted({", ".join(f"{x:g}" for x in e) for e in self.effort})
        return (
            f"peak |tau_i| <= ({'; '.join(efforts)}) N m; chattering index <= "
            f"{join(self.chattering)} N m/s; recovered: max_i |e1_i| <= {join(self.band)} rad "
            f"over the last {join(self.window)} s of the run; e1 converged before the fault"
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON form."""
        return {
            "effort": [list(e) for e in self.effort],
            "chattering": list(self.chattering),
            "band": list(self.band),
            "window": list(self.window),
        }


def _positive(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) and x > 0


def _resolve_budget(
    budget: Budget, scenarios: Sequence[Scenario], baseline: Sequence[Mapping[str, Any]]
) -> ResolvedBudget:
    efforts: list[tuple[float, ...]] = []
    for sc in scenarios:
        if budget.effort is not None:
            if len(budget.effort) not in (1, sc.robot.nv):
                raise ParameterError(
                    "budget effort", budget.effort, f"1 or {sc.robot.nv} values (the arm's joints)"
                )
            efforts.append(tuple(np.broadcast_to(budget.effort, sc.robot.nv).tolist()))
            continue
        limits = np.asarray(sc.robot.effort_limit, dtype=float)
        if not np.all(np.isfinite(limits) & (limits > 0)):
            raise ParameterError(
                "budget effort",
                limits.tolist(),
                f"finite URDF effort limits on {sc.robot.name}; give --budget effort=N,N,...",
            )
        efforts.append(tuple(limits.tolist()))
    caps: list[float] = []
    for sc, row in zip(scenarios, baseline, strict=True):
        if budget.chattering is not None:
            caps.append(float(budget.chattering))
            continue
        base = float(row.get("chattering_index", math.nan))
        if row.get("status") != "completed" or not math.isfinite(base) or base <= 0:
            raise ParameterError(
                "budget chattering",
                None,
                f"a cap (--budget chattering=N): the starting gains on {sc.name!r} give no "
                f"usable chattering index ({row.get('status')})",
            )
        caps.append(budget.chattering_factor * base)
    bands = [budget.band if budget.band is not None else sc.metrics.band_e1 for sc in scenarios]
    return ResolvedBudget(
        effort=tuple(efforts),
        chattering=tuple(caps),
        band=tuple(float(b) for b in bands),
        window=tuple(float(sc.metrics.window) for sc in scenarios),
    )


def resolve_budget(
    budget: Budget,
    scenarios: Sequence[Scenario],
    baseline: Sequence[Mapping[str, Any]] | None = None,
) -> ResolvedBudget:
    """``budget`` made concrete for ``scenarios``.

    Args:
        budget: The budget.
        scenarios: The scenarios (effort limits from their arms, bands from their metrics).
        baseline: The starting gains' :func:`evaluate_gains` rows; needed only when
            ``budget.chattering`` is None (the cap is then a factor of theirs).

    Raises:
        ParameterError: no effort limits, or no chattering cap can be derived.
    """
    rows = list(baseline) if baseline is not None else [{} for _ in scenarios]
    return _resolve_budget(budget, scenarios, rows)


@dataclass(frozen=True)
class FairProcedure:
    """The search behind every controller's ``fair()`` gains and ``pinftc reproduce --gains fair``.

    Attributes:
        scenario: The shipped scenario searched on (the paper's experiment, ι = 1 1/s).
        controllers: The controllers tuned.
        trials: Completed trials per controller.
        seed: The seed.
        budget: The one budget every controller is tuned under: the URDF effort limits
            (1500, 500 N m) and a chattering index ≤ 2000 N m/s, about 2 × that of the
            proposed controller with the paper's gains on this scenario (1001 N m/s).
    """

    scenario: str = "paper-two-link"
    controllers: tuple[str, ...] = ("aftsmc", "ref25", "ref27", "ctc", "smc")
    trials: int = DEFAULT_TRIALS
    seed: int = 0
    budget: Budget = Budget(chattering=2000.0)

    def command(self, controller: str, out: str = "DIR") -> str:
        """The ``pinftc tune`` command line that regenerates ``controller``'s fair gains."""
        parts = [
            "pinftc tune",
            self.scenario,
            f"--controller {controller}",
            f"--trials {self.trials}",
            f"--seed {self.seed}",
        ]
        if self.budget.effort is not None:
            parts.append("--budget effort=" + ",".join(f"{x:g}" for x in self.budget.effort))
        if self.budget.chattering is not None:
            parts.append(f"--budget chattering={self.budget.chattering:g}")
        else:
            parts.append(f"--budget chattering={self.budget.chattering_factor:g}x")
        if self.budget.band is not None:
            parts.append(f"--budget band={self.budget.band:g}")
        return " ".join([*parts, f"--out {out}"])


FAIR = FairProcedure()
"""The fair-comparison procedure (see :class:`FairProcedure`)."""


# --------------------------------------------------------------------------- evaluation
def recovery_time(t: np.ndarray, e1: np.ndarray, onset: float, band: float) -> float:
    """Time from ``onset`` until max_i |e1_i| enters ``band`` for good [s].

    Args:
        t: Sample times [s], shape (N,).
        e1: Position errors [rad], shape (N, n).
        onset: First fault onset [s].
        band: Band on max_i |e1_i| [rad].

    Returns:
        0 if the error never leaves the band after ``onset``; NaN if it is outside the band
        at the last sample (or no sample lies after ``onset``).
    """
    after = t >= onset
    if not np.any(after):
        return math.nan
    err = np.max(np.abs(np.asarray(e1)[after]), axis=1)
    outside = np.flatnonzero(err > band)
    if outside.size == 0:
        return 0.0
    last = int(outside[-1])
    if last + 1 >= err.size:
        return math.nan
    return float(t[after][last + 1] - onset)


def evaluate_gains(
    scenarios: Sequence[Scenario],
    controller: str,
    gains: Mapping[str, Any],
    plants: Sequence[Any] | None = None,
) -> list[dict[str, Any]]:
    """Simulate one gain set on every scenario; the metrics a trial is judged on.

    A module-level function of picklable arguments, so any executor (local processes, a
    Dask cluster) can run trials.

    Args:
        scenarios: The scenarios.
        controller: A registered controller name.
        gains: A complete gain set (every field of the controller's gains class).
        plants: The plant of each scenario (:class:`~pinftc.plants.PlantChoice`, as
            ``simulate``'s ``plant``); None: pinftc's own for all.

    Returns:
        Per scenario: ``status`` (``"completed"``, ``"diverged"`` or ``"invalid gains: ..."``),
        every metric of :meth:`pinftc.Result.metrics`, ``outcome`` and ``final_error``
        [rad] (:meth:`pinftc.Result.outcome` with the scenario's ``band_e1`` and metrics
        window), ``recovery_time`` [s] (NaN without a fault), ``fault_onset``, ``step`` and
        ``duration`` [s].
    """
    rows: list[dict[str, Any]] = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PinftcWarning)  # e.g. the paper's own λ = 0.9
        for i, scenario in enumerate(scenarios):
            plant = "pinocchio" if plants is None else plants[i]
            try:
                result = simulate(
                    scenario, controller, gains=dict(gains), raise_on_divergence=False, plant=plant
                )
            except GainError as exc:
                rows.append({"status": f"invalid gains: {exc}"})
                continue
            rows.append(outcome_row(result, scenario))
    return rows


def outcome_row(result: Any, scenario: Scenario) -> dict[str, Any]:
    """One :func:`evaluate_gains` row from a simulated result (for runs made elsewhere)."""
    values = dict(result.metrics().values)
    onset = float(result.fault_onset)
    band = float(scenario.metrics.band_e1)
    faulted = math.isfinite(onset) and onset < float(result.t[-1])
    # the campaign's rule (pinftc.outcome), judged over the scenario's metrics window
    outcome = result.outcome(Criteria(band=band, hold=float(scenario.metrics.window)))
    return {
        "status": result.status,
        **values,
        "outcome": outcome.kind,
        "final_error": outcome.final_error,
        "recovery_time": recovery_time(result.t, result.e1, onset, band) if faulted else math.nan,
        "fault_onset": onset if faulted else math.nan,
        "step": float(scenario.step),
        "duration": float(result.t[-1]),
    }


def trial_terms(
    rows: Sequence[Mapping[str, Any]], budget: ResolvedBudget
) -> tuple[float, dict[str, float]]:
    """The objective (natural log of the score) and the constraint values of one trial.

    Args:
        rows: :func:`evaluate_gains` output, one row per scenario.
        budget: The resolved budget (same scenario order).

    Returns:
        (ln score, {constraint: value}) with the constraints of :data:`CONSTRAINTS`
        (feasible when every value is ≤ 0): effort max_s max_i peak_i / limit_i − 1,
        chattering max_s chattering_s / cap_s − 1, recovered max_s ē_s / band_s − 1 with ē
        the outcome's ``final_error`` (max_i |e1_i| over the last window; ≤ 0 exactly when
        :func:`pinftc.outcome.judge` says recovered under that band), converged the
        number of scenarios whose e1 never converged before the fault. A run that
        stopped early or whose outcome is diverged (also by the speed bound of (S28))
        violates every constraint.
    """
    cons = dict.fromkeys(CONSTRAINTS, -math.inf)
    cons["converged"] = 0.0
    logs: list[float] = []
    for s, row in enumerate(rows):
        # the simulator's stop, or the outcome's speed bound (S28): a diverged run
        diverged = row.get("status") != "completed" or row.get("outcome") == "diverged"
        if diverged or math.isnan(row["chattering_index"]):
            return _FAILED_OBJECTIVE, dict.fromkeys(CONSTRAINTS, _VIOLATION)
        limits = budget.effort[s]
        peaks = [row[f"peak_u{i}"] for i in range(1, len(limits) + 1)]
        cons["effort"] = max(
            cons["effort"], max(p / lim for p, lim in zip(peaks, limits, strict=True)) - 1
        )
        cons["chattering"] = max(
            cons["chattering"], row["chattering_index"] / budget.chattering[s] - 1
        )
        # Result.outcome's rule: recovered iff final_error <= band (pinftc.outcome)
        cons["recovered"] = max(cons["recovered"], row["final_error"] / budget.band[s] - 1)
        tc = row["convergence_time_e1"]
        if not math.isfinite(tc):
            cons["converged"] += 1.0
            onset = row["fault_onset"]
            tc = onset if math.isfinite(onset) else row["duration"]
        peak_after = row["post_fault_peak_e1"]
        factor = max(peak_after, E1_FLOOR) / E1_FLOOR if math.isfinite(peak_after) else 1.0
        logs.append(math.log(max(tc, row["step"])) + math.log(factor))
    cons = {k: (v if math.isfinite(v) else _VIOLATION) for k, v in cons.items()}
    return float(np.mean(logs)), cons


def pareto_mask(points: np.ndarray) -> np.ndarray:
    """Which rows of ``points`` (shape (N, d), all minimised) no other row dominates.

    A row dominates another when it is ≤ in every column and < in at least one.
    """
    pts = np.asarray(points, dtype=float)
    keep = np.ones(len(pts), dtype=bool)
    for i, p in enumerate(pts):
        dominated = np.all(pts <= p, axis=1) & np.any(pts < p, axis=1)
        keep[i] = not np.any(dominated)
    return keep


# --------------------------------------------------------------------------- results
@dataclass
class TuneResult:
    """What :func:`tune` found.

    Attributes:
        controller: The controller's registry name.
        gains: The best trial's complete gain set.
        feasible: Whether that trial meets the budget (False: no trial did; it is then
            the trial with the smallest total violation).
        trial: The best trial's number.
        score: Its score [s] (module docstring, "Objective").
        constraints: Its constraint values (:data:`CONSTRAINTS`).
        metrics: Its :func:`evaluate_gains` rows, one per scenario.
        trials: Completed trials in the study.
        n_feasible: How many of them meet the budget.
        budget: The resolved budget.
        seed: The seed.
        scenarios: Scenario names, in order.
        baseline: The starting gains' rows (what the default chattering cap is taken from).
        out: The output folder, or None.
        files: Files written in ``out`` (relative names).
        command: A ``pinftc tune`` command line that reruns this search, when known.
    """

    controller: str
    gains: Gains
    feasible: bool
    trial: int
    score: float
    constraints: dict[str, float]
    metrics: list[dict[str, Any]]
    trials: int
    n_feasible: int
    budget: ResolvedBudget
    seed: int
    scenarios: list[str]
    baseline: list[dict[str, Any]]
    out: Path | None = None
    files: list[str] = field(default_factory=list)
    command: str = ""

    def to_dict(self) -> dict[str, Any]:
        """JSON form (NaN as null), as written to ``summary.json``."""
        return _clean(
            {
                "controller": self.controller,
                "gains": self.gains.to_dict(),
                "feasible": self.feasible,
                "trial": self.trial,
                "score": self.score,
                "constraints": self.constraints,
                "metrics": self.metrics,
                "trials": self.trials,
                "n_feasible": self.n_feasible,
                "budget": self.budget.to_dict(),
                "budget_text": self.budget.describe(),
                "seed": self.seed,
                "scenarios": self.scenarios,
                "baseline": self.baseline,
                "command": self.command,
            }
        )


def _clean(x: Any) -> Any:
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    return x


def _preset_base(controller: str) -> tuple[str, Gains]:
    """The preset a ``best.toml`` snippet starts from, and its gains."""
    gains_type = controller_class(controller).gains_type
    if gains_type is AFTSMCGains:
        return "paper", AFTSMCGains.paper()
    factory = getattr(gains_type, "default", None)
    return "default", factory() if callable(factory) else gains_type()


def _toml_value(value: Any) -> str:
    if isinstance(value, str):  # e.g. AFTSMC's anti_windup
        return toml_string(value)
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return repr(float(value))


def gains_snippet(controller: str, gains: Gains, comments: Sequence[str] = ()) -> str:
    """A ``[controllers.<name>]`` table for scenario files (docs/scenario-format.md).

    The preset is ``paper`` (AFTSMC) or ``default``; ``gains`` lists every value that
    differs from it, written exactly (``repr``), so the file loads back the same gains.
    Every name and string is escaped (:mod:`pinftc._toml`) and each comment is one
    ``#`` line whatever it holds: the snippet has exactly this one table.
    """
    preset, base = _preset_base(controller)
    ref = base.to_dict()
    searched = set(type(gains).search_space)
    items = [
        f"{toml_key(k)} = {_toml_value(v)}"
        for k, v in gains.to_dict().items()
        if k in searched or v != ref.get(k)
    ]
    lines = [toml_comment(c) for c in comments]
    lines += [f"[controllers.{toml_key(controller)}]", f"preset = {toml_string(preset)}"]
    lines.append("gains = { " + ", ".join(items) + " }")
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- inputs
ScenarioInput = Scenario | ScenarioFile | str | os.PathLike[str]


def _load(item: ScenarioInput) -> tuple[Scenario, ScenarioFile | None]:
    if isinstance(item, Scenario):
        return item, None
    sf = item if isinstance(item, ScenarioFile) else load_scenario_file(item)
    return sf.scenario, sf


def is_campaign(item: Any) -> bool:
    """Whether ``item`` names a campaign file rather than a scenario file.

    A shipped campaign's name, or a TOML file with a top-level ``base`` or ``axes`` (keys
    no scenario file has).
    """
    if not isinstance(item, (str, os.PathLike)):
        return False
    from pinftc.campaign.spec import shipped_campaigns

    if os.fspath(item) in shipped_campaigns():
        return True
    path = Path(item).expanduser()
    if not path.is_file():
        return False
    if sys.version_info >= (3, 11):
        import tomllib
    else:  # pragma: no cover - exercised on Python 3.10 only
        import tomli as tomllib

    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError, RecursionError):
        return False  # the scenario loader reports what is wrong with it
    return "base" in data or "axes" in data


def campaign_scenarios(campaign: Any, controller: str) -> tuple[list[Scenario], Gains | None]:
    """The scenarios a campaign file resolves to, for tuning ``controller`` over them.

    Each resolved run's scenario (:func:`pinftc.campaign.runs.resolve_runs`) for
    ``controller``, in the campaign's order, each once; when the campaign does not list
    ``controller``, every distinct scenario of its runs.

    Args:
        campaign: A campaign file (path or shipped name) or a parsed
            :class:`~pinftc.campaign.CampaignSpec`.
        controller: The controller being tuned.

    Returns:
        (scenarios, the gains of the campaign's first run of ``controller`` or None).

    Raises:
        ScenarioError: the campaign file is invalid (every problem listed).
    """
    scenarios, _, gains = _campaign_runs(campaign, controller)
    return scenarios, gains


def _campaign_runs(campaign: Any, controller: str) -> tuple[list[Scenario], list[Any], Any]:
    """:func:`campaign_scenarios` with the plant of each scenario (a run's ``plant``)."""
    from pinftc.campaign.runs import RobotCache, canonical_json, resolve_runs
    from pinftc.campaign.spec import CampaignSpec, load_campaign_spec
    from pinftc.controllers import make_controller
    from pinftc.plants import PlantChoice
    from pinftc.scenario_dict import scenario_from_dict

    spec = campaign if isinstance(campaign, CampaignSpec) else load_campaign_spec(campaign)
    cache = RobotCache()
    runs = resolve_runs(spec, load=cache)
    own = [r for r in runs if r.controller == controller]
    documents: dict[str, Mapping[str, Any]] = {}
    for run in own or runs:  # the plant is in the document: one entry per scenario and plant
        documents.setdefault(canonical_json(run.scenario), run.scenario)
    scenarios = [scenario_from_dict(d, load=cache) for d in documents.values()]
    plants = [PlantChoice.from_dict(d.get("plant")) for d in documents.values()]
    gains = None
    if own:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", PinftcWarning)  # a preset's own range notes
            gains = make_controller(controller, scenarios[0].nominal, dict(own[0].gains)).gains
    return scenarios, plants, gains


def _start_gains(controller: str, file: ScenarioFile | None) -> Gains:
    """The scenario file's gains for ``controller``, else the class default (AFTSMC: paper)."""
    if file is not None:
        return file.controller(controller).gains
    return _preset_base(controller)[1]


def _digest(scenarios: Sequence[Scenario], plants: Sequence[Any] | None = None) -> list[str]:
    """Per scenario, a hash of it and of its plant (only another plant than pinftc's own)."""
    out = []
    for i, sc in enumerate(scenarios):
        doc = sc.to_dict()
        plant = None if plants is None else plants[i]
        if plant is not None and not plant.is_default:
            doc["plant"] = plant.to_dict()
        out.append(hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()[:16])
    return out


# --------------------------------------------------------------------------- the search
def _seed_for(seed: int, number: int) -> int:
    return int(np.random.SeedSequence([seed, number]).generate_state(1)[0])


def _sampler(optuna_mod: Any, seed: int, number: int) -> Any:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna_mod.exceptions.ExperimentalWarning)
        return optuna_mod.samplers.TPESampler(
            seed=_seed_for(seed, number),
            multivariate=True,
        )


STUDY_APPLICATION_ID = 0x50494E54
"""``PRAGMA application_id`` of every ``study.db`` pinftc tune makes (ASCII ``PINT``)."""


def _study_exists(out: Path) -> bool:
    """Whether ``out`` holds a study of pinftc tune; refuse what pinftc did not write.

    Checked before anything is written and without opening a database for writing: a
    ``study.db`` that does not carry :data:`STUDY_APPLICATION_ID` (another program's, an
    empty file, a study of a pinftc from before studies were marked) and a non-empty folder
    without a study (someone's ``summary.json``...) are refused.

    Raises:
        OutputError: ``out`` is a file, holds a foreign ``study.db``, or is not empty and
            holds no study.
    """
    from pinftc import _owned_db

    if not out.exists() and not out.is_symlink():
        return False
    if not out.is_dir():
        raise OutputError(f"output path {out} exists and is not a folder")
    study = out / "study.db"
    if study.exists() or study.is_symlink():
        try:
            mark = _owned_db.application_id(study) if study.is_file() else None
        except OSError as exc:
            raise OutputError(f"cannot read {study}: {exc.strerror or exc}") from None
        if mark != STUDY_APPLICATION_ID:
            raise OutputError(
                f"{study} is not a study pinftc tune wrote (it has no pinftc mark); pinftc "
                "does not write into it: choose another --out (a study made by a pinftc "
                "older than the mark cannot be resumed either)"
            )
        return True
    # (a kill while the study was being made leaves its temporary sibling)
    if any(not p.name.startswith(".study.db.new-") for p in out.iterdir()):
        raise OutputError(
            f"output folder {out} is not empty and holds no pinftc study (study.db); pinftc "
            "tune writes only into a new or empty folder or one of its own: choose another --out"
        )
    return False


def _make_study_file(out: Path) -> None:
    """Create ``out/study.db``, marked as pinftc's, unless it exists (then check it)."""
    from pinftc import _owned_db

    try:
        out.mkdir(parents=True, exist_ok=True)
        made = _owned_db.create(out / "study.db", STUDY_APPLICATION_ID)
    except (OSError, sqlite3.Error) as exc:
        reason = getattr(exc, "strerror", None) or exc
        raise OutputError(f"cannot use output folder {out}: {reason}") from None
    if not made:  # another search made it meanwhile
        _study_exists(out)


def _storage_errors() -> tuple[type[Exception], ...]:
    """What Optuna's SQLite storage raises when the file is bad or cannot be written."""
    import optuna

    errors: tuple[type[Exception], ...] = (sqlite3.Error, optuna.exceptions.StorageInternalError)
    try:
        import sqlalchemy.exc
    except ImportError:  # pragma: no cover - Optuna's RDB storage needs it
        return errors
    return (*errors, sqlalchemy.exc.SQLAlchemyError)


def _first_cause(exc: BaseException) -> str:
    """The innermost message of an error chain (SQLite's, under Optuna's and SQLAlchemy's)."""
    while exc.__cause__ is not None or getattr(exc, "orig", None) is not None:
        inner = getattr(exc, "orig", None) or exc.__cause__
        if not isinstance(inner, BaseException):
            break
        exc = inner
    lines = str(exc).splitlines()
    return lines[0] if lines else type(exc).__name__


@contextlib.contextmanager
def _study_errors(path: Path | None) -> Iterator[None]:
    """Storage errors (a corrupt or crafted ``study.db``, a full disk) as one OutputError."""
    try:
        yield
    except Exception as exc:
        if path is None or not isinstance(exc, _storage_errors()):
            raise
        raise OutputError(
            f"{path} is not a readable pinftc study, or cannot be written ({_first_cause(exc)})"
            "; the trials already stored in it are kept: fix it or free space, then rerun the "
            "same command to resume"
        ) from None


def _check_study(study: Any, path: Path | None, space: Mapping[str, Any], n_scenarios: int) -> None:
    """Refuse a stored study whose contents are not what :func:`tune` writes.

    A marked ``study.db`` may still have been edited: every field the search and the
    outputs read (direction, config, baseline, each trial's value, parameters, constraints
    and metrics) is checked, so a bad one is an OutputError naming the trial, not a
    ``KeyError`` or ``TypeError`` later.
    """
    import optuna

    where = f"{path}" if path is not None else "the study"

    def bad(what: str, value: Any) -> OutputError:
        return OutputError(
            f"{where}: {what} is not what pinftc tune stores, got {str(value)[:80]!r}"
        )

    def number(x: Any) -> bool:
        return isinstance(x, (int, float)) and not isinstance(x, bool)

    def rows_ok(rows: Any) -> bool:
        return (
            isinstance(rows, list)
            and len(rows) == n_scenarios
            and all(
                isinstance(r, dict)
                and all(
                    isinstance(v, str) if k in ("status", "outcome") else v is None or number(v)
                    for k, v in r.items()
                )
                and isinstance(r.get("status"), str)
                for r in rows
            )
        )

    if len(study.directions) != 1 or study.direction != optuna.study.StudyDirection.MINIMIZE:
        raise bad("the study's direction", study.directions)
    attrs = study.user_attrs
    if "config" in attrs and not isinstance(attrs["config"], dict):
        raise bad("the stored config", attrs["config"])
    if "config" in attrs and not rows_ok(attrs.get("baseline")):
        raise bad("the stored baseline", attrs.get("baseline"))
    state = optuna.trial.TrialState
    for t in study.get_trials(deepcopy=False):
        name = f"trial {t.number}"
        params = t.params
        if not set(params) <= set(space) or not all(
            number(v) and space[k].low <= v <= space[k].high for k, v in params.items()
        ):
            raise bad(f"{name}'s parameters", params)
        if t.state != state.COMPLETE:
            continue
        if set(params) != set(space):
            raise bad(f"{name}'s parameters", params)
        if not number(t.value) or not math.isfinite(t.value):
            raise bad(f"{name}'s value", t.value)
        try:
            cons = t.constraints
        except Exception:  # noqa: BLE001 - whatever a crafted system attribute makes
            cons = None
        if (
            not isinstance(cons, dict)
            or set(cons) != set(CONSTRAINTS)
            or not all(number(v) and not math.isnan(v) for v in cons.values())
        ):
            raise bad(f"{name}'s constraints", cons)
        if not rows_ok(t.user_attrs.get("metrics")):
            raise bad(f"{name}'s metrics", t.user_attrs.get("metrics"))


def _open_study(optuna: Any, path: Path | None, space: Mapping[str, Any], n_scenarios: int) -> Any:
    """The study in ``path`` (None: in memory), created or loaded, its contents checked.

    Raises:
        OutputError: ``path`` is not a study pinftc tune writes: any error while Optuna
            opens or decodes it (a crafted file makes ``AssertionError``, ``ValueError``,
            SQL errors...) names the file.
    """
    if path is None:
        storage: Any = optuna.storages.InMemoryStorage()
        return optuna.create_study(
            storage=storage, study_name=_STUDY, direction="minimize", load_if_exists=True
        )
    try:
        # a reader (optuna-dashboard, a test) may hold the file briefly: wait, not fail
        storage = optuna.storages.RDBStorage(
            f"sqlite:///{path.resolve()}", engine_kwargs={"connect_args": {"timeout": 60}}
        )
        study = optuna.create_study(
            storage=storage, study_name=_STUDY, direction="minimize", load_if_exists=True
        )
        _check_study(study, path, space, n_scenarios)
    except OutputError:
        raise
    except Exception as exc:  # only stored data is read here: the file is what is wrong
        reason = str(getattr(exc, "orig", None) or exc).splitlines()
        raise OutputError(
            f"{path} is not a readable pinftc study ({type(exc).__name__}: "
            f"{reason[0][:200] if reason else 'no message'})"
        ) from None
    return study


@contextlib.contextmanager
def _locked(out: Path) -> Iterator[None]:
    """Hold a lock on ``DIR/study.db`` so two searches never share a study.

    ``flock`` is released on any exit, ``kill -9`` included, and is independent of the
    POSIX record locks SQLite itself takes on the file. The file exists already: made
    marked by :func:`_make_study_file`, or checked to be pinftc's by :func:`_study_exists`.
    """
    try:
        fh = open(out / "study.db", "ab")  # noqa: SIM115 - held for the whole search
    except OSError as exc:
        raise OutputError(f"cannot use output folder {out}: {exc.strerror or exc}") from None
    try:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise OutputError(f"another pinftc tune is using {out}") from None
        yield
    finally:
        fh.close()


def tune(
    scenarios: ScenarioInput | Sequence[ScenarioInput],
    controller: str,
    *,
    trials: int = DEFAULT_TRIALS,
    budget: Budget | None = None,
    seed: int = 0,
    out: str | os.PathLike[str] | None = None,
    workers: int = 1,
    dask: str | None = None,
    executor: Executor | None = None,
    batch: int = DEFAULT_BATCH,
    start: Gains | None = None,
    figure: bool = True,
    command: str = "",
    progress: Callable[[str], None] | None = None,
    plant: str | None = None,
) -> TuneResult:
    """Search a controller's gains under a budget (the procedure of the module docstring).

    Args:
        scenarios: A scenario, a scenario file (path or shipped name), a campaign file
            (path or shipped name: every scenario of its runs for ``controller``,
            :func:`campaign_scenarios`) or a sequence of them.
        controller: A registered controller name.
        trials: Completed trials the study should hold (a resumed study only runs the
            missing ones; a larger number extends it).
        budget: The constraints; default :class:`Budget()` (URDF effort limits,
            chattering ≤ 2 × the starting gains', the scenario's band).
        seed: Seed of the sampler.
        out: Output folder (``study.db`` is kept there and resumed); None: in memory, no
            files.
        workers: Processes evaluating trials (1: in this process), through
            :mod:`pinftc.campaign.executors`; with ``dask``, the LocalCluster's size.
        dask: Run the trials on a ``dask.distributed`` scheduler at this address, or
            ``"local"`` for a LocalCluster (:class:`~pinftc.campaign.DaskExecutor`).
        executor: An executor to run the trials on (its owner closes it); overrides
            ``workers`` and ``dask``. The trials are the same whatever runs them.
        batch: Trials asked before any is told; part of the seeded sequence.
        start: Starting gains (unsearched values, trial 0, default chattering cap);
            default the first scenario file's entry for ``controller``, else the class's
            default (the paper's gains for AFTSMC).
        figure: Draw ``pareto.png`` (matplotlib).
        command: The command line to record in ``best.toml`` and ``summary.json``.
        progress: Called with one line per finished trial.
        plant: ``"pinocchio"`` or ``"mujoco"``: every trial on that plant (a scenario
            file's MuJoCo options are kept for ``"mujoco"``); None: each scenario on its
            own plant (a scenario file's ``[plant]``, a campaign run's ``plant``).

    Returns:
        The best trial (feasible if any trial is).

    Raises:
        UnknownControllerError: ``controller`` is not registered.
        PluginError: ``controller`` names a plugin that fails to import.
        ParameterError: bad ``trials``, ``workers``, ``batch``, budget, or no searchable
            gains; or Optuna is not installed (with the install hint).
        ScenarioError: a scenario file is invalid.
        OutputError: ``out`` holds a study of a different search, is in use by another
            search, or cannot be written; holds files pinftc did not write (a foreign or
            empty ``study.db``, or no study at all in a non-empty folder); or its study's
            contents are not what pinftc stores (named, with the trial).
    """
    controller_class(controller)  # unknown: the names; a plugin: imported (or why not)
    for name, value in (("trials", trials), ("workers", workers), ("batch", batch)):
        if not isinstance(value, int) or isinstance(value, bool) or value < 1:
            raise ParameterError(name, value, "an integer >= 1")
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise ParameterError("seed", seed, "an integer >= 0")
    items = (
        [scenarios]
        if isinstance(scenarios, (Scenario, ScenarioFile, str, os.PathLike))
        else list(scenarios)
    )
    if not items:
        raise ParameterError("scenarios", scenarios, "at least one scenario")
    from pinftc.plants import PLANT_NAMES, PlantChoice

    if plant is not None and plant not in PLANT_NAMES:
        raise ParameterError("plant", plant, f"one of {', '.join(PLANT_NAMES)} or None")
    loaded: list[tuple[Scenario, ScenarioFile | None]] = []
    plants: list[PlantChoice] = []
    campaign_start: Gains | None = None
    for item in items:
        if is_campaign(item):
            found, found_plants, gains = _campaign_runs(item, controller)
            if not loaded:
                campaign_start = gains  # a campaign given first: its gains start
            loaded += [(sc, None) for sc in found]
            plants += found_plants
        else:
            loaded.append(_load(item))
            file = loaded[-1][1]
            plants.append(file.plant if file is not None else PlantChoice())
    if plant is not None:  # --plant: every scenario on it, a file's MuJoCo options kept
        plants = [p if p.kind == plant else PlantChoice(plant) for p in plants]
    scs = [sc for sc, _ in loaded]
    for sc, p in zip(scs, plants, strict=True):
        p.check(sc)
    gains_type = controller_class(controller).gains_type
    space = dict(gains_type.search_space)
    if not space:
        raise ParameterError(
            "controller", controller, "a controller whose gains declare a search space"
        )
    if start is not None:
        base = start
    elif campaign_start is not None:
        base = campaign_start
    else:
        base = _start_gains(controller, loaded[0][1])
    if not isinstance(base, gains_type):
        raise GainError("start", base, f"a {gains_type.__name__}")
    budget = budget or Budget()
    optuna = _optuna()
    distributions = {
        k: optuna.distributions.FloatDistribution(r.low, r.high, log=r.log)
        for k, r in space.items()
    }
    evaluate = functools.partial(evaluate_gains, scs, controller, plants=plants)
    target = Path(out) if out is not None else None
    # Everything that can refuse is checked before a file is written: the folder, the
    # budget's efforts, and (for a new study) the budget's chattering cap, which needs the
    # starting gains' run; a refused budget leaves no study.db behind.
    resumed = target is not None and _study_exists(target)
    _resolve_budget(replace(budget, chattering=1.0), scs, [{} for _ in scs])
    fresh_baseline = None
    if not resumed:
        fresh_baseline = evaluate(base.to_dict())
        _resolve_budget(budget, scs, fresh_baseline)
    study_path = target / "study.db" if target is not None else None
    with contextlib.ExitStack() as stack:
        stack.enter_context(_study_errors(study_path))
        if target is not None:
            if not resumed:
                _make_study_file(target)
            stack.enter_context(_locked(target))
        study = _open_study(optuna, study_path, space, len(scs))
        config = {
            "controller": controller,
            "scenarios": _digest(scs, plants),
            "seed": seed,
            "batch": batch,
            "space": {k: [r.low, r.high, r.log] for k, r in space.items()},
            "start": _clean(base.to_dict()),
            "budget": _clean(
                {
                    "effort": budget.effort,
                    "chattering": budget.chattering,
                    "chattering_factor": budget.chattering_factor,
                    "band": budget.band,
                }
            ),
        }
        stored = study.user_attrs.get("config")
        if stored is None:
            # "config" is written last: a search killed before it starts over cleanly.
            baseline = fresh_baseline if fresh_baseline is not None else evaluate(base.to_dict())
            _resolve_budget(budget, scs, baseline)  # refused before the config is stored
            first = {k: base.to_dict()[k] for k in space}
            inside = all(
                np.ndim(v) == 0 and space[k].low <= float(v) <= space[k].high
                for k, v in first.items()
            )
            if inside and not study.get_trials(deepcopy=False):
                study.enqueue_trial({k: float(v) for k, v in first.items()})
            study.set_user_attr("baseline", _clean(baseline))
            study.set_user_attr("config", config)
        elif stored != _clean(config):
            diff = sorted(k for k in config if _clean(config[k]) != stored.get(k))
            raise OutputError(
                f"{target} holds the study of a different search (differs in: "
                f"{', '.join(diff)}); choose another --out or remove it"
            )
        baseline = [_unclean(r) for r in study.user_attrs["baseline"]]
        resolved = _resolve_budget(budget, scs, baseline)
        if executor is None:
            executor = stack.enter_context(_make_executor(workers, dask))
        task = functools.partial(_evaluate_task, scs, controller, plants=plants)
        _search(
            optuna, study, trials, distributions, base, task, resolved,
            seed, batch, executor, progress,
        )  # fmt: skip
        result = _best(study, controller, base, resolved, seed, scs, baseline)
        result.command = command
        if target is not None:
            result.out = target.resolve()
            result.files = _write_outputs(target, study, result, figure)
    return result


def _make_executor(workers: int, dask: str | None) -> Executor:
    from pinftc.campaign.executors import SerialExecutor, make_executor

    if dask is None and workers == 1:
        return SerialExecutor()  # no worker process to start for one trial at a time
    return make_executor(workers, dask)


def _evaluate_task(
    scenarios: Sequence[Scenario],
    controller: str,
    task: tuple[int, Mapping[str, Any]],
    *,
    plants: Sequence[Any] | None = None,
) -> list[dict[str, Any]]:
    """:func:`evaluate_gains` of a ``(position in batch, gains)`` task (executor ``fn``)."""
    return evaluate_gains(scenarios, controller, task[1], plants)


def _unclean(row: Mapping[str, Any]) -> dict[str, Any]:
    return {k: (math.nan if v is None else v) for k, v in row.items()}


def _search(
    optuna: Any,
    study: Any,
    trials: int,
    distributions: dict[str, Any],
    base: Gains,
    evaluate: Callable[[tuple[int, dict[str, Any]]], list[dict[str, Any]]],
    budget: ResolvedBudget,
    seed: int,
    batch: int,
    executor: Executor,
    progress: Callable[[str], None] | None,
) -> None:
    state = optuna.trial.TrialState
    start = base.to_dict()

    def run(batch_trials: list[Any]) -> None:
        from pinftc.campaign.executors import TaskFailure

        tasks = [(j, {**start, **t.params}) for j, t in enumerate(batch_trials)]
        results: dict[int, list[dict[str, Any]]] = {}
        # completion order from the executor; told below in trial order (the seeded sequence)
        for (j, _), value in executor.map_unordered(evaluate, tasks, max_in_flight=len(tasks)):
            if isinstance(value, TaskFailure):  # raised, or its worker died twice
                value = [{"status": f"error: {value}"} for _ in budget.band]
            results[j] = value
        for j, t in enumerate(batch_trials):
            rows = results[j]
            value, cons = trial_terms(rows, budget)
            # Optuna's Trial handle on a stored trial (also for trials a dead run left RUNNING)
            handle = optuna.trial.Trial(study, t._trial_id)
            handle.set_user_attr("metrics", _clean(rows))
            with warnings.catch_warnings():
                # a trial re-run after a stop may hold them already: the same values (the
                # same gains give the same runs), which Optuna keeps with a warning
                warnings.filterwarnings("ignore", "The constraint value is ignored", UserWarning)
                for name, c in cons.items():
                    handle.set_constraint(name, c)  # read by TPE: feasible when all <= 0
            study.sampler = _sampler(optuna, seed, t.number)
            study.tell(t.number, value)
            if progress:
                feasible = all(v <= 0 for v in cons.values())
                done = len(study.get_trials(deepcopy=False, states=(state.COMPLETE,)))
                progress(
                    f"trial {t.number} ({done}/{trials}): score {math.exp(value):.4g} s, "
                    + ("feasible" if feasible else "infeasible")
                )

    # Trials a killed search left running: evaluated again with their stored params,
    # in the batches they were asked in. A batch cut short between two asks is
    # completed first, so the resumed sequence is the uninterrupted one.
    stale = study.get_trials(deepcopy=False, states=(state.RUNNING,))
    if stale:
        everything = study.get_trials(deepcopy=False)
        last = stale[-1].number
        start_of_batch = last - last % batch
        missing = start_of_batch + min(batch, trials - start_of_batch) - (last + 1)
        if last == everything[-1].number:
            for _ in range(max(missing, 0)):
                study.sampler = _sampler(optuna, seed, _next_number(study))
                asked = study.ask(distributions)
                stale.append(study._storage.get_trial(asked._trial_id))
        for j, t in enumerate(stale):
            if set(t.params) != set(distributions):  # killed while ask() stored them
                study.sampler = _sampler(optuna, seed, t.number)
                handle = optuna.trial.Trial(study, t._trial_id)
                for name, d in distributions.items():
                    handle.suggest_float(name, d.low, d.high, log=d.log)
                stale[j] = study._storage.get_trial(t._trial_id)
    for i in range(0, len(stale), batch):
        run(stale[i : i + batch])
    while True:
        done = len(study.get_trials(deepcopy=False, states=(state.COMPLETE,)))
        if done >= trials:
            break
        asked = []
        for _ in range(min(batch, trials - done)):
            study.sampler = _sampler(optuna, seed, _next_number(study))
            asked.append(study.ask(distributions))
        run([study._storage.get_trial(t._trial_id) for t in asked])


def _next_number(study: Any) -> int:
    """The number the next ``ask()`` gives: an enqueued trial's, else one past the last."""
    import optuna

    waiting = study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.WAITING,))
    return waiting[0].number if waiting else len(study.get_trials(deepcopy=False))


def _violation(cons: Mapping[str, float]) -> float:
    return float(sum(max(v, 0.0) for v in cons.values()))


def _best(
    study: Any,
    controller: str,
    base: Gains,
    budget: ResolvedBudget,
    seed: int,
    scenarios: Sequence[Scenario],
    baseline: list[dict[str, Any]],
) -> TuneResult:
    import optuna

    done = study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))
    if not done:
        raise ParameterError("trials", 0, "at least one completed trial")

    def key(t: Any) -> tuple[float, float, int]:
        return (_violation(t.constraints), float(t.value), t.number)

    best = min(done, key=key)
    cons = dict(best.constraints)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PinftcWarning)
        gains = type(base)(**{**base.to_dict(), **best.params})
    return TuneResult(
        controller=controller,
        gains=gains,
        feasible=_violation(cons) == 0.0,
        trial=best.number,
        score=math.exp(float(best.value)),
        constraints=cons,
        metrics=[_unclean(r) for r in best.user_attrs["metrics"]],
        trials=len(done),
        n_feasible=sum(_violation(t.constraints) == 0.0 for t in done),
        budget=budget,
        seed=seed,
        scenarios=[sc.name for sc in scenarios],
        baseline=baseline,
    )


# --------------------------------------------------------------------------- outputs
def _trial_points(trial: Any, budget: ResolvedBudget) -> tuple[float, float, float]:
    """(worst convergence time [s], worst chattering [N m/s], worst peak / limit)."""
    rows = trial.user_attrs["metrics"]

    def get(row: Mapping[str, Any], key: str) -> float:
        value = row.get(key)  # None: NaN in storage, or a run that did not complete
        return math.inf if value is None or not math.isfinite(value) else float(value)

    tc = max(get(r, "convergence_time_e1") for r in rows)
    ch = max(get(r, "chattering_index") for r in rows)
    peak = max(
        max(get(r, f"peak_u{i}") / lim for i, lim in enumerate(budget.effort[s], 1))
        for s, r in enumerate(rows)
    )
    return tc, ch, peak


def _write_outputs(out: Path, study: Any, result: TuneResult, figure: bool) -> list[str]:
    import optuna

    done = study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))
    verdict = (
        f"feasible: meets the budget ({result.n_feasible} of {result.trials} trials do)"
        if result.feasible
        else "INFEASIBLE: no trial met the budget; this is the trial with the smallest total "
        "violation ("
        + ", ".join(f"{k} {v:+.3g}" for k, v in result.constraints.items() if v > 0)
        + ")"
    )
    comments = [
        f"pinftc tune: best of {result.trials} trials (TPE, seed {result.seed}), trial "
        f"{result.trial}, controller {result.controller} on {', '.join(result.scenarios)}",
        f"budget: {result.budget.describe()}",
        f"score (geometric mean of t_conv_e1 * max(post-fault peak |e1|, {E1_FLOOR:g} rad) / "
        f"{E1_FLOOR:g} rad, t_conv_e1 floored at the step h): {result.score:.6g} s",
        verdict,
    ]
    if result.command:
        comments.append(f"regenerate: {result.command}")
    atomic_write_text(out / "best.toml", gains_snippet(result.controller, result.gains, comments))
    atomic_write_text(
        out / "summary.json", json.dumps(result.to_dict(), indent=2, allow_nan=False) + "\n"
    )
    buf = io.StringIO()
    names = list(type(result.gains).search_space)
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(
        ["trial", "score_s", "feasible", *CONSTRAINTS, "conv_time_e1_s", "chattering_Nm_s",
         "peak_over_limit", *names]
    )  # fmt: skip
    for t in done:
        cons = t.constraints
        writer.writerow(
            [t.number, f"{math.exp(t.value):.6g}", _violation(cons) == 0.0]
            + [f"{cons[k]:.6g}" for k in CONSTRAINTS]
            + [f"{x:.6g}" for x in _trial_points(t, result.budget)]
            + [repr(t.params[k]) for k in names]
        )
    atomic_write_text(out / "trials.csv", buf.getvalue())
    files = ["best.toml", "study.db", "summary.json", "trials.csv"]
    if figure:
        _pareto_figure(out / "pareto.png", done, result)
        files.append("pareto.png")
    return sorted(files)


def pareto_points(done: Sequence[Any], budget: ResolvedBudget) -> np.ndarray:
    """The coordinates of each trial in ``pareto.png``, shape (len(done), 3).

    (worst convergence time of e1 [s], worst chattering [N m/s], worst peak / limit), the
    convergence time floored at the integration step h as in the score (a run inside the
    band from its first sample has t_conv = 0, which a log axis cannot show).
    """
    pts = np.array([_trial_points(t, budget) for t in done], dtype=float).reshape(-1, 3)
    steps = [max(float(r.get("step") or 0.0) for r in t.user_attrs["metrics"]) for t in done]
    pts[:, 0] = np.maximum(pts[:, 0], steps)
    return pts


def _pareto_figure(path: Path, done: Sequence[Any], result: TuneResult) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = _draw_pareto(plt, done, result)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, metadata={"Software": None})
    plt.close(fig)
    from pinftc.result import atomic_write_bytes

    atomic_write_bytes(path, buf.getvalue())


def _draw_pareto(plt: Any, done: Sequence[Any], result: TuneResult) -> Any:
    """The three panels of ``pareto.png`` (every trial with finite coordinates in each)."""
    from matplotlib.ticker import NullFormatter

    pts = pareto_points(done, result.budget)
    qualified = np.array(
        [t.constraints["recovered"] <= 0 and t.constraints["converged"] <= 0 for t in done]
    )
    finite = np.all(np.isfinite(pts), axis=1)
    ok = qualified & finite
    front = np.zeros(len(pts), dtype=bool)
    if np.any(ok):
        front[np.flatnonzero(ok)] = pareto_mask(pts[ok])
    best = [t.number for t in done].index(result.trial)
    labels = (
        "convergence time e1 [s] (floored at the step h)",
        "chattering index [N m/s]",
        "peak |tau_i| / effort limit",
    )
    caps = (None, max(result.budget.chattering), 1.0)
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.2))
    for ax, (a, b) in zip(axes, ((0, 1), (0, 2), (1, 2)), strict=True):
        ax.scatter(pts[finite & ~ok, a], pts[finite & ~ok, b], s=10, c="0.75",
                   label="not recovered / not converged")  # fmt: skip
        ax.scatter(pts[ok & ~front, a], pts[ok & ~front, b], s=14, c="tab:blue", alpha=0.5,
                   label="recovered")  # fmt: skip
        ax.scatter(pts[front, a], pts[front, b], s=30, c="tab:orange", edgecolors="k",
                   label="Pareto front (recovered)")  # fmt: skip
        if finite[best]:
            ax.scatter(pts[best, a], pts[best, b], s=140, marker="*", c="tab:red",
                       edgecolors="k", label=f"best (trial {result.trial})", zorder=5)  # fmt: skip
        for axis, idx in (("x", a), ("y", b)):
            cap = caps[idx]
            if cap is not None:
                (ax.axvline if axis == "x" else ax.axhline)(cap, ls="--", c="tab:red", lw=0.8)
        ax.set_xscale("log")
        ax.set_yscale("log")
        for axis in (ax.xaxis, ax.yaxis):  # short ranges: minor labels would overlap
            axis.set_minor_formatter(NullFormatter())
        ax.set_xlabel(labels[a])
        ax.set_ylabel(labels[b])
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=7, loc="best")
    fig.suptitle(
        f"pinftc tune {result.controller}: {result.trials} trials, seed {result.seed} "
        f"({'feasible' if result.feasible else 'INFEASIBLE'} best; dashed: budget)",
        fontsize=10,
    )
    fig.tight_layout()
    return fig
