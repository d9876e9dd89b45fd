"""Comparison figures of several runs (the content of the paper's Figures 3–8).

For one experiment and several controllers, three PNG figures:

* ``<prefix>-tracking.png``: joint angles against the reference q_d (paper Figures 3, 6);
* ``<prefix>-errors.png``: tracking errors e1, e2 (paper Figures 4, 7);
* ``<prefix>-control.png``: commanded torques τ (paper Figures 5, 8).

Every figure has the controllers overlaid, the fault onset marked, labelled axes with
units, one legend, and a zoom column beside the full run (the start of the run for the
tracking figure, the pre-/post-fault steady state for the others) where the curves
overlap. Rendering uses matplotlib's Agg canvas directly (no pyplot, no display, the
user's backend untouched), under matplotlib's default style, and writes PNGs without a
``Software`` stamp, so the same runs give byte-identical files.

matplotlib is imported inside the functions: ``import pinftc`` does not load it.
"""

from __future__ import annotations

import contextlib
import io
import math
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from pinftc.errors import ParameterError
from pinftc.result import Result, atomic_write_bytes

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = [
    "FIGURE_KINDS",
    "comparison_figure",
    "comparison_figures",
    "figure_style",
    "run_label",
]

Array = np.ndarray

FIGURE_KINDS: tuple[str, ...] = ("tracking", "errors", "control")
"""The figures :func:`comparison_figures` draws, in order."""

_COLOURS: dict[str, str] = {
    "aftsmc": "#d62728",
    "aftsmc-tuned": "#9467bd",
    "ref25": "#1f77b4",
    "ref27": "#2ca02c",
    "smc": "#ff7f0e",
    "ctc": "#8c564b",
}
_FALLBACK = ("#e377c2", "#7f7f7f", "#bcbd22", "#17becf")
_DPI = 110
_STYLE: dict[str, Any] = {
    "font.size": 9,
    "axes.titlesize": 9,
    "axes.labelsize": 9,
    "legend.fontsize": 8,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "lines.linewidth": 1.0,
    "path.simplify": True,
    "agg.path.chunksize": 10000,
}


def run_label(key: str, result: Result) -> str:
    """Legend label of a run: the controller's label, plus its gain set for tuned runs."""
    label = str(result.controller.get("label", key))
    return f"{label}, tuned gains" if key.endswith("-tuned") else label


def _colour(key: str, index: int) -> str:
    return _COLOURS.get(key, _FALLBACK[index % len(_FALLBACK)])


def _angles(result: Result) -> Array:
    """Joint angles as q_d + e1 [rad] (unwrapped for continuous joints)."""
    return result.q_ref + result.e1


def _mark_fault(ax: Axes, onset: float, t_end: float, *, label: bool) -> None:
    if math.isfinite(onset) and onset <= t_end:
        ax.axvline(
            onset,
            color="black",
            linestyle=":",
            linewidth=1.2,
            label="fault onset" if label else None,
        )


def _zoom_limits(
    series: Sequence[tuple[Array, Array]], window: tuple[float, float]
) -> tuple[float, float] | None:
    """y-limits covering every series inside the time window, with a small margin."""
    lo, hi = math.inf, -math.inf
    for t, y in series:
        mask = (t >= window[0]) & (t <= window[1])
        if np.any(mask):
            values = y[mask]
            values = values[np.isfinite(values)]
            if values.size:
                lo, hi = min(lo, float(values.min())), max(hi, float(values.max()))
    if not math.isfinite(lo):
        return None
    pad = 0.06 * (hi - lo) if hi > lo else max(1e-6, 0.06 * abs(hi))
    return lo - pad, hi + pad


def _steady_window(onset: float, t_end: float) -> tuple[float, float]:
    """The steady-state zoom: one second before the fault to the end (or the second half)."""
    if math.isfinite(onset) and onset < t_end:
        return max(0.0, onset - 1.0), t_end
    return t_end / 2.0, t_end


def _new_figure(rows: int) -> tuple[Figure, Any]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11.0, 0.6 + 2.1 * rows), dpi=_DPI, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, 2, sharex="col", squeeze=False, width_ratios=(3.0, 2.0))
    return fig, axes


def _draw_panel(
    axes_row: Any,
    curves: list[tuple[Array, Array, dict[str, Any]]],
    *,
    onset: float,
    t_end: float,
    window: tuple[float, float],
    ylabel: str,
    title: str,
    legend_row: bool,
) -> None:
    full, zoom = axes_row
    for t, y, style in curves:
        full.plot(t, y, **style)
        mask = (t >= window[0]) & (t <= window[1])
        zoom.plot(t[mask], y[mask], **{**style, "label": None})
    _mark_fault(full, onset, t_end, label=legend_row)
    _mark_fault(zoom, onset, t_end, label=False)
    full.set_xlim(0.0, t_end)
    zoom.set_xlim(*window)
    limits = _zoom_limits([(t, y) for t, y, _ in curves], window)
    if limits is not None:
        zoom.set_ylim(*limits)
    full.set_ylabel(ylabel)
    full.set_title(title, loc="left")
    zoom.set_title(f"zoom: {window[0]:g}–{window[1]:g} s", loc="left")


