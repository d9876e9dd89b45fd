"""``pinftc run``: one scenario under one or several controllers, into a run folder.

The folder has the layout of ``pinftc reproduce``, written all-or-nothing
(:func:`pinftc.output.staged_output`)::

    DIR/metrics.json            {controller: {metric: value}} (NaN: null, inf: "inf")
    DIR/scenario.json           the resolved scenario and every controller's gains
    DIR/versions.json           package versions
    DIR/runs/<ctrl>.npz         arrays (t, q, v, tau, tau_applied, e1, e2, ...)
    DIR/runs/<ctrl>.json        metrics with their definitions, scenario, gains
    DIR/figures/*.png           tracking, errors, torques (with --plot)
    DIR/viewer/<ctrl>.html      recorded 3-D playback (default; --no-html to skip)
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, TextIO

from pinftc.commands._robot_options import add_lock_arguments, locked_joints
from pinftc.errors import (
    DivergenceError,
    OutputError,
    ParameterError,
    PinftcError,
    PinftcWarning,
)

HELP = "run a scenario file (or a robot's default scenario) under one or more controllers"
DESCRIPTION = (
    "Simulate a scenario (a TOML file, see docs/scenario-format.md, or the name of a shipped "
    "one) under the controllers it lists or those given with --controller, print a comparison "
    "table, and write a run folder: runs/<controller>.npz/.json, metrics.json, scenario.json, "
    "versions.json, figures/ (--plot) and viewer/<controller>.html (3-D playback). With "
    "--robot and no file, runs the default scenario for that arm: sinusoids about its home "
    "posture, a 30 % loss of effectiveness on every joint at half time, URDF torque limits, "
    "AFTSMC with gains from the arm's inertia and effort limits."
)
EPILOG = """examples:
  pinftc run paper-two-link                      # a shipped scenario, by name (from anywhere)
  pinftc run paper-two-link --controller aftsmc --controller ctc --plot
  pinftc run panda-fault --out panda-run --force
  pinftc run --robot panda                       # default scenario for the Panda
  pinftc run --robot ur5 --duration 4 --no-html
  pinftc run ur5-sampled --robot ur10            # same file, another arm (same joint names)
  pinftc run --robot examples/my_arm_description/urdf/my_arm.urdf --package-dir examples
                                                 # your own URDF (from a source checkout)
  pinftc run --robot examples/gripper_arm.xml --lock-branches   # an arm with a gripper:
                                                 # lock its fingers; home: its keyframe
  pinftc run --robot examples/gripper_arm.xml --lock finger_left finger_right --home middle
  pinftc run --robot examples/gripper_arm.xml --lock-branches --home 0,0.5,-1.2
A URDF inside a ROS checkout (a package.xml above it) finds its package:// meshes itself.
--home (default scenario only): a keyframe name of the MJCF file, "middle" (the middle of
the joint limits) or one angle per joint [rad], comma-separated; default: a listed arm's
own posture, else the MJCF file's "home" keyframe, else the middle of the limits.
A scenario file of your own: pinftc run my-scenario.toml (format: docs/scenario-format.md).
With --robot, a file's [robot] is replaced; joints the file names (faults) must exist on the
new arm and per-joint lists must have its length, else the problems are listed (exit 2).

