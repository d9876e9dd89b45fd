"""The campaign report: ``DIR/report.md`` and ``DIR/figures/``.

Sections: outcomes per controller; recovery rate per controller × fault kind; per
controller a heatmap of the post-fault error over the two axes with the most levels (worst
case over the other axes, cells outside the band marked); the 10 worst runs with their
replay command; a 3-D playback page of the worst run per controller; the campaign file and
package versions. Axes with one level are not plotted.

Runs whose scenario the torque-feasibility check ((S26), :mod:`pinftc.feasibility`) found
infeasible are counted apart in the recovery table and marked in the worst-runs list: no
controller can hold such a reference, so their failures are not controller failures.

The error plotted is each run's ``final_error``: max_i max |e1_i| over the judging window
(the last ``criteria.hold`` seconds, :mod:`pinftc.outcome`), the quantity the band is
compared against.
"""

from __future__ import annotations

import io
import json
import math
import os
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from pinftc.campaign.runs import RunSpec
from pinftc.outcome import OUTCOMES
from pinftc.result import atomic_write_bytes, atomic_write_text

__all__ = ["INFEASIBLE_NOTE", "fault_kind", "heatmap_axes", "worst_runs", "write_report"]

_SEVERITY = {kind: i for i, kind in enumerate(OUTCOMES)}
_FAILURES = ("degraded", "diverged")

INFEASIBLE_NOTE = "infeasible: no controller can hold it"
"""How the report marks a run whose scenario the check (S26) found infeasible."""


def _margin(row: Any) -> str:
    """The worst joint and margin of an infeasible run's row."""
    margin, pct = row.get("feasibility_margin", math.nan), row.get("feasibility_margin_pct")
    text = f"joint {row.get('feasibility_joint', '?')} margin {margin:.3g} N m"
    return text + (f", {pct:.3g} %" if pct is not None and math.isfinite(pct) else "")


def fault_kind(run: RunSpec) -> str:
    """The run's fault kinds joined by ``+`` (``none`` without a fault)."""
    kinds = sorted({f.get("kind", "?") for f in run.scenario.get("faults", [])})
    return "+".join(kinds) or "none"


def heatmap_axes(runs: Sequence[RunSpec], axes: Sequence[str]) -> list[str]:
    """Up to two axes (not ``controller``) with the most distinct levels, at least two each."""
    counts = []
    for i, axis in enumerate(axes):
        if axis == "controller":
            continue
        levels = {json.dumps(r.levels.get(axis), sort_keys=True) for r in runs}
        if len(levels) > 1:
            counts.append((-len(levels), i, axis))
    return [axis for _, _, axis in sorted(counts)[:2]]


def worst_runs(runs: Sequence[RunSpec], rows: dict[str, Any], n: int = 10) -> list[RunSpec]:
    """The ``n`` worst finished runs: by outcome (error first), then by final error."""
    done = [r for r in runs if r.key in rows]

    def badness(run: RunSpec) -> tuple[int, float]:
        row = rows[run.key]
        err = row["final_error"]
        return (-_SEVERITY[row["outcome"]], -(err if math.isfinite(err) else math.inf))

    return sorted(done, key=badness)[:n]


def _label(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, list):
        return ",".join(str(v) for v in value)
    return str(value)


def _md(text: Any) -> str:
    """Text from a campaign (its name, a level, a run's message) as one line of Markdown.

    Line breaks and other control characters become spaces, ``|`` is escaped and ``<``
    written as an entity, so the text can neither end its table row or heading and start
    a section of its own, nor be raw HTML.
    """
    flat = re.sub(r"[\x00-\x1f\x7f-\x9f\u2028\u2029]+", " ", str(text))
    return flat.replace("|", "\\|").replace("<", "&lt;")