def _save(fig: Figure, path: Path) -> Path:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=_DPI, metadata={"Software": None})
    atomic_write_bytes(path, buf.getvalue())
    return path


def comparison_figure(
    kind: str,
    results: Mapping[str, Result],
    *,
    title: str = "",
    joint_names: Sequence[str] | None = None,
) -> Figure:
    """One comparison figure of several runs of one scenario (an Agg figure, no display).

    Call it inside :func:`figure_style` for the package's look; :func:`comparison_figures`
    does.

    Args:
        kind: One of :data:`FIGURE_KINDS`: ``"tracking"`` (q against q_d, paper Figures 3
            and 6), ``"errors"`` (e1, e2; Figures 4 and 7) or ``"control"`` (τ; Figures 5
            and 8).
        results: Runs by key (``"aftsmc"``, ``"ref25"``...), all of the same scenario;
            the first is drawn on top.
        title: Super-title suffix (e.g. the experiment's description).
        joint_names: Panel names; default the results' joint names.

    Raises:
        ParameterError: ``kind`` is unknown, or ``results`` is empty.
    """
    if kind not in FIGURE_KINDS:
        raise ParameterError("kind", kind, f"one of {', '.join(FIGURE_KINDS)}")
    if not results:
        raise ParameterError("results", results, "at least one result")
    first = next(iter(results.values()))
    n = first.e1.shape[1]
    names = list(joint_names or first.joint_names or [f"joint {i + 1}" for i in range(n)])
    onset = float(first.fault_onset)
    t_end = max(float(r.t[-1]) for r in results.values())
    styles = {
        # The first run (the proposed controller) is drawn on top of the others.
        key: {"color": _colour(key, i), "label": run_label(key, r), "zorder": 3 + len(results) - i}
        for i, (key, r) in enumerate(results.items())
    }
    suffix = f" — {title}" if title else ""
    panels: list[tuple[list[tuple[Array, Array, dict[str, Any]]], str, str]] = []
    if kind == "tracking":
        window = (0.0, min(1.5, t_end))
        reference = {
            "color": "black",
            "linestyle": "--",
            "linewidth": 1.4,
            "label": "reference q_d",
        }
        for i in range(n):
            curves = [(first.t, first.q_ref[:, i], reference)]
            curves += [(r.t, _angles(r)[:, i], styles[k]) for k, r in results.items()]
            panels.append((curves, f"q{i + 1} [rad]", f"{names[i]}: joint angle"))
        heading = "Joint tracking"
    elif kind == "errors":
        window = _steady_window(onset, t_end)
        for attr, unit, what in (
            ("e1", "rad", "position error"),
            ("e2", "rad/s", "velocity error"),
        ):
            for i in range(n):
                curves = [(r.t, getattr(r, attr)[:, i], styles[k]) for k, r in results.items()]
                panels.append((curves, f"{attr} joint {i + 1} [{unit}]", f"{names[i]}: {what}"))
        heading = "Tracking errors"
    else:
        window = _steady_window(onset, t_end)
        for i in range(n):
            curves = [(r.t, r.tau[:, i], styles[k]) for k, r in results.items()]
            panels.append((curves, f"τ{i + 1} [N m]", f"{names[i]}: commanded torque"))
        heading = "Control inputs"
    fig, axes = _new_figure(len(panels))
    for row, (curves, ylabel, panel_title) in enumerate(panels):
        _draw_panel(
            axes[row],
            curves,
            onset=onset,
            t_end=t_end,
            window=window,
            ylabel=ylabel,
            title=panel_title,
            legend_row=row == 0,
        )
    _finish(fig, axes, f"{heading}{suffix}")
    return fig


@contextlib.contextmanager
def figure_style() -> Iterator[None]:
    """Use matplotlib's default style plus pinftc's few settings, whatever the user's rc."""
    import matplotlib as mpl
    import matplotlib.style

    with matplotlib.style.context("default"), mpl.rc_context(_STYLE):  # type: ignore[arg-type]
        yield


def comparison_figures(
    results: Mapping[str, Result],
    folder: str | Path,
    *,
    prefix: str,
    title: str = "",
    joint_names: Sequence[str] | None = None,
) -> list[Path]:
    """Write the tracking, error and control figures of several runs of one scenario.

    Args:
        results: Runs by key, all of the same scenario (see :func:`comparison_figure`).
        folder: Where the PNGs go (created if needed).
        prefix: File-name prefix, e.g. the experiment name: ``<prefix>-<kind>.png``.
        title: Super-title suffix (e.g. the experiment's description).
        joint_names: Panel names; default the results' joint names.

    Returns:
        The paths written, in :data:`FIGURE_KINDS` order.

    Raises:
        ParameterError: ``results`` is empty.
        OutputError: the folder cannot be written.
    """
    folder = Path(folder)
    written: list[Path] = []
    with figure_style():
        for kind in FIGURE_KINDS:
            fig = comparison_figure(kind, results, title=title, joint_names=joint_names)
            written.append(_save(fig, folder / f"{prefix}-{kind}.png"))
    return written


def _finish(fig: Figure, axes: Any, title: str) -> None:
    for ax in axes[-1]:
        ax.set_xlabel("time t [s]")
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=min(len(labels), 4))
    fig.suptitle(title, fontsize=10)
