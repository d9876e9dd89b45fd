"""``pinftc campaign``: run a fault-tolerance campaign; ``pinftc campaign replay``: one run.

The campaign folder::

    DIR/campaign.sqlite     every finished run (resume: rerun the same command)
    DIR/runs.parquet        the table, one row per run (also runs.csv)
    DIR/report.md           recovery rates, heatmaps, worst runs (figures/ beside it)
"""

from __future__ import annotations

import argparse
import math
import os
import re
import sys
import time
import warnings
from collections import Counter
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, TextIO

from pinftc.campaign.executors import DEFAULT_WORKER_TIMEOUT
from pinftc.errors import ClusterLostError, ParameterError, PinftcWarning

HELP = "run a fault-tolerance campaign (faults x joints x severities x controllers), resumable"
DESCRIPTION = (
    "Run every point of a campaign file (a base scenario plus axes, docs/campaign-format.md, "
    "or the name of a shipped campaign) on local worker processes or a Dask cluster, record "
    "each finished run in DIR/campaign.sqlite, and write DIR/runs.parquet, DIR/runs.csv and "
    "DIR/report.md. Rerunning the same command on the same DIR runs only what is missing. "
    "`pinftc campaign replay DIR KEY` writes one run's full folder (arrays, plots, playback)."
)
EPILOG = """examples:
  pinftc campaign paper-faults --out faults          # a shipped campaign, local processes
  pinftc campaign panda-single-joint --out panda --workers 2
  pinftc campaign my-campaign.toml --out sweep --dask local        # a Dask LocalCluster
  pinftc campaign my-campaign.toml --out sweep --dask tcp://10.0.0.5:8786
  pinftc campaign replay faults 1cb30470020ee606     # one run: arrays, figures, 3-D page
A shipped campaign name always means the shipped file; write ./NAME for a file of yours.

exit codes: 0 every run recorded (whatever the outcomes: they are data), 1 stopped before
that because the Dask cluster was lost (no worker for --worker-timeout seconds, or no
scheduler) or cannot be reached, 2 bad campaign file, options or output folder, 130/143
interrupted (finished runs are kept in every case: rerun to resume)
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``pinftc campaign``."""
    parser.add_argument(
        "target", metavar="FILE", help="campaign file or shipped campaign name; or 'replay'"
    )
    parser.add_argument("rest", nargs="*", metavar="DIR KEY", help="with replay: folder and key")
    parser.add_argument(
        "--out", "-o", metavar="DIR", help="campaign folder (default ./pinftc-campaign-NAME)"
    )
    parser.add_argument(
        "--workers", "-j", type=int, metavar="N", help="worker processes (default: cores)"
    )
    parser.add_argument(
        "--dask",
        metavar="ADDRESS",
        help="run on a dask.distributed scheduler (tcp://host:8786) or 'local' (LocalCluster)",
    )
    parser.add_argument(
        "--worker-timeout",
        type=float,
        default=DEFAULT_WORKER_TIMEOUT,
        metavar="S",
        help="with --dask: stop (exit 1, finished runs kept) after S seconds with no worker "
        f"connected (default {DEFAULT_WORKER_TIMEOUT:g}); a lost worker's runs go to the others",
    )
    parser.add_argument(
        "--max-in-flight",
        type=int,
        metavar="K",
        help="tasks (a run or a group) submitted at once (default 2 x N)",
    )
    parser.add_argument(
        "--group-size",
        type=int,
        metavar="G",
        help="most runs of one arm per task, run in lockstep by simulate_batch (1: each run "
        "alone; default: the file's [execution] group_size, else 16); rows are the same",
    )
    parser.add_argument(
        "--package-dir",
        action="append",
        default=[],
        metavar="DIR",
        help="grant DIR for the playback pages' meshes (repeatable); the runs' stored "
        "package dirs serve only inside the campaign folder or a granted DIR",
    )
    parser.add_argument("--no-report", action="store_true", help="skip report.md and figures")
    parser.add_argument("--quiet", "-q", action="store_true", help="no progress on stderr")
    parser.add_argument("--force", action="store_true", help="replay: replace the run folder")
    parser.add_argument(
        "--html",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="replay/report: write 3-D playback pages (default: on)",
    )


