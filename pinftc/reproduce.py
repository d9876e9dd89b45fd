"""Reproduce the paper's simulation study (docs/method.md sections 7–9): runs, figures, report.

:func:`reproduce` runs the paper scenario (:func:`pinftc.paper_scenario`) for each
experiment of :data:`~pinftc.paper.EXPERIMENTS` under each controller, and writes one folder,
all-or-nothing (:func:`pinftc.output.staged_output`)::

    DIR/report.md                      the reading of the results (pinftc.report)
    DIR/metrics.json                   {experiment: {controller: {metric: value}}}, NaN: null,
                                       inf: "inf" (pinftc.metrics.metrics_from_json reads it)
    DIR/scenario.json                  resolved scenarios and every controller's gains
    DIR/versions.json                  package versions
    DIR/runs/<experiment>/<ctrl>.npz   arrays (t, q, v, tau, tau_applied, e1, e2, ...)
    DIR/runs/<experiment>/<ctrl>.json  metrics with their definitions, scenario, gains
    DIR/figures/*.png                  the content of the paper's Figures 3–8
    DIR/viewer/<experiment>-<ctrl>.html  recorded 3-D playback (when pinftc.viewer exists)
    DIR/tune/<ctrl>/                   the searches of ``gains="fair", retune=True``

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
from pathlib import Path
from typing import Any

from pinftc._validation import is_real
from pinftc.controllers import CONTROLLERS, AFTSMCGains, Gains
from pinftc.errors import ParameterError, UnknownControllerError, UnknownNameError
from pinftc.faults import LossOfEffectiveness
from pinftc.fdi import MomentumObserver
from pinftc.metrics import metric_to_json
from pinftc.output import default_output_dir, package_versions, staged_output
from pinftc.paper import (
    EXPERIMENTS,
    FAIR_SUFFIX,
    PAPER_TABLE2,
    TABLE2_METRICS,
    TUNED_KEY,
    Experiment,
    FairRecord,
    ReproduceSummary,
    RunRecord,
    paper_scenario,
)
from pinftc.report import render_report
from pinftc.result import Result, atomic_write_text
from pinftc.scenario import Scenario
from pinftc.simulator import simulate
from pinftc.tuning import FAIR, outcome_row, resolve_budget, trial_terms, tune

__all__ = [
    "COMPARED_CONTROLLERS",
    "DETECTOR",
    "EXPERIMENTS",
    "FAIR_SUFFIX",
    "GAIN_SETS",
    "PAPER_TABLE2",
    "TABLE2_METRICS",
    "TUNED_KEY",
    "Experiment",
    "FairRecord",
    "ReproduceSummary",
    "RunRecord",
    "UnknownExperimentError",
    "experiment_scenario",
    "reproduce",
]


COMPARED_CONTROLLERS: tuple[str, ...] = ("aftsmc", "ref25", "ref27")
"""The controllers of the paper's comparison, run by default."""

GAIN_SETS: tuple[str, ...] = ("paper", "tuned", "fair")
"""Values of ``gains``: ``tuned`` adds a run of AFTSMC with :meth:`AFTSMCGains.tuned`
next to one with the paper's gains; ``fair`` adds a run of every controller of
:data:`pinftc.tuning.FAIR` with its ``fair()`` gains (all tuned by the same search under
one budget), as runs ``<controller>-fair``."""

DETECTOR = MomentumObserver()
"""The detector every reproduction run carries: the momentum observer (S25) with its
defaults (k_O = 20 1/s, threshold "auto"). It reads the logged run and never feeds back
into control, so the paper's numbers are the same with it; the report gives when and
where it saw the fault (docs/method.md section 10)."""


class UnknownExperimentError(UnknownNameError):
    """An experiment name is not one of :data:`~pinftc.paper.EXPERIMENTS`."""

    def __init__(self, name: object, choices: Sequence[str]) -> None:
        super().__init__("experiment", name, choices)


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
    ok = is_real(value) and math.isfinite(value)
    ok = ok and (value >= 0 if allow_zero else value > 0)
    if not ok:
        raise ParameterError(
            name, value, "a finite number of seconds " + (">= 0" if allow_zero else "> 0")
        )


