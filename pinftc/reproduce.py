"""Reproduce the paper's simulation study (docs/method.md sections 7–9): runs, figures, report.

:func:`reproduce` runs the paper scenario (:func:`pinftc.paper_scenario`) for each
experiment of :data:`EXPERIMENTS` under each controller, and writes one folder,
all-or-nothing (:func:`pinftc.output.staged_output`)::

    DIR/report.md                      the reading of the results (pinftc.report)
    DIR/metrics.json                   {experiment: {controller: {metric: value}}}
    DIR/scenario.json                  resolved scenarios and every controller's gains
    DIR/versions.json                  package versions
    DIR/runs/<experiment>/<ctrl>.npz   arrays (t, q, v, tau, tau_applied, e1, e2, ...)
    DIR/runs/<experiment>/<ctrl>.json  metrics with their definitions, scenario, gains
    DIR/figures/*.png                  the content of the paper's Figures 3–8
    DIR/viewer/<experiment>-<ctrl>.html  recorded 3-D playback (when pinftc.viewer exists)

Nothing in the files depends on the time of day or the output path, so the same inputs
give byte-identical files, viewer pages included.
"""

from __future__ import annotations

import dataclasses
import importlib
import json
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pinftc.controllers import CONTROLLERS, AFTSMCGains, Gains
from pinftc.errors import ParameterError, UnknownControllerError, UnknownNameError
from pinftc.faults import LossOfEffectiveness
from pinftc.output import default_output_dir, package_versions, staged_output
from pinftc.result import Result, atomic_write_text
from pinftc.scenario import Scenario, paper_scenario
from pinftc.simulator import simulate