def cost_group(spec: Any) -> tuple[str, str, str, str]:
    """(controller, arm, mode, plant) of a run spec: runs of one group cost alike.

    A run's cost depends mostly on its law (Refs. [25], [27] take the generic path), its
    arm (dof, links), sampled or continuous mode, and its plant (MuJoCo), far less on fault
    levels; the ETA weighs the remaining runs by their group's measured cost.
    """
    scenario = spec.scenario
    robot = scenario.get("robot")
    arm = str(robot.get("urdf") or robot.get("name") or "") if isinstance(robot, dict) else ""
    mode = scenario.get("mode")
    kind = str(mode.get("kind", "continuous")) if isinstance(mode, dict) else "continuous"
    plant = scenario.get("plant")
    plant_kind = str(plant.get("kind", "pinocchio")) if isinstance(plant, dict) else "pinocchio"
    return str(spec.controller), arm, kind, plant_kind


class CostEta:
    """Time left from the measured cost of finished runs, per :func:`cost_group`.

    Each remaining run is weighed by the mean wall time of this session's finished runs of
    its group (the overall mean for a group with none yet); the sum is divided by the
    measured throughput (summed wall times of finished runs per second of elapsed time,
    about the number of busy workers). With runs of equal cost this is remaining runs over
    the run rate; with runs that differ (a 10x costlier controller, another arm) it does not
    depend on which finished first.

    Args:
        remaining: The run specs not yet finished.
    """

    def __init__(self, remaining: Sequence[Any]) -> None:
        self.left: Counter[tuple[str, str, str, str]] = Counter(map(cost_group, remaining))
        self.cost: dict[tuple[str, str, str, str], list[float]] = {}  # group -> [sum, count]
        self.busy = 0.0  # summed wall time of measured finished runs [s]
        self.measured = 0

    def finished(self, spec: Any, wall_s: float) -> None:
        """Count a finished run and its wall time [s] (NaN: not measured)."""
        group = cost_group(spec)
        if self.left[group] > 0:
            self.left[group] -= 1
        if isinstance(wall_s, (int, float)) and math.isfinite(wall_s) and wall_s >= 0:
            entry = self.cost.setdefault(group, [0.0, 0])
            entry[0] += wall_s
            entry[1] += 1
            self.busy += wall_s
            self.measured += 1

    def eta(self, elapsed: float) -> float:
        """Seconds left after ``elapsed`` seconds of this session (NaN before any measure)."""
        if not self.measured or elapsed <= 0 or self.busy <= 0:
            return math.nan if any(self.left.values()) else 0.0
        overall = self.busy / self.measured
        work = 0.0
        for group, count in self.left.items():
            if count > 0:
                total, n = self.cost.get(group, (0.0, 0))
                work += count * (total / n if n else overall)
        return work / (self.busy / elapsed)