exit codes: 0 done, 1 a run diverged (its partial result is saved), 2 bad input (also a
user Python function that fails or returns NaN/inf during the run), 3 a run ended degraded
or not_converged (outside the [criteria] band at the end, docs/scenario-format.md);
--no-fail: 0 for 1 and 3
"""

_TABLE_METRICS = (
    ("convergence_time_e1", "conv e1 [s]"),
    ("steady_state_error_e1", "pre-fault e1 [rad]"),
    ("post_fault_steady_state_error_e1", "post-fault e1 [rad]"),
    ("rms_e1", "rms e1 [rad]"),
    ("chattering_index", "chatter [N m/s]"),
    ("saturation_duty", "saturated"),
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``pinftc run``."""
    parser.add_argument(
        "scenario",
        nargs="?",
        metavar="SCENARIO",
        help="scenario file (.toml) or shipped scenario name; omit with --robot",
    )
    parser.add_argument(
        "--controller",
        "-c",
        action="append",
        metavar="NAME",
        help="controller to run (repeat to compare): built in or an installed plugin's "
        "(entry-point group pinftc.controllers); default: those in the file, else aftsmc",
    )
    parser.add_argument(
        "--robot",
        metavar="NAME",
        help="robot name, or path to a URDF or MJCF (.xml) file (replaces the file's [robot])",
    )
    parser.add_argument(
        "--package-dir",
        action="append",
        default=[],
        metavar="DIR",
        help="folder for package:// URIs of a --robot URDF (repeatable)",
    )
    add_lock_arguments(parser)
    parser.add_argument(
        "--home",
        metavar="POSTURE",
        help="centre of the default scenario's reference: a keyframe name, 'middle' or "
        "comma-separated joint angles [rad] (default: the arm's home, see below)",
    )
    parser.add_argument(
        "--no-validate",
        dest="validate",
        action="store_false",
        help="skip the robot's physical checks (inertia triangle inequality, ...); "
        "same as validate = false in the file's [robot]",
    )
    parser.add_argument(
        "--plant",
        choices=("pinocchio", "mujoco"),
        help="the simulated arm: pinftc's own (default) or MuJoCo (sampled mode, rk4/euler); "
        "replaces the file's [plant] kind, keeping its MuJoCo options for mujoco",
    )
    parser.add_argument("--out", "-o", metavar="DIR", help="run folder (default ./pinftc-run-*)")
    parser.add_argument("--force", action="store_true", help="replace a non-empty run folder")
    parser.add_argument("--duration", type=float, metavar="S", help="override the duration [s]")
    parser.add_argument("--plot", action="store_true", help="also write figures/*.png")
    parser.add_argument(
        "--html",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="write viewer/<controller>.html 3-D playback (default: on)",
    )
    parser.add_argument(
        "--allow-python",
        action="store_true",
        help='let the scenario file\'s kind = "python" functions import and run code '
        "(off by default: only for files you trust)",
    )
    parser.add_argument("--quiet", "-q", action="store_true", help="no progress on stderr")
    parser.add_argument(
        "--no-fail",
        action="store_true",
        help="exit 0 even when a run diverged or ended degraded or not_converged (the outcome is "
        "still printed)",
    )


# --------------------------------------------------------------------------- helpers
@dataclass
class RunOutcome:
    """One controller's run.

    Attributes:
        controller: Registry name.
        result: The (possibly partial) result.
        metrics: Scalar metrics (NaN for undefined).
        wall_time: Simulation time on the wall clock [s].
    """

    controller: str
    result: Any
    metrics: dict[str, float]
    wall_time: float


def _progress_printer(label: str, stream: TextIO) -> Callable[[float], None]:
    """A progress callback printing ``label  NN%`` on ``stream`` (one line on a terminal)."""
    tty = stream.isatty()
    state = {"last": -1}

    def report(fraction: float) -> None:
        pct = int(100 * min(max(fraction, 0.0), 1.0))
        if tty:
            if pct != state["last"]:
                stream.write(f"\r  {label}: {pct:3d}%")
                if pct == 100:
                    stream.write("\n")
                stream.flush()
        elif pct // 25 != state["last"] // 25 or (pct == 100 and state["last"] != 100):
            stream.write(f"  {label}: {pct}%\n")
            stream.flush()
        state["last"] = pct

    return report


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", text).strip("-") or "run"


def _json_value(x: float) -> float | str | None:
    from pinftc.metrics import metric_to_json

    return metric_to_json(x)


_DETECTION_COLUMNS = ("detected [s]", "delay [s]", "false alarm", "isolated")
"""Columns :func:`format_table` adds when a run carries a detector (S25)."""


def _detection_cells(o: RunOutcome) -> list[str]:
    if not o.result.detection:
        return ["-"] * len(_DETECTION_COLUMNS)
    detected, delay = o.result.detected_at, o.metrics.get("detection_delay", math.nan)
    alarm = o.metrics.get("false_alarm", math.nan)
    return [
        "-" if not math.isfinite(detected) else f"{detected:.4g}",
        "never" if delay == math.inf else ("-" if not math.isfinite(delay) else f"{delay:.4g}"),
        "-" if not math.isfinite(alarm) else ("yes" if alarm else "no"),
        ",".join(o.result.isolated_joints) or "none",
    ]


_PEAK_COLUMNS = ("peak |tau| cmd [N m]", "peak |tau| applied [N m]")
"""The commanded peak (the controller's output, before saturation) and the applied one."""