__all__ = [
    "COMPARED_CONTROLLERS",
    "EXPERIMENTS",
    "GAIN_SETS",
    "PAPER_TABLE2",
    "TABLE2_METRICS",
    "TUNED_KEY",
    "Experiment",
    "ReproduceSummary",
    "RunRecord",
    "UnknownExperimentError",
    "experiment_scenario",
    "reproduce",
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
"""The experiments :func:`reproduce` knows, by name."""

COMPARED_CONTROLLERS: tuple[str, ...] = ("aftsmc", "ref25", "ref27")
"""The controllers of the paper's comparison, run by default."""

GAIN_SETS: tuple[str, ...] = ("paper", "tuned")
"""Values of ``gains``: ``tuned`` adds a run of AFTSMC with :meth:`AFTSMCGains.tuned`
next to one with the paper's gains."""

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


class UnknownExperimentError(UnknownNameError):
    """An experiment name is not one of :data:`EXPERIMENTS`."""

    def __init__(self, name: object, choices: Sequence[str]) -> None:
        super().__init__("experiment", name, choices)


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
class ReproduceSummary:
    """What :func:`reproduce` did.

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


ProgressCallback = Callable[[str, float], None]
"""Called with a message and the overall completed fraction in [0, 1]."""

_SIMULATION_SHARE = 0.85  # of the progress bar; figures and playback take the rest


def _select(
    names: Sequence[str] | None, valid: Sequence[str], default: Sequence[str], error: Any
) -> list[str]:
    if not names:
        return list(default)
    out: list[str] = []
    for name in names:
        if name not in valid:
            raise error(name, valid)
        if name not in out:
            out.append(name)
    return out


def _check_positive(name: str, value: float | None, *, allow_zero: bool = False) -> None:
    if value is None:
        return
    ok = isinstance(value, (int, float)) and math.isfinite(value)
    ok = ok and (value >= 0 if allow_zero else value > 0)
    if not ok:
        raise ParameterError(
            name, value, "a finite number of seconds " + (">= 0" if allow_zero else "> 0")
        )


def experiment_scenario(
    experiment: Experiment, *, duration: float | None = None, fault_onset: float | None = None
) -> Scenario:
    """The paper scenario for one experiment (docs/method.md section 7).

    Args:
        experiment: Which experiment (sets the fault rate ι).
        duration: Run length [s]; default the paper's 10 s.
        fault_onset: Fault onset T_k [s]; default the paper's 5 s (moving it earlier keeps
            a fault inside a short test run).

    Raises:
        ParameterError: ``duration`` is shorter than one integration step.
    """
    scenario = paper_scenario(fault_rate=experiment.fault_rate)
    changes: dict[str, Any] = {}
    if duration is not None:
        if not float(duration) >= scenario.step:
            raise ParameterError(
                "duration", duration, f"at least one integration step ({scenario.step:g} s)"
            )
        changes["duration"] = float(duration)
    if fault_onset is not None:
        changes["faults"] = tuple(
            dataclasses.replace(f, onset=float(fault_onset))
            if isinstance(f, LossOfEffectiveness)
            else f
            for f in scenario.faults
        )
    return dataclasses.replace(scenario, **changes) if changes else scenario


def _run_gains(key: str) -> Gains | None:
    if key == TUNED_KEY:
        return AFTSMCGains.tuned()
    if key == "aftsmc":
        return AFTSMCGains.paper()
    return None


def _controller_name(key: str) -> str:
    return "aftsmc" if key == TUNED_KEY else key


def _record_viewer(result: Result, path: Path, scenario: Scenario) -> bool:
    """Write the 3-D playback page if :mod:`pinftc.viewer` exists; False if it does not."""
    try:
        viewer = importlib.import_module("pinftc.viewer")  # lazy: meshcat is heavy
    except ModuleNotFoundError as exc:
        if exc.name != "pinftc.viewer":
            raise
        return False
    # "auto": collision meshes when the visual ones would make a huge page.
    viewer.record_html(result, path, robot=scenario.robot, geometry="auto")
    return True


def _json_metrics(metrics: dict[str, dict[str, dict[str, float]]]) -> str:
    def clean(x: float) -> float | None:
        return float(x) if math.isfinite(x) else None

    payload = {
        exp: {key: {m: clean(v) for m, v in values.items()} for key, values in runs.items()}
        for exp, runs in metrics.items()
    }
    return json.dumps(payload, indent=2, allow_nan=False) + "\n"


def reproduce(
    out: str | os.PathLike[str] | None = None,
    *,
    force: bool = False,
    gains: str = "paper",
    duration: float | None = None,
    fault_onset: float | None = None,
    experiments: Sequence[str] | None = None,
    controllers: Sequence[str] | None = None,
    html: bool = True,
    figures: bool = True,
    progress: ProgressCallback | None = None,
) -> ReproduceSummary:
    """Run the paper's experiments and write the reproduction folder.

    Args:
        out: Output folder; default a new ``pinftc-reproduce-<timestamp>`` under the
            current directory. Must not exist or be empty, unless ``force``.
        force: Replace an existing non-empty folder.
        gains: ``"paper"`` (AFTSMC with the paper's gains) or ``"tuned"`` (also AFTSMC with
            :meth:`AFTSMCGains.tuned`, as run :data:`TUNED_KEY`, right after AFTSMC with
            the paper's gains, which then runs even if ``controllers`` leaves it out).
        duration: Run length [s]; default the paper's 10 s.
        fault_onset: Fault onset [s]; default the paper's 5 s.
        experiments: Names from :data:`EXPERIMENTS`; default all of them.
        controllers: Registered controller names; default :data:`COMPARED_CONTROLLERS`.
        html: Write ``viewer/<experiment>-<controller>.html`` for every run (needs
            :mod:`pinftc.viewer`; skipped with a note in the report when it is absent).
        figures: Draw the figures (matplotlib).
        progress: Optional callback ``(message, fraction)``.

    Returns:
        What was run and written.

    Raises:
        UnknownExperimentError: an experiment name is unknown (lists the valid ones).
        UnknownControllerError: a controller name is unknown (lists the valid ones).
        ParameterError: bad ``gains``, ``duration`` or ``fault_onset``.
        OutputError: ``out`` exists and is not empty (without ``force``), or cannot be
            written. Nothing is left behind on any error.
    """
    exp_names = _select(experiments, list(EXPERIMENTS), list(EXPERIMENTS), UnknownExperimentError)
    keys = _select(controllers, sorted(CONTROLLERS), COMPARED_CONTROLLERS, UnknownControllerError)
    if gains not in GAIN_SETS:
        raise ParameterError("gains", gains, f"one of {', '.join(GAIN_SETS)}")
    _check_positive("duration", duration)
    _check_positive("fault_onset", fault_onset, allow_zero=True)
    if gains == "tuned":
        # The tuned gains are always shown next to the paper's: AFTSMC with the paper's
        # gains runs too (first, when --controller left it out), the tuned run right after.
        if "aftsmc" not in keys:
            keys.insert(0, "aftsmc")
        keys.insert(keys.index("aftsmc") + 1, TUNED_KEY)
    target = Path(out) if out is not None else default_output_dir("pinftc-reproduce")
    scenarios = {
        name: experiment_scenario(EXPERIMENTS[name], duration=duration, fault_onset=fault_onset)
        for name in exp_names
    }
    total = len(exp_names) * len(keys)
    report_progress = progress or (lambda message, fraction: None)

    with staged_output(target, force=force) as stage:
        runs: dict[str, dict[str, RunRecord]] = {}
        metrics: dict[str, dict[str, dict[str, float]]] = {}
        done = 0
        for exp in exp_names:
            runs[exp], metrics[exp] = {}, {}
            for key in keys:
                label = f"{exp} / {key}"
                base = done / total

                def on_step(fraction: float, label: str = label, base: float = base) -> None:
                    report_progress(
                        f"simulating {label}", _SIMULATION_SHARE * (base + fraction / total)
                    )

                result = simulate(
                    scenarios[exp],
                    _controller_name(key),
                    gains=_run_gains(key),
                    progress=on_step,
                    raise_on_divergence=False,
                )
                rel = Path("runs") / exp / key
                result.save(stage / rel)
                record = RunRecord(exp, key, result, [f"{rel}.npz", f"{rel}.json"])
                runs[exp][key] = record
                metrics[exp][key] = dict(result.metrics().values)
                done += 1
        atomic_write_text(stage / "metrics.json", _json_metrics(metrics))
        scenario_doc = {
            "experiments": {
                exp: {
                    "fault_rate": EXPERIMENTS[exp].fault_rate,
                    "scenario": scenarios[exp].to_dict(),
                }
                for exp in exp_names
            },
            "controllers": {key: runs[exp_names[0]][key].result.controller for key in keys},
            "gains": gains,
        }
        atomic_write_text(
            stage / "scenario.json", json.dumps(scenario_doc, indent=2, allow_nan=False) + "\n"
        )
        atomic_write_text(
            stage / "versions.json", json.dumps(package_versions(), indent=2, sort_keys=True) + "\n"
        )

        figure_files: list[str] = []
        if figures:
            from pinftc import plotting  # lazy: matplotlib

            for i, exp in enumerate(exp_names):
                fraction = _SIMULATION_SHARE + 0.1 * i / len(exp_names)
                report_progress(f"drawing figures of {exp}", fraction)
                results = {key: runs[exp][key].result for key in keys}
                paths = plotting.comparison_figures(
                    results, stage / "figures", prefix=exp, title=EXPERIMENTS[exp].title
                )
                figure_files += [str(p.relative_to(stage)) for p in paths]

        viewer_files: list[str] = []
        viewer_note = "" if html else "skipped (--no-html)"
        if html:
            for exp in exp_names:
                for key in keys:
                    rel = Path("viewer") / f"{exp}-{key}.html"
                    report_progress(f"recording playback {exp} / {key}", _SIMULATION_SHARE + 0.1)
                    if not _record_viewer(runs[exp][key].result, stage / rel, scenarios[exp]):
                        viewer_note = "skipped: pinftc.viewer is not available in this installation"
                        break
                    viewer_files.append(str(rel))
                    runs[exp][key].files.append(str(rel))
                if viewer_note:
                    break

        summary = ReproduceSummary(
            out=target.resolve(),
            experiments=exp_names,
            controllers=keys,
            gains=gains,
            metrics=metrics,
            runs=runs,
            scenarios=scenarios,
            figures=figure_files,
            viewer_files=viewer_files,
            viewer_note=viewer_note,
            files=[],
        )
        from pinftc import report

        atomic_write_text(stage / "report.md", report.render_report(summary))
        summary.files = sorted(str(p.relative_to(stage)) for p in stage.rglob("*") if p.is_file())
    report_progress("done", 1.0)
    return summary