class _ProgressPrinter:
    """Runs done / failed / ETA: a tqdm bar on a terminal, plain lines otherwise.

    Both count the runs already in the store (a resumed campaign starts at them, its
    failures included); the ETA is :class:`CostEta`'s (given ``remaining``: the runs to
    do), else from this session's run rate.
    """

    def __init__(
        self,
        total: int,
        already: int,
        stream: TextIO,
        quiet: bool,
        failed: int = 0,
        remaining: Sequence[Any] | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.stream = stream
        self.quiet = quiet
        self.failed = failed
        self.clock = clock
        self.start = clock()
        self.already = already
        self.last_line = 0.0
        self.costs = CostEta(remaining) if remaining is not None else None
        self.bar: Any = None
        if not quiet and stream.isatty():
            try:
                from tqdm import tqdm
            except ImportError:
                tqdm = None
            if tqdm is not None:
                tqdm = _bar_class(tqdm)
                # A terminal that reports no size (a bare pty, some CI runners) makes
                # tqdm hide the bar (it counts -1 rows): give it 80 x 24 there.
                columns, lines = _terminal_size(stream)
                sized = columns > 0 and lines > 0
                self.bar = tqdm(
                    total=total,
                    initial=already,
                    unit="run",
                    file=stream,
                    dynamic_ncols=sized,
                    ncols=None if sized else columns or 80,
                    nrows=None if sized else lines or 24,
                    postfix={"failed": self.failed},
                )

    def __call__(self, done: int, total: int, spec: Any, record: Any) -> None:
        if self.costs is not None:
            self.costs.finished(spec, record.wall_s)
        if record.outcome == "error":
            self.failed += 1
            if not self.quiet:
                # one line per failure (a message may have several): the log stays greppable
                message = re.sub(r"\s*\n\s*", " ", record.message.strip())
                line = f"pinftc campaign: run {spec.key} failed: {message}"
                if self.bar is not None:
                    self.bar.write(line)
                else:
                    self.stream.write(line + "\n")
        if self.quiet:
            return
        if self.bar is not None:
            # the count first, so the redraw that update() may do shows this run's failure
            self.bar.set_postfix(failed=self.failed, refresh=False)
            left = total - done
            eta = self._eta(done, total, self.clock())
            self.bar.eta_rate = left / eta if left and eta > 0 and math.isfinite(eta) else None
            self.bar.update(1)
            return
        now = self.clock()
        if now - self.last_line < 5.0 and done != total:
            return
        self.last_line = now
        eta = self._eta(done, total, now)
        self.stream.write(
            f"pinftc campaign: {done}/{total} runs done, {self.failed} failed, ETA {eta:.0f} s\n"
        )
        self.stream.flush()

    def _eta(self, done: int, total: int, now: float) -> float:
        elapsed = max(now - self.start, 1e-9)
        if self.costs is not None:
            eta = self.costs.eta(elapsed)
            if math.isfinite(eta):
                return eta  # else no run measured yet (only lost tasks): the run rate
        rate = (done - self.already) / elapsed
        return (total - done) / rate if rate > 0 else float("nan")

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _bar_class(tqdm: Any) -> Any:
    """A tqdm bar whose remaining time is :class:`CostEta`'s (its rate: left / ETA)."""

    class Bar(tqdm):
        eta_rate: float | None = None

        @property
        def format_dict(self) -> dict[str, Any]:
            d: dict[str, Any] = super().format_dict
            if self.eta_rate is not None:
                d["rate"] = self.eta_rate
            return d

    return Bar


def _terminal_size(stream: TextIO) -> tuple[int, int]:
    """(columns, lines) of the terminal ``stream`` writes to; 0 where it reports none."""
    try:
        size = os.get_terminal_size(stream.fileno())
    except (AttributeError, OSError, ValueError):
        return 0, 0
    return size.columns, size.lines


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", text).strip("-") or "campaign"


def run_campaign(args: argparse.Namespace, *, stream: TextIO | None = None) -> Any:
    """Do the work of ``pinftc campaign FILE``; return the CampaignResult."""
    from pinftc.campaign import Campaign
    from pinftc.campaign.executors import make_executor
    from pinftc.campaign.store import Store

    err = stream if stream is not None else sys.stderr
    if args.rest:
        raise ParameterError("arguments", args.rest, "none after FILE (replay takes DIR KEY)")
    if args.workers is not None and args.workers < 1:
        raise ParameterError("--workers", args.workers, "an integer >= 1")
    if args.max_in_flight is not None and args.max_in_flight < 1:
        raise ParameterError("--max-in-flight", args.max_in_flight, "an integer >= 1")
    group_size = args.group_size
    if group_size is not None and group_size < 1:
        raise ParameterError("--group-size", group_size, "an integer >= 1")
    campaign = Campaign.from_file(args.target)
    folder = Path(args.out or f"pinftc-campaign-{_slug(campaign.name)}")
    runs = campaign.runs()
    already = failed = 0
    present: dict[str, str] = {}
    if (folder / "campaign.sqlite").is_file():
        with Store(folder, lock=False) as store:
            present = store.outcomes()
        already = sum(1 for r in runs if r.key in present)
        failed = sum(1 for r in runs if present.get(r.key) == "error")
    if not 0 < args.worker_timeout < float("inf"):
        raise ParameterError("--worker-timeout", args.worker_timeout, "a number of seconds > 0")
    executor = make_executor(args.workers, args.dask, args.worker_timeout)
    if not args.quiet:
        err.write(
            f"pinftc campaign: {campaign.name}: {len(runs)} runs, {already} already in "
            f"{folder}; {executor.describe()}\n"
        )
    todo = [r for r in runs if r.key not in present] if already else runs
    progress = _ProgressPrinter(len(runs), already, err, args.quiet, failed, todo)
    try:
        result = campaign.run(
            folder,
            executor=executor,
            max_in_flight=args.max_in_flight,
            group_size=group_size,
            progress=progress,
        )
    except BaseException:
        progress.close()
        if not args.quiet:
            err.write(f"pinftc campaign: stopped; finished runs are kept in {folder}\n")
        raise
    progress.close()
    executor.close()
    if not args.no_report:
        from pinftc.campaign.report import write_report

        write_report(result, html=args.html, package_dirs=args.package_dir)
    return result


def replay(args: argparse.Namespace) -> Path:
    """``pinftc campaign replay DIR KEY``: the run's full folder (as ``pinftc run`` writes)."""
    from pinftc.campaign.store import Store
    from pinftc.commands.run import write_run_folder
    from pinftc.scenario_dict import scenario_from_dict
    from pinftc.scenario_file import ControllerChoice, ScenarioFile

    if len(args.rest) != 2:
        raise ParameterError("replay", args.rest, "DIR KEY (a campaign folder and a run key)")
    folder, key = Path(args.rest[0]), args.rest[1]
    with Store(folder, lock=False) as store:
        spec = store.spec(key)
    # The store is data (maybe someone else's): its stored package dirs serve meshes only
    # inside DIR or a --package-dir you give (docs/campaign-format.md, "Trust").
    scenario = scenario_from_dict(spec.scenario, package_dirs=args.package_dir, result_dir=folder)
    gains = _stored_gains(spec, folder)
    levels = ", ".join(f"{k} = {v}" for k, v in spec.levels.items())
    sf = ScenarioFile(
        scenario,
        (ControllerChoice(spec.controller, gains, spec.preset),),
        None,
        f"campaign run {spec.key}: {levels}",
        spec.plant,
    )
    target = Path(args.out) if args.out else folder / "replays" / spec.key
    out, outcomes = write_run_folder(
        target, sf, force=args.force, plot=True, html=args.html, quiet=args.quiet
    )
    print(f"run {spec.key} ({spec.controller}; {levels}): {outcomes[0].result.outcome().kind}")
    print(f"run folder: {out}")
    return out


def _stored_gains(spec: Any, folder: Path) -> Any:
    """The gains object of a stored run; a typed error naming the run if they do not fit.

    Raises:
        UnknownControllerError: the run names a controller that is not registered.
        PluginError: it names a plugin that fails to import.
        GainError: its gains are not those of its controller's gains class.
    """
    from pinftc.controllers.registry import controller_class
    from pinftc.errors import GainError

    gains_type = controller_class(spec.controller).gains_type
    with warnings.catch_warnings():  # a preset's own range notes were given when it ran
        warnings.simplefilter("ignore", PinftcWarning)
        try:
            return gains_type(**spec.gains)
        except (TypeError, ValueError) as exc:
            if isinstance(exc, GainError):
                raise
            raise GainError(
                f"run {spec.key} in {folder} gains",
                dict(spec.gains),
                f"the gains of {spec.controller} ({gains_type.__name__}: {exc})",
            ) from None


def main(args: argparse.Namespace) -> int:
    """Run the campaign (0 once every run is recorded) or replay one run."""
    if args.target == "replay":
        replay(args)
        return 0
    try:
        result = run_campaign(args)
    except ClusterLostError as exc:  # not a bad file (2): the runs are fine, the cluster went
        print(f"pinftc campaign: error: {exc}", file=sys.stderr)
        return 1
    counts = ", ".join(f"{n} {k}" for k, n in sorted(result.counts().items()))
    print(f"{len(result.rows)} runs recorded ({counts})")
    print(f"campaign folder: {result.directory.resolve()}")
    return 0 if result.complete else 1