def peak_torques(outcome: RunOutcome) -> tuple[float, float]:
    """(commanded, applied) peak torque of a run over all joints and samples [N m].

    Commanded: the ``peak_u{i}`` metrics, max |τ_i| of the controller's output, which may
    exceed a saturation limit. Applied: max |τ_a,i| of the torque reaching the joints,
    after saturation and fault (S2); NaN for a run with no samples.
    """
    import numpy as np  # lazy, like the other heavy imports of the commands

    commanded = max(
        (v for k, v in outcome.metrics.items() if k.startswith("peak_u")), default=math.nan
    )
    applied = np.asarray(outcome.result.tau_applied, dtype=float)
    finite = applied[np.isfinite(applied)]
    return commanded, float(np.max(np.abs(finite))) if finite.size else math.nan


def format_table(outcomes: Sequence[RunOutcome]) -> str:
    """The comparison table printed after the runs; detection columns when a run has a detector."""
    detection = any(o.result.detection for o in outcomes)
    head = ["controller", "outcome", *(label for _, label in _TABLE_METRICS), *_PEAK_COLUMNS]
    if detection:
        head += list(_DETECTION_COLUMNS)
    rows = [head]
    for o in outcomes:
        cells = [o.controller, o.result.outcome().kind]
        for key, _ in _TABLE_METRICS:
            x = o.metrics.get(key, math.nan)
            cells.append("-" if not math.isfinite(x) else f"{x:.4g}")
        cells += [f"{x:.4g}" for x in peak_torques(o)]
        if detection:
            cells += _detection_cells(o)
        rows.append(cells)
    widths = [max(len(r[i]) for r in rows) for i in range(len(head))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)) for r in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def _record_html(result: Any, path: Path, robot: Any) -> str:
    """Write the playback page; return a note ("" on success) when it cannot be recorded."""
    from pinftc.viewer import record_html  # lazy: meshcat is heavy

    try:
        # "auto": collision meshes when the visual ones would make a huge page (panda).
        record_html(result, path, robot=robot, geometry="auto")
    except OutputError:
        raise  # a promised file cannot be written (disk full): the run folder fails
    except PinftcError as exc:  # e.g. meshes not found: the run itself is still good
        return f"no 3-D playback for {result.controller.get('name', 'run')}: {exc}"
    return ""


def _write_figures(results: dict[str, Any], folder: Path, name: str, title: str) -> list[Path]:
    from pinftc.plotting import comparison_figures  # lazy: matplotlib

    return comparison_figures(results, folder, prefix=_slug(name), title=title)


# --------------------------------------------------------------------------- the run
def _load(args: argparse.Namespace) -> Any:
    """The ScenarioFile to run, from the file or the robot's default scenario."""
    from pinftc.scenario_file import ScenarioFile, default_controller_choice, load_scenario_file

    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise ParameterError("--duration", args.duration, "a finite number > 0 [s]")
    for folder in args.package_dir:
        if not Path(folder).expanduser().is_dir():
            raise ParameterError("--package-dir", folder, "an existing folder")
    from pinftc.robot import load_robot

    locking = bool(getattr(args, "lock", None)) or getattr(args, "lock_branches", False)
    if locking and args.robot is None:
        raise ParameterError(
            "--lock/--lock-branches",
            " ".join(args.lock) or "--lock-branches",
            "given with --robot (a scenario file's own arm locks joints with "
            "robot.locked_joints in its [robot] table)",
        )
    home = getattr(args, "home", None)
    if home is not None and (args.scenario is not None or args.robot is None):
        raise ParameterError(
            "--home",
            home,
            "given with --robot and no scenario file (a scenario file sets its own reference)",
        )
    validate = getattr(args, "validate", True)
    robot = None
    if args.robot is not None and (locking or args.scenario is None):
        robot = load_robot(
            args.robot,
            package_dirs=args.package_dir,
            validate=validate,
            locked_joints=locked_joints(args.robot, args),
            lock_branches=getattr(args, "lock_branches", False),
        )
    if args.scenario is not None:
        from pinftc.scenario import warn_never_active

        sf = load_scenario_file(
            args.scenario,
            robot=args.robot,
            package_dirs=args.package_dir or None,
            duration=args.duration,
            allow_python=args.allow_python,
            validate=None if validate else False,
            locked_joints=robot.locked_joints if robot is not None else None,
        )
        scenario = sf.scenario  # a fault past --duration, say: one warning line each
        warn_never_active(scenario.faults, scenario.detector, float(scenario.duration))
        return sf
    if robot is None:
        raise ParameterError(
            "SCENARIO", None, "a scenario file, or --robot NAME for the default scenario"
        )
    from pinftc.defaults import default_scenario

    kwargs: dict[str, Any] = {} if args.duration is None else {"duration": args.duration}
    if home is not None:
        kwargs["home"] = _home_option(home)
    try:
        scenario = default_scenario(robot, **kwargs)
    except ParameterError as exc:
        if exc.name != "home":
            raise
        raise ParameterError("--home", home, exc.expected) from None
    return ScenarioFile(
        scenario,
        (default_controller_choice("aftsmc", scenario),),
        None,
        f"default scenario for {scenario.robot.name}: sinusoids about home, 30 % loss of "
        "effectiveness on every joint at half time",
    )


