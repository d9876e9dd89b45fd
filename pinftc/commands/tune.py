"""``pinftc tune``: search a controller's gains under a budget (pinftc.tuning)."""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path
from typing import Any

HELP = "search a controller's gains under a torque/chattering budget (Optuna TPE, resumable)"
DESCRIPTION = """\
Search the gains a controller declares (log-scale ranges next to its gains class) on one
scenario or several, or on a campaign file's runs (the gains must then hold on all of
them), with Optuna's TPE sampler,
seeded. A trial is feasible when, in every scenario, peak |tau_i| stays within joint i's
effort limit, the chattering index within a cap (default 2x the starting gains'), and the
run's outcome is recovered (|e1| in the band over the last metrics window). Among
feasible trials the score, the geometric mean over scenarios of
t_conv_e1 * max(post-fault peak |e1|, 1e-4 rad) / 1e-4 rad, is minimised. Writes
DIR/best.toml (a [controllers.NAME] snippet for scenario files), DIR/pareto.png,
DIR/trials.csv, DIR/summary.json and the study DIR/study.db: rerunning the same command
resumes a search that was interrupted, and a larger --trials extends it. DIR must be new,
empty or an earlier pinftc tune's folder: other files are never overwritten. Exits 0 even when
no trial meets the budget (best.toml then says INFEASIBLE); 1 when the Dask cluster is lost
(no worker for too long, or no scheduler: the finished trials are kept, rerun to resume)."""
EPILOG = """\
examples:
  pinftc tune paper-two-link --controller ref25 --out tune-ref25
  pinftc tune paper-two-link --controller aftsmc --trials 200 --workers 2 --out t
  pinftc tune a.toml b.toml --controller smc --budget chattering=2000 --out t
  pinftc tune paper-faults --controller ref27 --dask local --workers 2 --out t   # a campaign
  pinftc tune panda-fault --controller ctc --budget effort=80,80,80,80,10,10,10 --out t
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``pinftc tune``."""
    parser.add_argument(
        "scenarios",
        nargs="+",
        metavar="SCENARIO|CAMPAIGN",
        help="scenario file(s) or shipped name(s), or a campaign file (every scenario of its "
        "runs for the controller); several: the gains must hold on all",
    )
    parser.add_argument(
        "--controller",
        required=True,
        metavar="NAME",
        help="controller to tune: built in or an installed plugin's (its gains' search_space)",
    )
    parser.add_argument("--out", required=True, metavar="DIR", help="output folder (resumed)")
    parser.add_argument(
        "--trials", type=int, default=100, metavar="N", help="completed trials (default: 100)"
    )
    parser.add_argument("--seed", type=int, default=0, help="sampler seed (default: 0)")
    parser.add_argument(
        "--budget",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="effort=urdf|N,N,.. (N m), chattering=CAP (N m/s) or FACTORx (default 2x the "
        "starting gains'), band=RAD (default: the scenario's band_e1); repeatable",
    )
    parser.add_argument(
        "--workers",
        "-j",
        type=int,
        default=1,
        metavar="N",
        help="worker processes running trials (default 1: in this process); with --dask "
        "local, the LocalCluster's size",
    )
    parser.add_argument(
        "--dask",
        metavar="ADDRESS",
        help="run trials on a dask.distributed scheduler (tcp://host:8786) or 'local' "
        "(a LocalCluster on 127.0.0.1), as pinftc campaign does",
    )
    parser.add_argument(
        "--duration", type=float, metavar="S", help="replace the scenarios' run length [s]"
    )
    parser.add_argument(
        "--plant",
        choices=("pinocchio", "mujoco"),
        help="run every trial on this plant (default: each scenario's [plant]; MuJoCo needs "
        "sampled mode and rk4/euler)",
    )
    parser.add_argument("--no-figure", action="store_true", help="do not draw pareto.png")


def main(args: argparse.Namespace) -> int:
    """Run the search; print the best trial and where it went."""
    from pinftc.errors import ClusterLostError, ParameterError
    from pinftc.scenario_file import load_scenario_file
    from pinftc.tuning import Budget, is_campaign, tune

    budget = Budget.parse(args.budget)
    files: list[Any] = []
    for item in args.scenarios:
        if is_campaign(item):
            if args.duration is not None:
                raise ParameterError(
                    "--duration",
                    args.duration,
                    "no --duration with a campaign (set it in the file)",
                )
            files.append(item)  # tune() resolves its runs
        else:
            files.append(load_scenario_file(item, duration=args.duration))
    command = "pinftc tune " + " ".join(shlex.quote(a) for a in sys.argv[2:])
    try:
        result = tune(
            files,
            args.controller,
            trials=args.trials,
            budget=budget,
            seed=args.seed,
            out=args.out,
            workers=args.workers,
            dask=args.dask,
            figure=not args.no_figure,
            command=command,
            progress=lambda line: print(line, file=sys.stderr, flush=True),
            plant=args.plant,
        )
    except ClusterLostError as exc:  # not bad input (2): the cluster went away
        print(f"pinftc tune: error: {exc}", file=sys.stderr)
        return 1
    verdict = (
        f"feasible ({result.n_feasible} of {result.trials} trials meet the budget)"
        if result.feasible
        else "INFEASIBLE: no trial meets the budget; best.toml holds the least-violating trial"
    )
    print(f"best: trial {result.trial} of {result.trials}, score {result.score:.4g} s, {verdict}")
    print(f"budget: {result.budget.describe()}")
    print(f"wrote {Path(args.out).resolve() / 'best.toml'}")
    return 0
