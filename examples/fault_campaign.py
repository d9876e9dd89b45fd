"""A fault campaign: where does fault tolerance hold, and against which alternative?

One run answers "does the controller ride through *this* fault?". A campaign asks the
reviewer's question instead: across which joints and severities does it hold? This one
takes the paper's two-link arm (docs/method.md section 7) and sweeps a loss of
effectiveness (S2, S3) over the faulty joint set and its severity κ, for the proposed
AFTSMC and computed torque (S21), each with its default gains. Every run gets an outcome
from stated criteria (``recovered``: ``max |e1|`` within 0.01 rad over the last second of the
run), and the campaign folder (``--out``) keeps every finished run in SQLite, so rerunning
the script with the same ``--out`` resumes instead of starting over. The command line does
the same with ``pinftc campaign FILE --out DIR`` (docs/campaign-format.md).

The printed table counts outcomes per controller; the campaign's ``report.md`` goes into
the campaign folder, and ``--plot DIR`` copies its figures there: per controller, a heatmap
of the final-window error over joint set × κ, with the band marked.

    python examples/fault_campaign.py
    python examples/fault_campaign.py --duration 6 --out sweep --plot figures
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
from pathlib import Path

import pinftc
from pinftc.campaign.executors import SerialExecutor
from pinftc.campaign.report import write_report


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=8.0, help="simulated time [s]")
    parser.add_argument("--out", metavar="DIR", help="campaign folder (default: a new temp one)")
    parser.add_argument("--plot", metavar="DIR", help="copy the report's figures (PNG) to DIR")
    args = parser.parse_args()

    onset = round(args.duration / 2, 3)
    hold = min(1.0, round(args.duration / 4, 3))
    campaign = pinftc.Campaign.from_dict(
        {
            "name": "two-link-joint-sweep",
            "base": "paper-two-link",
            "duration": args.duration,
            "controllers": ["aftsmc", "ctc"],
            "axes": {
                "fault.joints": [["joint1"], ["joint2"], "all"],
                "fault.kappa": [0.1, 0.5, 0.9],
                "fault.onset": [onset],
            },
            "criteria": {"band": 0.01, "hold": hold},
        }
    )
    print(f"{len(campaign.runs())} runs: 3 joint sets x 3 severities x 2 controllers")
    folder = Path(args.out) if args.out else Path(tempfile.mkdtemp()) / "campaign"
    with SerialExecutor() as executor:  # one process; the CLI defaults to one worker per core
        result = campaign.run(folder, executor=executor)

    table = result.table
    counts = table.groupby(["controller", "outcome"]).size().unstack(fill_value=0)
    print(counts.to_string())
    worst = table.sort_values("post_fault_peak_e1", ascending=False).iloc[0]
    print(
        f"largest post-fault peak |e1|: {worst['post_fault_peak_e1']:.3g} rad "
        f"({worst['controller']}, joints {worst['fault.joints']}, kappa {worst['fault.kappa']})"
    )
    report = write_report(result, html=False)
    print(f"report: {report.name} and {len(list(folder.glob('figures/*.png')))} figures")
    if args.plot:
        for png in sorted(folder.glob("figures/*.png")):
            shutil.copy(png, Path(args.plot) / png.name)


if __name__ == "__main__":
    main()