def scenario_notes(sf: Any, *, from_file: bool) -> list[str]:
    """What a run has and has not, said before it starts (docs/scenario-format.md, "Defaults").

    One rule: a scenario file has the faults and torque limits it writes, none otherwise
    (the reference, initial state, nominal model and gains take the arm's defaults);
    ``pinftc run --robot ARM`` without a file runs the default scenario, which has a fault
    and the URDF limits. The notes name what the file left out, or what the default added.
    """
    scenario = sf.scenario
    if not from_file:
        onsets = ", ".join(f"{f.onset:g}" for f in scenario.faults)
        parts = [f"{len(scenario.faults)} fault(s) (onset {onsets} s)" if onsets else "no fault"]
        parts.append("URDF torque limits" if scenario.saturation == "urdf" else "no torque limits")
        return [
            f"default scenario for {scenario.robot.name}: {' and '.join(parts)} "
            f"({sf.description.split(': ', 1)[-1]}); a scenario file has only what it writes"
        ]
    missing = []
    if not scenario.faults:
        missing.append("no [[faults]]: the run is fault-free")
    if scenario.saturation is None:
        missing.append("saturation = none: torques are not clipped")
    if not missing:
        return []
    name = sf.source.name if sf.source is not None else scenario.name
    return [
        f"{name}: {'; '.join(missing)} (a scenario file has only the faults and limits it "
        "writes; pinftc run --robot ARM without a file adds a fault and the URDF limits)"
    ]


def _home_option(text: str) -> str | list[float]:
    """``--home``: ``"middle"``, comma-separated angles [rad], or a keyframe name."""
    if text == "middle":
        return text
    parts = [x for x in re.split(r"[,\s]+", text.strip()) if x]
    try:
        return [float(x) for x in parts] if parts else text
    except ValueError:
        return text  # a keyframe name (default_scenario lists the file's keyframes)


def with_plant(sf: Any, kind: str | None) -> Any:
    """``sf`` on the plant ``kind`` (``--plant``; None keeps the file's ``[plant]``).

    The file's MuJoCo options stay with ``mujoco`` and are dropped with ``pinocchio``.

    Raises:
        ParameterError: the MuJoCo plant on a scenario in continuous mode or with an
            integrator MuJoCo does not have.
    """
    from pinftc.plants import PlantChoice

    if kind is None or kind == sf.plant.kind:
        return sf
    if kind == "pinocchio":
        return replace(sf, plant=PlantChoice())
    plant = PlantChoice(kind, sf.plant.options)
    plant.check(sf.scenario)
    return replace(sf, plant=plant)


def run(args: argparse.Namespace, *, stream: TextIO | None = None) -> tuple[Path, list[RunOutcome]]:
    """Do the work of ``pinftc run``; return the run folder and the outcomes."""
    from pinftc.output import default_output_dir

    err = stream if stream is not None else sys.stderr
    sf = _load(args)
    sf = with_plant(sf, getattr(args, "plant", None))
    if not args.quiet:
        for note in scenario_notes(sf, from_file=args.scenario is not None):
            err.write(f"pinftc run: note: {note}\n")
    scenario = sf.scenario
    names = list(dict.fromkeys(args.controller or [c.name for c in sf.controllers]))
    choices = [sf.controller(n) for n in names]  # unknown names raise, listing valid ones
    sf = replace(sf, controllers=tuple(choices))
    target = (
        Path(args.out) if args.out else default_output_dir(f"pinftc-run-{_slug(scenario.name)}")
    )
    return write_run_folder(
        target,
        sf,
        force=args.force,
        plot=args.plot,
        html=args.html,
        quiet=args.quiet,
        stream=err,
    )