def _code(text: Any) -> str:
    """``text`` as one Markdown code span, whatever backticks it holds (CommonMark)."""
    flat = re.sub(r"[\x00-\x1f\x7f-\x9f\u2028\u2029]+", " ", str(text)).replace("|", "\\|")
    ticks = "`" * (max((len(m) for m in re.findall(r"`+", flat)), default=0) + 1)
    pad = " " if flat.startswith("`") or flat.endswith("`") else ""
    return f"{ticks}{pad}{flat}{pad}{ticks}"


def _fence(text: str) -> str:
    """A code fence longer than any backtick run of ``text``, so the text cannot close it."""
    return "`" * max(3, max((len(m) for m in re.findall(r"`+", text)), default=0) + 1)


def _sort_levels(values: list[Any]) -> list[Any]:
    if all(isinstance(v, (int, float)) for v in values):
        return sorted(values)
    return values


def _heatmap(
    runs: Sequence[RunSpec],
    rows: dict[str, Any],
    axes: list[str],
    controller: str,
    band: float,
    path: Path,
) -> Path | None:
    from matplotlib import colors
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    mine = [r for r in runs if r.controller == controller and r.key in rows]
    if not mine:
        return None
    y_axis = axes[0]
    x_axis = axes[1] if len(axes) > 1 else None
    ys = _sort_levels(_unique([r.levels.get(y_axis) for r in mine]))
    xs = _sort_levels(_unique([r.levels.get(x_axis) for r in mine])) if x_axis else [None]
    grid = np.full((len(ys), len(xs)), np.nan)
    for r in mine:
        err = rows[r.key]["final_error"]
        if rows[r.key]["outcome"] == "diverged":
            err = math.inf
        i = _index(ys, r.levels.get(y_axis))
        j = _index(xs, r.levels.get(x_axis)) if x_axis else 0
        if math.isfinite(err) or math.isinf(err):
            grid[i, j] = err if np.isnan(grid[i, j]) else max(grid[i, j], err)
    finite = grid[np.isfinite(grid)]
    # Room for the longest y label (a joint list): else constrained layout collapses the axes.
    label_width = 0.08 * max((len(_label(v)) for v in ys), default=0)
    fig = Figure(
        figsize=(1.6 + label_width + 0.9 * len(xs), 1.4 + 0.45 * len(ys)),
        dpi=110,
        layout="constrained",
    )
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    low = min(float(finite.min()) if finite.size else band, band) * 0.5
    high = max(float(finite.max()) if finite.size else band, band) * 2.0
    shown = np.where(np.isinf(grid), high, grid)
    norm = colors.LogNorm(vmin=max(low, 1e-12), vmax=max(high, 1e-11))
    image = ax.imshow(np.ma.masked_invalid(shown), cmap="viridis", norm=norm, aspect="auto")
    for i in range(len(ys)):
        for j in range(len(xs)):
            value = grid[i, j]
            if np.isnan(value):
                text = "error"
            elif np.isinf(value):
                text = "div"
            else:
                text = f"{value:.2g}"
            outside = not (value <= band)
            ax.text(
                j,
                i,
                text + (" ✗" if outside else ""),
                ha="center",
                va="center",
                fontsize=7,
                color="white" if outside else "black",
                fontweight="bold" if outside else "normal",
            )
    ax.set_yticks(range(len(ys)), [_label(v) for v in ys])
    ax.set_ylabel(y_axis)
    if x_axis:
        ax.set_xticks(range(len(xs)), [_label(v) for v in xs])
        ax.set_xlabel(x_axis)
    else:
        ax.set_xticks([])
    bar = fig.colorbar(image, ax=ax)
    bar.ax.axhline(band, color="red", linewidth=2)
    bar.set_label(f"max |e1| final window [rad]; red line: band {band:g}")
    ax.set_title(f"{controller}: worst case over other axes (✗ outside the band)", fontsize=9)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", metadata={"Software": None})
    atomic_write_bytes(path, buf.getvalue())
    return path


