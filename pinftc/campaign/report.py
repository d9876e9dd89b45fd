"""The campaign report: ``DIR/report.md`` and ``DIR/figures/``.

Sections: outcomes per controller; recovery rate per controller × fault kind; recovery
rate against fault severity per controller and kind with Wilson 95 % intervals ((S29),
docs/method.md); per controller, fault kind and joint set the smallest severity at which it
stops recovering among the runs made; per controller a heatmap of the post-fault error over
the two axes with the most levels (worst case over the other axes, cells outside the band
marked, cells holding an infeasible run hatched); for sampled campaigns a scatter plot of
the error against severity coloured by outcome, the band drawn; the 10 worst runs with
their replay command; a 3-D playback page of the worst run per controller; the campaign
file and package versions. Axes with one level are not plotted.

Every figure and table has a bounded size whatever the run count: an axis with more than
:data:`MAX_LEVELS` distinct levels (every random or Sobol ``{ low, high }`` range) is cut
into :data:`QUANTILE_BINS` quantile bins (about equal run counts each, the bins' bounds
written as the labels), or, for levels that are not numbers, its most frequent levels
and "other"; a scatter plot draws at most :data:`MAX_POINTS` runs (an even stride,
stated). The report keeps one small record per run (no arrays, no run spec).

Outcomes are counted apart where they are not the controller's failure after the fault:
``not_converged`` runs (outside the band when the fault struck, (S28)) and failed runs whose
scenario the torque-feasibility check ((S26), :mod:`pinftc.feasibility`) found infeasible (no
controller can hold such a reference). Both are left out of the severity rates and the
"stops recovering" table, and counted in their own columns.

The error plotted is each run's ``final_error``: max_i max |e1_i| over the judging window
(the last ``criteria.hold`` seconds, :mod:`pinftc.outcome`), the quantity the band is
compared against.
"""

from __future__ import annotations

import heapq
import io
import json
import math
import os
import re
from collections import Counter
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pinftc._validation import is_real
from pinftc.campaign.runs import RunSpec
from pinftc.errors import ParameterError
from pinftc.outcome import OUTCOMES
from pinftc.result import atomic_write_bytes, atomic_write_text

__all__ = [
    "INFEASIBLE_NOTE",
    "MAX_LEVELS",
    "MAX_POINTS",
    "MAX_TABLE_ROWS",
    "QUANTILE_BINS",
    "SEVERITY_FIELDS",
    "Z95",
    "fault_kind",
    "fault_severity",
    "heatmap_axes",
    "level_bins",
    "wilson_interval",
    "worst_runs",
    "write_report",
]

_SEVERITY = {kind: i for i, kind in enumerate(OUTCOMES)}
_FAILURES = ("degraded", "diverged")
"""Failures after the fault (the controller's, unless infeasible)."""

INFEASIBLE_NOTE = "infeasible: no controller can hold it"
"""How the report marks a run whose scenario the check (S26) found infeasible."""

MAX_LEVELS = 12
"""An axis with more distinct levels than this is binned in the figures and tables."""

QUANTILE_BINS = 8
"""Bins of a binned numeric axis: quantiles of its levels over the finished runs."""

MAX_POINTS = 20000
"""Most runs drawn in one scatter plot (an even stride over the runs beyond that)."""

MAX_TABLE_ROWS = 100
"""Most rows of the where-recovery-stops table (the rest are counted, runs.csv has all)."""

Z95 = 1.959963984540054
"""The 0.975 quantile of the standard normal: two-sided 95 % intervals (S29)."""

SEVERITY_FIELDS: dict[str, str] = {
    "loss_of_effectiveness": "kappa",
    "bias": "bias",
    "drift": "slope",
    "sensor_bias": "bias",
    "sensor_noise": "std",
}
"""The field whose size is a fault kind's severity (largest |value| over its joints)."""