def write_run_folder(
    target: Path,
    sf: Any,
    *,
    force: bool = False,
    plot: bool = False,
    html: bool = True,
    quiet: bool = False,
    stream: TextIO | None = None,
) -> tuple[Path, list[RunOutcome]]:
    """Simulate ``sf.scenario`` under each of ``sf.controllers`` into a run folder.

    Also used by ``pinftc campaign replay`` (one campaign run's full folder).

    Args:
        target: The run folder (written all-or-nothing).
        sf: A :class:`~pinftc.scenario_file.ScenarioFile` whose controllers are the runs.
        force: Replace a non-empty folder.
        plot: Also write figures.
        html: Write the playback pages.
        quiet: No progress on ``stream``.
        stream: Where progress goes (default stderr).
    """
    from pinftc.output import package_versions, staged_output
    from pinftc.result import atomic_write_text
    from pinftc.simulator import simulate

    err = stream if stream is not None else sys.stderr
    scenario = sf.scenario
    outcomes: list[RunOutcome] = []
    notes: list[str] = []
    with staged_output(target, force=force) as stage:
        for choice in sf.controllers:
            controller = choice.build(scenario.nominal)
            progress = None if quiet else _progress_printer(choice.name, err)
            start = time.perf_counter()
            try:
                result = simulate(scenario, controller, progress=progress, plant=sf.plant)
            except DivergenceError as exc:
                result = exc.result
                if err.isatty() and not quiet:
                    err.write("\n")
                err.write(f"pinftc run: {choice.name}: {exc}\n")
            except PinftcError:
                raise
            except Exception as exc:  # e.g. a user entry point failing mid-run
                raise PinftcError(
                    f"{choice.name}: the simulation failed: {type(exc).__name__}: {exc}"
                ) from exc
            wall = time.perf_counter() - start
            values = result.metrics().values
            outcomes.append(RunOutcome(choice.name, result, dict(values), wall))
            result.save(stage / "runs" / choice.name)
        metrics = {
            o.controller: {k: _json_value(v) for k, v in o.metrics.items()} for o in outcomes
        }
        atomic_write_text(
            stage / "metrics.json", json.dumps(metrics, indent=2, allow_nan=False) + "\n"
        )
        atomic_write_text(
            stage / "scenario.json", json.dumps(sf.to_dict(), indent=2, allow_nan=False) + "\n"
        )
        atomic_write_text(stage / "versions.json", json.dumps(package_versions(), indent=2) + "\n")
        if plot:
            results = {o.controller: o.result for o in outcomes}
            _write_figures(results, stage / "figures", scenario.name, sf.description)
        if html:
            for o in outcomes:
                note = _record_html(
                    o.result, stage / "viewer" / f"{o.controller}.html", scenario.robot
                )
                if note:
                    notes.append(note)
                    break  # the same reason holds for every controller
    for note in notes:
        warnings.warn(note, PinftcWarning, stacklevel=2)
    return target.resolve(), outcomes


def main(args: argparse.Namespace) -> int:
    """Run, print the table and where the folder is; the exit code of :func:`exit_code`."""

    def show(
        message: Warning | str,
        category: type[Warning],
        filename: str,
        lineno: int,
        file: TextIO | None = None,
        line: str | None = None,
    ) -> None:
        sys.stderr.write(f"pinftc run: warning: {message}\n")

    with warnings.catch_warnings():
        warnings.simplefilter("always", PinftcWarning)
        warnings.showwarning = show
        folder, outcomes = run(args)
    print(format_table(outcomes))
    check = outcomes[0].result.feasibility if outcomes else {}
    if check:  # the scenario's, the same for every controller (S26)
        print(f"\n{check['summary']}")
    print(f"\nrun folder: {folder}")
    return exit_code([o.result.outcome().kind for o in outcomes], no_fail=args.no_fail)


def exit_code(kinds: Sequence[str], *, no_fail: bool = False) -> int:
    """1 if a run diverged, else 3 if one ended degraded or not converged, else 0.

    Always 0 with ``no_fail``.
    """
    if no_fail:
        return 0
    if "diverged" in kinds:
        return 1
    return 3 if "degraded" in kinds or "not_converged" in kinds else 0