def _unique(values: list[Any]) -> list[Any]:
    seen: dict[str, Any] = {}
    for v in values:
        seen.setdefault(json.dumps(v, sort_keys=True), v)
    return list(seen.values())


def _index(levels: list[Any], value: Any) -> int:
    text = json.dumps(value, sort_keys=True)
    return next(i for i, v in enumerate(levels) if json.dumps(v, sort_keys=True) == text)


def _playback(
    run: RunSpec, path: Path, package_dirs: Sequence[str | os.PathLike[str]], result_dir: Path
) -> str:
    """Re-simulate ``run`` and record its playback page; a note on failure ("" if written).

    The page's meshes follow the stored-folder rule (:func:`pinftc.grants.stored_grants`):
    the run's stored package dirs serve only inside ``result_dir`` or ``package_dirs``.
    """
    from pinftc.commands.run import _record_html
    from pinftc.viewer.scene import robot_for

    try:
        scenario, controller = run.build()
        from pinftc.simulator import simulate

        result = simulate(scenario, controller, raise_on_divergence=False)
        robot = robot_for(result, package_dirs, result_dir=result_dir)
    except Exception as exc:  # the worst run may be one that fails
        return f"cannot replay {run.key}: {type(exc).__name__}: {exc}"
    return _record_html(result, path, robot)