def experiment_scenario(
    experiment: Experiment, *, duration: float | None = None, fault_onset: float | None = None
) -> Scenario:
    """The paper scenario for one experiment (docs/method.md section 7), with :data:`DETECTOR`.

    Args:
        experiment: Which experiment (sets the fault rate ι).
        duration: Run length [s]; default the paper's 10 s.
        fault_onset: Fault onset T_k [s]; default the paper's 5 s (moving it earlier keeps
            a fault inside a short test run).

    Raises:
        ParameterError: ``duration`` is shorter than one integration step.
    """
    scenario = dataclasses.replace(
        paper_scenario(fault_rate=experiment.fault_rate), detector=DETECTOR
    )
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


def _run_gains(key: str, fair: dict[str, Gains]) -> Gains | None:
    if key == TUNED_KEY:
        return AFTSMCGains.tuned()
    if key == "aftsmc":
        return AFTSMCGains.paper()
    if key.endswith(FAIR_SUFFIX):
        return fair[_controller_name(key)]
    return None


def _controller_name(key: str) -> str:
    return "aftsmc" if key == TUNED_KEY else key.removesuffix(FAIR_SUFFIX)


def _fair_gains(
    stage: Path,
    scenario: Scenario,
    *,
    retune: bool,
    trials: int | None,
    workers: int,
    progress: ProgressCallback,
) -> tuple[dict[str, Gains], FairRecord]:
    """The fair gains: the shipped presets, or searched now on ``scenario`` (retune)."""
    n_trials = trials if trials is not None else FAIR.trials
    record = FairRecord(
        source="retuned" if retune else "presets",
        trials=n_trials if retune else FAIR.trials,
        seed=FAIR.seed,
        budget=FAIR.budget,
        commands={c: FAIR.command(c) for c in FAIR.controllers},
    )
    gains: dict[str, Gains] = {}
    for i, name in enumerate(FAIR.controllers):
        if not retune:
            gains[name] = CONTROLLERS[name].gains_type.fair()  # type: ignore[attr-defined]
            continue
        progress(f"tuning {name} ({n_trials} trials)", 0.3 * i / len(FAIR.controllers))
        found = tune(
            scenario,
            name,
            trials=n_trials,
            budget=FAIR.budget,
            seed=FAIR.seed,
            out=stage / "tune" / name,
            workers=workers,
            command=FAIR.command(name),
        )
        gains[name] = found.gains
    return gains, record


