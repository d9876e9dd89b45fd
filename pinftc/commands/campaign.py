"""``pinftc campaign``: run a fault-tolerance campaign; ``pinftc campaign replay``: one run.

The campaign folder::

    DIR/campaign.sqlite     every finished run (resume: rerun the same command)
    DIR/runs.parquet        the table, one row per run (also runs.csv)
    DIR/report.md           recovery rates, heatmaps, worst runs (figures/ beside it)
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import time
import warnings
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


class _ProgressPrinter:
    """Runs done / failed / ETA: a tqdm bar on a terminal, plain lines otherwise.

    Both count the runs already in the store (a resumed campaign starts at them, its
    failures included); the ETA is from this session's rate.
    """

    def __init__(
        self, total: int, already: int, stream: TextIO, quiet: bool, failed: int = 0
    ) -> None:
        self.stream = stream
        self.quiet = quiet
        self.failed = failed
        self.start = time.monotonic()
        self.already = already
        self.last_line = 0.0
        self.bar: Any = None
        if not quiet and stream.isatty():
            try:
                from tqdm import tqdm
            except ImportError:
                tqdm = None
            if tqdm is not None:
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
            self.bar.update(1)
            return
        now = time.monotonic()
        if now - self.last_line < 5.0 and done != total:
            return
        self.last_line = now
        fresh = done - self.already
        rate = fresh / max(now - self.start, 1e-9)
        eta = (total - done) / rate if rate > 0 else float("nan")
        self.stream.write(
            f"pinftc campaign: {done}/{total} runs done, {self.failed} failed, ETA {eta:.0f} s\n"
        )
        self.stream.flush()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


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
    progress = _ProgressPrinter(len(runs), already, err, args.quiet, failed)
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
    from pinftc.controllers import CONTROLLERS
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
    with warnings.catch_warnings():  # a preset's own range notes were given when it ran
        warnings.simplefilter("ignore", PinftcWarning)
        gains = CONTROLLERS[spec.controller].gains_type(**spec.gains)
    levels = ", ".join(f"{k} = {v}" for k, v in spec.levels.items())
    sf = ScenarioFile(
        scenario,
        (ControllerChoice(spec.controller, gains, spec.preset),),
        None,
        f"campaign run {spec.key}: {levels}",
    )
    target = Path(args.out) if args.out else folder / "replays" / spec.key
    out, outcomes = write_run_folder(
        target, sf, force=args.force, plot=True, html=args.html, quiet=args.quiet
    )
    print(f"run {spec.key} ({spec.controller}; {levels}): {outcomes[0].result.outcome().kind}")
    print(f"run folder: {out}")
    return out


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