def write_report(
    result: Any, *, html: bool = True, package_dirs: Sequence[str | os.PathLike[str]] = ()
) -> Path:
    """Write ``report.md`` and ``figures/`` into the campaign folder of ``result``.

    Args:
        result: A :class:`~pinftc.campaign.coordinator.CampaignResult`.
        html: Also write the playback pages (a re-simulation per controller).
        package_dirs: Your grants for the pages' meshes. The runs' stored package dirs
            serve only inside the campaign folder, these, or (for a campaign that ran here
            from a file) the base scenario's folder tree, which the file's checks already
            confined them to (docs/campaign-format.md, "Trust").

    Returns:
        The report's path.
    """
    folder = Path(result.directory)
    figures = folder / "figures"
    spec = getattr(result, "spec", None)
    own = [spec.base_source.parent] if spec is not None and spec.base_source else []
    grants = [*package_dirs, *own]
    runs: list[RunSpec] = result.runs
    rows: dict[str, Any] = result.rows
    meta = result.meta
    axes: list[str] = list(meta.get("axes", []))
    controllers = list(dict.fromkeys(r.controller for r in runs))
    band = float((runs[0].scenario.get("criteria") or {}).get("band", 0.01)) if runs else 0.01
    hold = float((runs[0].scenario.get("criteria") or {}).get("hold", 1.0)) if runs else 1.0
    lines = [f"# Campaign {_md(meta.get('name', ''))}", ""]
    finished = sum(1 for r in runs if r.key in rows)
    lines += [
        f"{finished} of {len(runs)} runs finished. Outcome criteria: band {band:g} rad over "
        f"the last {hold:g} s (recovered: max |e1| <= band throughout that window; "
        "docs/scenario-format.md, [criteria]).",
        "",
        "## Outcomes per controller",
        "",
        "| controller | " + " | ".join(OUTCOMES) + " |",
        "|---|" + "---|" * len(OUTCOMES),
    ]
    for c in controllers:
        mine = [rows[r.key]["outcome"] for r in runs if r.controller == c and r.key in rows]
        lines.append(f"| {_md(c)} | " + " | ".join(str(mine.count(k)) for k in OUTCOMES) + " |")
    kinds = list(dict.fromkeys(fault_kind(r) for r in runs))
    lines += [
        "",
        "## Recovery rate per controller and fault kind",
        "",
        "| controller | " + " | ".join(_md(k) for k in kinds) + " |",
        "|---|" + "---|" * len(kinds),
    ]
    for c in controllers:
        cells = []
        for k in kinds:
            mine = [
                rows[r.key]["outcome"]
                for r in runs
                if r.controller == c and fault_kind(r) == k and r.key in rows
            ]
            rec = mine.count("recovered")
            infeasible = sum(
                1
                for r in runs
                if r.controller == c
                and fault_kind(r) == k
                and r.key in rows
                and rows[r.key]["outcome"] in _FAILURES
                and rows[r.key].get("feasible") is False
            )
            note = f"; {infeasible} infeasible" if infeasible else ""
            cells.append(
                f"{rec}/{len(mine)} ({100 * rec / len(mine):.0f} %{note})" if mine else "-"
            )
        lines.append(f"| {_md(c)} | " + " | ".join(cells) + " |")
    failed = [rows[r.key] for r in runs if r.key in rows and rows[r.key]["outcome"] in _FAILURES]
    if not failed:
        note = "No run failed (degraded or diverged)."
    elif any(row.get("feasible") is False for row in failed):
        note = (
            "'n infeasible' in a cell: of its failed (degraded or diverged) runs, those whose "
            "scenario the torque-feasibility check (S26) found infeasible; no controller can "
            "hold them, so they are not controller failures."
        )
    else:
        unchecked = sum(1 for row in failed if row.get("feasible") is None)
        note = (
            "No failed (degraded or diverged) run is infeasible by the torque-feasibility "
            "check (S26)"
            + (f" ({unchecked} could not be checked)" if unchecked else "")
            + ": these failures are the controllers'."
        )
    lines += ["", note]

    plotted = heatmap_axes(runs, axes)
    lines += ["", "## Post-fault error", ""]
    if not plotted:
        lines.append("No axis has more than one level: nothing to plot.")
    else:
        lines += [
            f"Max |e1| over the final {hold:g} s window [rad] over {' × '.join(plotted)}, worst "
            "case over the other axes; ✗ marks cells outside the band, 'div' diverged runs, "
            "'error' runs that raised. Axes with one level are not plotted.",
            "",
        ]
        for c in controllers:
            path = _heatmap(runs, rows, plotted, c, band, figures / f"heatmap-{c}.png")
            if path is not None:
                lines += [f"![{c}](figures/{path.name})", ""]

    worst = worst_runs(runs, rows)
    lines += [
        "## The 10 worst runs",
        "",
        "| key | controller | levels | outcome | final error [rad] | replay |",
        "|---|---|---|---|---|---|",
    ]
    for r in worst:
        row = rows[r.key]
        levels = _md("; ".join(f"{k} = {_label(v)}" for k, v in r.levels.items()))
        err = row["final_error"]
        note = f" ({_md(row['message'])})" if row["message"] else ""
        if row.get("feasible") is False:
            note += f" — {INFEASIBLE_NOTE} ({_md(_margin(row))})"
        lines.append(
            f"| `{r.key}` | {_md(r.controller)} | {levels} | {row['outcome']}{note} | "
            f"{err:.3g} | {_code(f'pinftc campaign replay {folder} {r.key}')} |"
        )
    campaign_text = str(meta.get("campaign", "")).rstrip()
    fence = _fence(campaign_text)
    if html:
        lines += ["", "## Playback of the worst run per controller", ""]
        for c in controllers:
            candidates = [r for r in worst_runs(runs, rows, len(runs)) if r.controller == c]
            candidates = [r for r in candidates if rows[r.key]["outcome"] != "error"]
            if not candidates:
                continue
            page = figures / f"worst-{c}.html"
            note = _playback(candidates[0], page, grants, folder)
            lines.append(
                f"- {c}: {note}" if note else f"- {c}: [`{candidates[0].key}`](figures/{page.name})"
            )
    lines += [
        "",
        "## Campaign file",
        "",
        fence + "toml",
        campaign_text,
        fence,
        "",
        "## Versions",
        "",
        *(f"- {_md(k)}: {_md(v)}" for k, v in (meta.get("versions") or {}).items()),
        "",
    ]
    path = folder / "report.md"
    atomic_write_text(path, "\n".join(lines))
    return path