def _judge_fair(
    record: FairRecord, runs: dict[str, dict[str, RunRecord]], scenarios: dict[str, Scenario]
) -> None:
    """Each fair run against the budget, in each experiment (fills ``record``)."""
    for exp, by_key in runs.items():
        budget = resolve_budget(record.budget, [scenarios[exp]])
        if not record.budget_text:
            record.budget_text = budget.describe()
        record.constraints[exp], record.scores[exp], record.recovery[exp] = {}, {}, {}
        for key, run in by_key.items():
            if not key.endswith(FAIR_SUFFIX):
                continue
            name = _controller_name(key)
            row = outcome_row(run.result, scenarios[exp])
            value, cons = trial_terms([row], budget)
            record.constraints[exp][name] = cons
            record.scores[exp][name] = math.exp(value)
            record.recovery[exp][name] = float(row["recovery_time"])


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
    # NaN (undefined) as null, inf (never detected) as "inf": pinftc.metrics.metric_to_json
    payload = {
        exp: {
            key: {m: metric_to_json(v) for m, v in values.items()} for key, values in runs.items()
        }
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
    retune: bool = False,
    trials: int | None = None,
    workers: int = 1,
) -> ReproduceSummary:
    """Run the paper's experiments and write the reproduction folder.

    Args:
        out: Output folder; default a new ``pinftc-reproduce-<timestamp>`` under the
            current directory. Must not exist or be empty, unless ``force``.
        force: Replace an existing non-empty folder.
        gains: ``"paper"`` (AFTSMC with the paper's gains), ``"tuned"`` (also AFTSMC with
            :meth:`AFTSMCGains.tuned`, as run :data:`~pinftc.paper.TUNED_KEY`, right after
            AFTSMC with the paper's gains, which then runs even if ``controllers`` leaves it out) or
            ``"fair"`` (also every controller of :data:`pinftc.tuning.FAIR` with its
            ``fair()`` gains, as runs ``<controller>-fair``, and the fair-comparison table).
        duration: Run length [s]; default the paper's 10 s.
        fault_onset: Fault onset [s]; default the paper's 5 s.
        experiments: Names from :data:`~pinftc.paper.EXPERIMENTS`; default all of them.
        controllers: Registered controller names; default :data:`COMPARED_CONTROLLERS`.
        html: Write ``viewer/<experiment>-<controller>.html`` for every run (needs
            :mod:`pinftc.viewer`; skipped with a note in the report when it is absent).
        figures: Draw the figures (matplotlib).
        progress: Optional callback ``(message, fraction)``.
        retune: With ``gains="fair"``: search the fair gains now (:func:`pinftc.tune`, the
            procedure of :data:`pinftc.tuning.FAIR`, on this run's ``paper`` experiment)
            instead of using the shipped presets; the studies go to ``DIR/tune/``.
        trials: Trials per controller when retuning; default ``FAIR.trials``.
        workers: Processes per search when retuning.

    Returns:
        What was run and written.

    Raises:
        UnknownExperimentError: an experiment name is unknown (lists the valid ones).
        UnknownControllerError: a controller name is unknown (lists the valid ones).
        ParameterError: bad ``gains``, ``duration``, ``fault_onset``, or ``retune``
            without ``gains="fair"``.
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
    if retune and gains != "fair":
        raise ParameterError("retune", retune, 'only with gains = "fair"')
    if gains == "fair":
        keys += [name + FAIR_SUFFIX for name in FAIR.controllers]
    target = Path(out) if out is not None else default_output_dir("pinftc-reproduce")
    scenarios = {
        name: experiment_scenario(EXPERIMENTS[name], duration=duration, fault_onset=fault_onset)
        for name in exp_names
    }
    total = len(exp_names) * len(keys)
    report_progress = progress or (lambda message, fraction: None)

    with staged_output(target, force=force) as stage:
        fair_gains: dict[str, Gains] = {}
        fair: FairRecord | None = None
        if gains == "fair":
            tuning_scenario = scenarios.get("paper") or experiment_scenario(
                EXPERIMENTS["paper"], duration=duration, fault_onset=fault_onset
            )
            fair_gains, fair = _fair_gains(
                stage,
                dataclasses.replace(tuning_scenario, detector=None),  # trials need no detector
                retune=retune,
                trials=trials,
                workers=workers,
                progress=report_progress,
            )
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
                    gains=_run_gains(key, fair_gains),
                    progress=on_step,
                    raise_on_divergence=False,
                )
                rel = Path("runs") / exp / key
                result.save(stage / rel)
                record = RunRecord(exp, key, result, [f"{rel}.npz", f"{rel}.json"])
                runs[exp][key] = record
                metrics[exp][key] = dict(result.metrics().values)
                done += 1
        if fair is not None:
            _judge_fair(fair, runs, scenarios)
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
                results = {k: runs[exp][k].result for k in keys if not k.endswith(FAIR_SUFFIX)}
                paths = plotting.comparison_figures(
                    results, stage / "figures", prefix=exp, title=EXPERIMENTS[exp].title
                )
                if fair is not None:  # the fair runs on their own figures, one per kind
                    fair_results = {
                        _controller_name(k): runs[exp][k].result
                        for k in keys
                        if k.endswith(FAIR_SUFFIX)
                    }
                    paths += plotting.comparison_figures(
                        fair_results,
                        stage / "figures",
                        prefix=f"{exp}-fair",
                        title=f"{EXPERIMENTS[exp].title}, fair gains",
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
            fair=fair,
        )
        atomic_write_text(stage / "report.md", render_report(summary))
        summary.files = sorted(str(p.relative_to(stage)) for p in stage.rglob("*") if p.is_file())
    report_progress("done", 1.0)
    return summary