def wilson_interval(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval of a proportion k/n (S29).

    Args:
        k: Successes, 0 <= k <= n.
        n: Trials, >= 1.
        z: Normal quantile (default :data:`Z95`, 95 % two-sided).

    Returns:
        (low, high), inside [0, 1].

    Raises:
        ParameterError: k, n or z out of range.
    """
    for name, value in (("n", n), ("k", k)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
            raise ParameterError(name, value, "an integer")
    if n < 1:
        raise ParameterError("n", n, "an integer >= 1 (trials)")
    if not 0 <= k <= n:
        raise ParameterError("k", k, f"an integer in [0, n = {n}] (successes)")
    if not (is_real(z) and math.isfinite(z) and z > 0):
        raise ParameterError("z", z, "a finite number > 0")
    p = k / n
    scale = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / scale
    half = z / scale * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    # at k = 0 or n the bound is exactly 0 or 1: no rounding just outside
    low = 0.0 if k == 0 else max(0.0, centre - half)
    high = 1.0 if k == n else min(1.0, centre + half)
    return low, high


def _margin(row: Any) -> str:
    """The worst joint and margin of an infeasible run's row."""
    margin, pct = row.get("feasibility_margin", math.nan), row.get("feasibility_margin_pct")
    text = f"joint {row.get('feasibility_joint', '?')} margin {margin:.3g} N m"
    return text + (f", {pct:.3g} %" if pct is not None and math.isfinite(pct) else "")


def fault_kind(run: RunSpec) -> str:
    """The run's fault kinds joined by ``+`` (``none`` without a fault)."""
    kinds = sorted({f.get("kind", "?") for f in run.scenario.get("faults", [])})
    return "+".join(kinds) or "none"


def _severe_fault(run: RunSpec) -> tuple[Mapping[str, Any], Mapping[str, Any]] | None:
    """The run's first fault with a severity field: (the fault, its inner fault)."""
    for fault in run.scenario.get("faults", []):
        inner = fault.get("fault", fault) if fault.get("kind") == "intermittent" else fault
        if isinstance(inner, Mapping) and inner.get("kind") in SEVERITY_FIELDS:
            return fault, inner
    return None


def fault_severity(run: RunSpec) -> tuple[str, float] | None:
    """The severity of the run's first fault that has one: (field, largest |value|).

    None when no fault of the run has a severity field (:data:`SEVERITY_FIELDS`); an
    intermittent fault's is its inner fault's.
    """
    found = _severe_fault(run)
    if found is None:
        return None
    _, inner = found
    field = SEVERITY_FIELDS[str(inner["kind"])]
    try:
        values = np.abs(np.asarray(inner.get(field, 0.0), dtype=float)).reshape(-1)
    except (TypeError, ValueError):
        return None
    if values.size == 0 or not np.all(np.isfinite(values)):
        return None
    return field, float(np.max(values))


def _fault_joints(run: RunSpec) -> str:
    """The joints of the run's severity fault (``all`` when it has none listed)."""
    found = _severe_fault(run)
    faults = run.scenario.get("faults", [])
    fault = found[0] if found is not None else (faults[0] if faults else None)
    if fault is None:
        return "-"
    joints = fault.get("joints")
    return "all" if joints is None else ",".join(str(j) for j in joints)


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


@dataclass(frozen=True)
class _Entry:
    """What the report keeps of one finished run (no arrays, no run spec)."""

    run: RunSpec
    kind: str
    severity: tuple[str, float] | None
    joints: str
    outcome: str
    final_error: float
    feasible: bool | None
    message: str

    @property
    def infeasible(self) -> bool:
        """A failure (after the fault, or before it) that no controller can avoid (S26)."""
        return self.feasible is False and self.outcome in (*_FAILURES, "not_converged")

    @property
    def counted(self) -> bool:
        """Part of the severity rates: a run the fault and the controller decided."""
        return self.outcome != "error" and self.outcome != "not_converged" and not (self.infeasible)


def _entries(runs: Sequence[RunSpec], rows: Mapping[str, Any]) -> list[_Entry]:
    out = []
    for r in runs:
        row = rows.get(r.key)
        if row is None:
            continue
        out.append(
            _Entry(
                r,
                fault_kind(r),
                fault_severity(r),
                _fault_joints(r),
                str(row["outcome"]),
                float(row["final_error"]),
                row.get("feasible"),
                str(row.get("message", "")),
            )
        )
    return out


def _badness(outcome: str, err: float) -> tuple[int, float]:
    return (-_SEVERITY.get(outcome, len(OUTCOMES)), -(err if math.isfinite(err) else math.inf))


def worst_runs(runs: Sequence[RunSpec], rows: dict[str, Any], n: int = 10) -> list[RunSpec]:
    """The ``n`` worst finished runs: by outcome (error first), then by final error."""
    done = [r for r in runs if r.key in rows]
    return heapq.nsmallest(
        n,
        done,
        key=lambda r: _badness(rows[r.key]["outcome"], rows[r.key]["final_error"]),
    )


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


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def level_bins(values: Sequence[Any]) -> tuple[list[str], Callable[[Any], int], str]:
    """How a figure or table groups one axis: (labels, value -> bin, how it was binned).

    At most :data:`MAX_LEVELS` distinct values: one bin each (numbers sorted). More, all
    numbers: :data:`QUANTILE_BINS` quantile bins over ``values`` (edges at the quantiles,
    each bin ``[low, high)`` and the last closed; equal edges merged). More, not all
    numbers: the ``MAX_LEVELS - 1`` most frequent levels and ``other``.
    """
    distinct: dict[str, Any] = {}
    for v in values:
        distinct.setdefault(json.dumps(v, sort_keys=True), v)
    levels = list(distinct.values())
    if len(levels) <= MAX_LEVELS:
        if all(_is_number(v) for v in levels):
            levels = sorted(levels)
        texts = [json.dumps(v, sort_keys=True) for v in levels]
        where = {t: i for i, t in enumerate(texts)}
        return [_label(v) for v in levels], lambda v: where[json.dumps(v, sort_keys=True)], ""
    if all(_is_number(v) for v in levels):
        data = np.array([float(v) for v in values])
        edges = np.unique(np.quantile(data, np.linspace(0.0, 1.0, QUANTILE_BINS + 1)))
        inner = edges[1:-1]
        labels = [
            f"[{lo:.3g}, {hi:.3g}{']' if i == edges.size - 2 else ')'}"
            for i, (lo, hi) in enumerate(zip(edges[:-1], edges[1:], strict=True))
        ]
        how = f"{len(labels)} quantile bins of its {len(levels)} levels"
        return labels, lambda v: int(np.searchsorted(inner, float(v), side="right")), how
    counts = Counter(json.dumps(v, sort_keys=True) for v in values)
    top = [t for t, _ in counts.most_common(MAX_LEVELS - 1)]
    where = {t: i for i, t in enumerate(top)}
    labels = [_label(distinct[t]) for t in top] + [f"other ({len(levels) - len(top)} levels)"]
    how = f"its {len(top)} most frequent of {len(levels)} levels, the rest as 'other'"
    return labels, lambda v: where.get(json.dumps(v, sort_keys=True), len(top)), how


def _heatmap(
    entries: Sequence[_Entry],
    axes: list[str],
    controller: str,
    band: float,
    path: Path,
) -> tuple[Path | None, list[str]]:
    """One controller's heatmap (at most MAX_LEVELS × MAX_LEVELS cells); how axes were binned."""
    from matplotlib import colors
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch, Rectangle

    mine = [e for e in entries if e.run.controller == controller]
    if not mine:
        return None, []
    y_axis = axes[0]
    x_axis = axes[1] if len(axes) > 1 else None
    ys, y_bin, y_how = level_bins([e.run.levels.get(y_axis) for e in mine])
    if x_axis:
        xs, x_bin, x_how = level_bins([e.run.levels.get(x_axis) for e in mine])
    else:
        xs, x_bin, x_how = [""], (lambda v: 0), ""
    grid = np.full((len(ys), len(xs)), -math.inf)  # worst final error; -inf: no run yet
    worst = np.full((len(ys), len(xs)), -1)  # the worst outcome's rank
    hatched = np.zeros((len(ys), len(xs)), dtype=bool)
    for e in mine:
        i = y_bin(e.run.levels.get(y_axis))
        j = x_bin(e.run.levels.get(x_axis)) if x_axis else 0
        rank = _SEVERITY.get(e.outcome, len(OUTCOMES))
        err = math.inf if e.outcome == "diverged" else e.final_error
        worst[i, j] = max(worst[i, j], rank)
        if not math.isnan(err):
            grid[i, j] = max(grid[i, j], err)
        hatched[i, j] |= e.feasible is False
    finite = grid[np.isfinite(grid)]
    # Room for the longest y label (a joint list): else constrained layout collapses the axes.
    label_width = 0.08 * max((len(str(v)) for v in ys), default=0)
    fig = Figure(
        figsize=(1.6 + label_width + 0.9 * len(xs), 1.6 + 0.45 * len(ys)),
        dpi=110,
        layout="constrained",
    )
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    low = min(float(finite.min()) if finite.size else band, band) * 0.5
    high = max(float(finite.max()) if finite.size else band, band) * 2.0
    shown = np.where(np.isposinf(grid), high, np.where(np.isneginf(grid), np.nan, grid))
    norm = colors.LogNorm(vmin=max(low, 1e-12), vmax=max(high, 1e-11))
    image = ax.imshow(np.ma.masked_invalid(shown), cmap="viridis", norm=norm, aspect="auto")
    labels = {_SEVERITY["error"]: "error", _SEVERITY["diverged"]: "div"}
    for i in range(len(ys)):
        for j in range(len(xs)):
            if worst[i, j] < 0:
                continue
            value = grid[i, j]
            if worst[i, j] in labels:
                text = labels[int(worst[i, j])]
            else:
                text = f"{value:.2g}"
                text += " n/c" if worst[i, j] == _SEVERITY["not_converged"] else ""
            outside = worst[i, j] >= _SEVERITY["error"] or not (value <= band)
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
            if hatched[i, j]:
                ax.add_patch(
                    Rectangle(
                        (j - 0.5, i - 0.5), 1, 1, fill=False, hatch="///", edgecolor="red", lw=0
                    )
                )
    ax.set_yticks(range(len(ys)), ys)
    ax.set_ylabel(y_axis + (" (quantile bins)" if "quantile" in y_how else ""))
    if x_axis:
        ax.set_xticks(
            range(len(xs)), xs, rotation=30 if x_how else 0, ha="right" if x_how else "center"
        )
        ax.set_xlabel(x_axis + (" (quantile bins)" if "quantile" in x_how else ""))
    else:
        ax.set_xticks([])
    if hatched.any():
        fig.legend(  # below everything: constrained layout makes room for it
            handles=[Patch(facecolor="none", edgecolor="red", hatch="///", label=INFEASIBLE_NOTE)],
            loc="outside lower center",
            fontsize=7,
            frameon=False,
        )
    bar = fig.colorbar(image, ax=ax)
    bar.ax.axhline(band, color="red", linewidth=2)
    bar.set_label(f"max |e1| final window [rad]; red line: band {band:g}")
    ax.set_title(f"{controller}: worst case over other axes (✗ outside the band)", fontsize=9)
    _save(fig, path)
    how = [f"{a}: {h}" for a, h in ((y_axis, y_how), (x_axis, x_how)) if a and h]
    return path, how


def _save(fig: Any, path: Path) -> None:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", metadata={"Software": None})
    atomic_write_bytes(path, buf.getvalue())


_COLOURS = {
    "recovered": "tab:green",
    "degraded": "tab:orange",
    "not_converged": "tab:purple",
    "diverged": "tab:red",
    "error": "black",
}


def _scatter(
    entries: Sequence[_Entry], x_axis: str, controller: str, band: float, path: Path
) -> tuple[Path | None, str]:
    """Final error against ``x_axis`` (a severity field or an axis), coloured by outcome."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    def x_of(e: _Entry) -> Any:
        if e.severity is not None and e.severity[0] == x_axis:
            return e.severity[1]
        return e.run.levels.get(x_axis)

    mine = [e for e in entries if e.run.controller == controller and _is_number(x_of(e))]
    if not mine:
        return None, ""
    stride = max(1, math.ceil(len(mine) / MAX_POINTS))
    drawn = mine[::stride]
    finite = [e.final_error for e in drawn if math.isfinite(e.final_error)]
    top = max([band, *finite]) * 3.0
    bottom = max(min([band, *finite]) * 0.3, 1e-12)
    fig = Figure(figsize=(6.4, 3.6), dpi=110, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    for outcome in OUTCOMES:
        for infeasible in (False, True):
            group = [
                e for e in drawn if e.outcome == outcome and (e.feasible is False) == infeasible
            ]
            if not group:
                continue
            ys = [e.final_error if math.isfinite(e.final_error) else top for e in group]
            ax.scatter(
                [float(x_of(e)) for e in group],
                ys,
                s=9,
                marker="x" if infeasible else "o",
                color=_COLOURS[outcome],
                alpha=0.7,
                linewidths=0.8,
                label=f"{outcome}" + (" (infeasible)" if infeasible else ""),
            )
    ax.axhline(band, color="red", linewidth=1.5, label=f"band {band:g} rad")
    ax.set_yscale("log")
    ax.set_ylim(bottom, top * 1.5)
    ax.set_xlabel(x_axis)
    ax.set_ylabel("max |e1| final window [rad]")
    shown = f"{len(drawn)} of {len(mine)} runs" if stride > 1 else f"{len(mine)} runs"
    ax.set_title(f"{controller}: {shown} (no finite error: drawn at the top)", fontsize=9)
    ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.0, 0.5), frameon=False)
    _save(fig, path)
    return path, shown


def _pct(k: int, n: int) -> str:
    low, high = wilson_interval(k, n)
    return f"{100 * k / n:.0f} % [{100 * low:.0f}, {100 * high:.0f}]"


def _severity_lines(entries: Sequence[_Entry], controllers: Sequence[str]) -> list[str]:
    """The recovery-against-severity table and the where-recovery-stops table."""
    groups: dict[tuple[str, str, str], list[_Entry]] = {}
    for e in entries:
        if e.severity is not None:
            groups.setdefault((e.run.controller, e.kind, e.severity[0]), []).append(e)
    varied = {
        g: es for g, es in groups.items() if len({e.severity[1] for e in es if e.severity}) > 1
    }
    lines = ["", "## Recovery against fault severity", ""]
    if not varied:
        return lines + ["No fault kind's severity varies over the runs: nothing to tabulate."]
    lines += [
        "Recovered runs of those the fault and the controller decided (not counted: runs not "
        "converged before the fault, failed runs infeasible by (S26), runs that raised), with "
        "the Wilson 95 % interval (S29) in brackets. Severity: the fault's field below, its "
        "largest |value| over the joints.",
        "",
        "| controller | fault kind | severity | runs | recovered | rate [95 % CI] "
        "| not converged | infeasible | error |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    stops = []
    order = {c: i for i, c in enumerate(controllers)}
    for (c, kind, field), es in sorted(
        varied.items(), key=lambda g: (order.get(g[0][0], 0), g[0][1:])
    ):
        labels, bin_of, how = level_bins([e.severity[1] for e in es if e.severity])
        bins: list[list[_Entry]] = [[] for _ in labels]
        for e in es:
            if e.severity is not None:
                bins[bin_of(e.severity[1])].append(e)
        for label, members in zip(labels, bins, strict=True):
            if not members:
                continue
            counted = [e for e in members if e.counted]
            rec = sum(1 for e in counted if e.outcome == "recovered")
            nc = sum(1 for e in members if e.outcome == "not_converged" and not e.infeasible)
            inf = sum(1 for e in members if e.infeasible)
            err = sum(1 for e in members if e.outcome == "error")
            rate = _pct(rec, len(counted)) if counted else "-"
            lines.append(
                f"| {c} | {kind} | {field} {label} | {len(counted)} | {rec} | {rate} | {nc} "
                f"| {inf} | {err} |"
            )
        if how:
            lines.append(f"| | | ({field}: {how}) | | | | | | |")
        by_joints: dict[str, list[_Entry]] = {}
        for e in es:
            if e.counted:
                by_joints.setdefault(e.joints, []).append(e)
        for joints, members in by_joints.items():
            failed = [e.severity[1] for e in members if e.severity and e.outcome in _FAILURES]
            first = min(failed) if failed else math.inf
            held = [
                e.severity[1]
                for e in members
                if e.severity and e.outcome == "recovered" and e.severity[1] < first
            ]
            stops.append(
                f"| {c} | {kind} | {joints} | {len(members)} | "
                + (f"{max(held):.4g}" if held else "-")
                + " | "
                + (
                    f"{first:.4g}"
                    if failed
                    else f"never (up to {max(e.severity[1] for e in members if e.severity):.4g})"
                )
                + f" | {field} |"
            )
    lines += [
        "",
        "## Where recovery stops",
        "",
        "Per controller, fault kind and faulty joints, among the runs made (counted as above): "
        "the smallest severity at which a run failed (degraded or diverged), and the largest "
        "severity below it that recovered.",
        "",
        "| controller | fault kind | joints | runs | recovered up to | stops recovering at "
        "| severity |",
        "|---|---|---|---|---|---|---|",
    ]
    if len(stops) > MAX_TABLE_ROWS:  # one row per joint set: bounded, like every table
        more = len(stops) - MAX_TABLE_ROWS
        stops = [*stops[:MAX_TABLE_ROWS], f"| ({more} more rows: see runs.csv) | | | | | | |"]
    return lines + stops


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
    criteria = (runs[0].scenario.get("criteria") or {}) if runs else {}
    band = float(criteria.get("band", 0.01))
    hold = float(criteria.get("hold", 1.0))
    factor = float(criteria.get("velocity_factor", 10.0))
    entries = _entries(runs, rows)
    lines = [f"# Campaign {_md(meta.get('name', ''))}", ""]
    lines += [
        f"{len(entries)} of {len(runs)} runs finished. Outcome criteria: band {band:g} rad over "
        f"the last {hold:g} s (recovered: max |e1| <= band throughout that window; "
        "not_converged: failed, and outside the band already when the first fault struck; "
        f"diverged: also any joint faster than {factor:g} × its URDF/MJCF velocity limit; "
        "(S28), docs/method.md, docs/scenario-format.md, [criteria]).",
        "",
        "## Outcomes per controller",
        "",
        "| controller | " + " | ".join(OUTCOMES) + " |",
        "|---|" + "---|" * len(OUTCOMES),
    ]
    for c in controllers:
        counts = Counter(e.outcome for e in entries if e.run.controller == c)
        lines.append(f"| {_md(c)} | " + " | ".join(str(counts[k]) for k in OUTCOMES) + " |")
    kinds = list(dict.fromkeys(fault_kind(r) for r in runs))
    lines += [
        "",
        "## Recovery rate per controller and fault kind",
        "",
        "| controller | " + " | ".join(_md(k) for k in kinds) + " |",
        "|---|" + "---|" * len(kinds),
    ]
    cells: dict[tuple[str, str], list[_Entry]] = {}
    for e in entries:
        cells.setdefault((e.run.controller, e.kind), []).append(e)
    for c in controllers:
        texts = []
        for k in kinds:
            mine = cells.get((c, k), [])
            rec = sum(1 for e in mine if e.outcome == "recovered")
            unsettled = sum(1 for e in mine if e.outcome == "not_converged" and not e.infeasible)
            infeasible = sum(1 for e in mine if e.infeasible)
            note = f"; {unsettled} not converged" if unsettled else ""
            note += f"; {infeasible} infeasible" if infeasible else ""
            texts.append(
                f"{rec}/{len(mine)} ({100 * rec / len(mine):.0f} %{note})" if mine else "-"
            )
        lines.append(f"| {_md(c)} | " + " | ".join(texts) + " |")
    lines += ["", *_recovery_notes(entries)]
    lines += _severity_lines(entries, controllers)

    plotted = heatmap_axes(runs, axes)
    lines += ["", "## Post-fault error", ""]
    if not plotted:
        lines.append("No axis has more than one level: nothing to plot.")
    else:
        lines += [
            f"Max |e1| over the final {hold:g} s window [rad] over {' × '.join(plotted)}, worst "
            "case over the other axes; ✗ marks cells outside the band, 'div' diverged runs, "
            "'n/c' runs not converged before the fault, 'error' runs that raised; hatched "
            f"cells hold a run the feasibility check (S26) found infeasible ({INFEASIBLE_NOTE}). "
            "Axes with one level are not plotted.",
            "",
        ]
        binned: list[str] = []
        for c in controllers:
            path, how = _heatmap(entries, plotted, c, band, figures / f"heatmap-{c}.png")
            binned += [h for h in how if h not in binned]
            if path is not None:
                lines += [f"![{c}](figures/{path.name})", ""]
        if binned:
            lines += [
                f"More than {MAX_LEVELS} levels on an axis: binned ({'; '.join(binned)}), the "
                "worst case over each bin.",
                "",
            ]
            x_axis = _scatter_axis(entries, plotted)
            lines += [f"Final error against {x_axis}, each run a point coloured by outcome:", ""]
            for c in controllers:
                path, shown = _scatter(entries, x_axis, c, band, figures / f"scatter-{c}.png")
                if path is not None:
                    lines += [f"![{c}: {shown}](figures/{path.name})", ""]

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
            candidates = [e for e in entries if e.run.controller == c and e.outcome != "error"]
            if not candidates:
                continue
            run = min(candidates, key=lambda e: _badness(e.outcome, e.final_error)).run
            page = figures / f"worst-{c}.html"
            note = _playback(run, page, grants, folder)
            lines.append(f"- {c}: {note}" if note else f"- {c}: [`{run.key}`](figures/{page.name})")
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


def _recovery_notes(entries: Iterable[_Entry]) -> list[str]:
    """What the recovery table's notes mean, for the runs it has."""
    failed = [e for e in entries if e.outcome in _FAILURES]
    unsettled = [e for e in entries if e.outcome == "not_converged" and not e.infeasible]
    if not failed:
        notes = ["No run failed (degraded or diverged)."]
    elif any(e.feasible is False for e in failed):
        notes = [
            "'n infeasible' in a cell: of its failed (degraded, diverged or not converged) "
            "runs, those whose scenario the torque-feasibility check (S26) found infeasible; "
            "no controller can hold them, so they are not controller failures."
        ]
    else:
        unchecked = sum(1 for e in failed if e.feasible is None)
        notes = [
            "No failed (degraded or diverged) run is infeasible by the torque-feasibility "
            "check (S26)"
            + (f" ({unchecked} could not be checked)" if unchecked else "")
            + ": these failures are the controllers'."
        ]
    if unsettled:
        notes.append(
            f"'n not converged' in a cell: {len(unsettled)} run(s) were outside the band "
            "already when the first fault struck (S28); their failure is not the fault's."
        )
    return notes


def _scatter_axis(entries: Sequence[_Entry], plotted: Sequence[str]) -> str:
    """The scatter plot's x: the severity field most runs have, else the first axis."""
    fields = Counter(e.severity[0] for e in entries if e.severity is not None)
    if fields:
        field, _ = fields.most_common(1)[0]
        if len({e.severity[1] for e in entries if e.severity and e.severity[0] == field}) > 1:
            return field
    return plotted[0]
