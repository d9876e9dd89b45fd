"""Comparison figures of several runs (the content of the paper's Figures 3–8).

For one experiment and several controllers, three PNG figures:

* ``<prefix>-tracking.png``: joint angles against the reference q_d (paper Figures 3, 6);
* ``<prefix>-errors.png``: tracking errors e1, e2 (paper Figures 4, 7);
* ``<prefix>-control.png``: commanded torques τ (paper Figures 5, 8).

Layout: one row per joint. The tracking and control figures have three columns: the
whole run, an initial-transient zoom [0, min(1 s, 0.15 T)] and a post-fault zoom
[T_k − min(0.5 s, 0.05 T), T_k + min(2 s, 0.2 T)] (the second half of the run when no
fault is active; :func:`zoom_windows`). The errors figure has four: e1 and |e1| on a
log scale, e2 and |e2| on a log scale, so errors of 1e-6 rad stay visible next to
larger ones. The row height shrinks with the number of joints so a 7-dof figure stays
about 1400 px tall.

Every controller has a fixed colour from the Okabe–Ito colour-blind-safe palette
(:data:`CONTROLLER_COLOURS`). A curve that switches at the integration rate (a
chattering controller: its total variation is more than :data:`CHATTER_RATIO` times that
of its 10 ms moving average) is drawn underneath the others as its moving average (thin
line) over a shaded min–max band, so it does not hide the smooth curves; in a zoom panel
a band that would cover more than :data:`BAND_COVER_LIMIT` of the panel is not shaded but
named in a note with its range. The log panels
show the maximum of |e| over 10 ms bins (an envelope without the dips of zero crossings).

Rendering uses matplotlib's Agg canvas directly (no pyplot, no display, the user's
backend untouched), under matplotlib's default style, and writes PNGs without a
``Software`` stamp, so the same runs give byte-identical files.

matplotlib is imported inside the functions: ``import pinftc`` does not load it.
"""

from __future__ import annotations

import contextlib
import io
import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from pinftc.errors import ParameterError
from pinftc.result import Result, atomic_write_bytes

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = [
    "BAND_COVER_LIMIT",
    "CHATTER_RATIO",
    "CONTROLLER_COLOURS",
    "FIGURE_KINDS",
    "band_cover",
    "comparison_figure",
    "comparison_figures",
    "figure_style",
    "is_chattering",
    "residual_figure",
    "run_label",
    "run_labels",
    "zoom_windows",
]

Array = np.ndarray

FIGURE_KINDS: tuple[str, ...] = ("tracking", "errors", "control")
"""The figures :func:`comparison_figures` draws, in order."""

CONTROLLER_COLOURS: dict[str, str] = {
    "aftsmc": "#D55E00",  # vermillion
    "aftsmc-tuned": "#0072B2",  # blue
    "ref25": "#009E73",  # bluish green
    "ref27": "#000000",  # black
    "smc": "#CC79A7",  # reddish purple
    "ctc": "#56B4E9",  # sky blue
}
"""Fixed colour per controller key (Okabe & Ito's colour-blind-safe palette).

The four runs of ``pinftc reproduce`` (AFTSMC with paper and tuned gains, Refs. [25] and
[27]) take the four Okabe–Ito colours that stay furthest apart for normal, protanope and
deuteranope vision when vermillion is kept for the proposed controller (CIE76 ΔE ≥ 37
between any two; vermillion and orange, Ref. [25]'s former colour, are 18 apart)."""

_FALLBACK = ("#E69F00", "#7f7f7f", "#bcbd22", "#17becf")
_REFERENCE_COLOUR = "#7f7f7f"
CHATTER_RATIO = 3.0
"""A curve chatters when its total variation exceeds this multiple of its moving average's."""

BAND_COVER_LIMIT = 0.5
"""A zoom panel shades a chattering band only if it covers at most this fraction of the panel.

A band wider than that would paint the panel and hide the curves; it is replaced by a note
in the curve's colour giving the band's range."""

_BIN = 0.01  # [s] moving-average / envelope bin
_DPI = 110
_WIDTH = 13.0  # [in]
_STYLE: dict[str, Any] = {
    "font.size": 9,
    "axes.titlesize": 9,
    "axes.labelsize": 9,
    "legend.fontsize": 8,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "lines.linewidth": 1.2,
    "path.simplify": True,
    "agg.path.chunksize": 10000,
}


def run_labels(results: Mapping[str, Result]) -> dict[str, str]:
    """Legend labels of runs: the controllers' labels, with the gain set when AFTSMC runs twice.

    With both ``aftsmc`` and ``aftsmc-tuned`` present they read "AFTSMC (paper gains)" and
    "AFTSMC (tuned gains)". Runs whose controllers share a label (one controller on several
    plants, say) are told apart by their keys: "AFTSMC (proposed), mujoco".
    """
    both = "aftsmc" in results and "aftsmc-tuned" in results
    labels: dict[str, str] = {}
    for key, result in results.items():
        label = str(result.controller.get("label", key))
        if key == "aftsmc-tuned" or (both and key == "aftsmc"):
            gains = "tuned" if key == "aftsmc-tuned" else "paper"
            label = f"{label.split(' (', 1)[0]} ({gains} gains)"
        labels[key] = label
    shared = {label for label in labels.values() if list(labels.values()).count(label) > 1}
    return {k: f"{v}, {k}" if v in shared else v for k, v in labels.items()}


def run_label(key: str, result: Result) -> str:
    """Legend label of one run (see :func:`run_labels`)."""
    return run_labels({key: result})[key]


def _colour(key: str, index: int) -> str:
    return CONTROLLER_COLOURS.get(key, _FALLBACK[index % len(_FALLBACK)])


def _angles(result: Result) -> Array:
    """Joint angles as q_d + e1 [rad] (unwrapped for continuous joints)."""
    return result.q_ref + result.e1


def zoom_windows(onset: float, t_end: float) -> tuple[tuple[float, float], tuple[float, float]]:
    """The (initial-transient, post-fault) zoom windows [s] for a run of length ``t_end``.

    Initial: [0, min(1, 0.15 T)]. Post-fault: [T_k − min(0.5, 0.05 T), T_k + min(2, 0.2 T)]
    clipped to the run; the second half of the run when no fault starts before its end.
    """
    initial = (0.0, min(1.0, 0.15 * t_end))
    if math.isfinite(onset) and onset < t_end:
        start = max(0.0, onset - min(0.5, 0.05 * t_end))
        return initial, (start, min(t_end, onset + min(2.0, 0.2 * t_end)))
    return initial, (t_end / 2.0, t_end)


def _bins(t: Array, width: float) -> Array:
    """Start indices of consecutive bins of about ``width`` seconds (at least 4 samples)."""
    dt = float(np.median(np.diff(t))) if t.size > 1 else width
    size = max(4, round(width / dt)) if dt > 0 else 4
    return np.arange(0, t.size, size)


def _binned(t: Array, y: Array, width: float) -> tuple[Array, Array, Array, Array]:
    """Per bin: centre time, mean, min and max of ``y``."""
    starts = _bins(t, width)
    counts = np.diff(np.append(starts, t.size))
    centre = np.add.reduceat(t, starts) / counts
    mean = np.add.reduceat(y, starts) / counts
    return centre, mean, np.minimum.reduceat(y, starts), np.maximum.reduceat(y, starts)


def is_chattering(t: Array, y: Array, width: float = _BIN) -> bool:
    """Whether ``y`` switches much faster than ``width`` (see :data:`CHATTER_RATIO`).

    Compares the total variation of ``y`` with that of its ``width``-second bin means:
    a smooth signal has nearly equal ones, one that flips sign every step a far larger one.
    """
    if t.size < 16 or not np.all(np.isfinite(y)):
        return False
    _, mean, _, _ = _binned(t, y, width)
    smooth = float(np.sum(np.abs(np.diff(mean))))
    rough = float(np.sum(np.abs(np.diff(y))))
    return rough > CHATTER_RATIO * max(smooth, 1e-12 * max(1.0, float(np.max(np.abs(y)))))


@dataclass(frozen=True)
class _Curve:
    t: Array
    y: Array
    style: dict[str, Any]
    chatter: bool = False


def band_cover(low: Array, high: Array, limits: tuple[float, float]) -> float:
    """Mean fraction of the panel height ``limits`` that a min–max band ``[low, high]`` covers.

    Args:
        low: Lower edge of the band per bin.
        high: Upper edge of the band per bin.
        limits: The panel's (bottom, top) y-limits.

    Returns:
        A number in [0, 1]: 1 when the band fills the panel at every bin.
    """
    bottom, top = limits
    if not top > bottom or low.size == 0:
        return 0.0
    covered = np.clip(high, bottom, top) - np.clip(low, bottom, top)
    return float(np.mean(covered)) / (top - bottom)


def _draw(
    ax: Axes,
    curve: _Curve,
    window: tuple[float, float] | None,
    *,
    label: bool,
    limits: tuple[float, float] | None = None,
    notes: list[str] | None = None,
) -> None:
    t, y = curve.t, curve.y
    if window is not None:
        mask = (t >= window[0]) & (t <= window[1])
        t, y = t[mask], y[mask]
    if t.size == 0:
        return
    style = dict(curve.style) if label else {**curve.style, "label": None}
    if not curve.chatter:
        ax.plot(t, y, **style)
        return
    span = (t[-1] - t[0]) if t.size > 1 else _BIN
    centre, mean, low, high = _binned(t, y, min(_BIN, max(span / 300.0, 1e-9)))
    if limits is not None and band_cover(low, high, limits) > BAND_COVER_LIMIT:
        # The band would paint the zoom panel: say how wide it is instead.
        ax.text(
            0.02,
            0.97 - 0.09 * len(notes or []),
            f"band {float(np.min(low)):.3g} to {float(np.max(high)):.3g}, off scale",
            transform=ax.transAxes,
            color=style["color"],
            fontsize=7,
            va="top",
            ha="left",
            zorder=60,
            bbox={"facecolor": "white", "alpha": 0.8, "linewidth": 0, "pad": 1.0},
        )
        if notes is not None:
            notes.append(str(style.get("label")))
    else:
        ax.fill_between(centre, low, high, color=style["color"], alpha=0.15, linewidth=0, zorder=1)
    ax.plot(centre, mean, **{**style, "linewidth": 0.8, "zorder": 2})


def _draw_log(ax: Axes, curve: _Curve, floor: float) -> None:
    centre, _, _, high = _binned(curve.t, np.abs(curve.y), _BIN)
    ax.semilogy(centre, np.maximum(high, floor), **{**curve.style, "label": None})


def _mark_fault(ax: Axes, onset: float, t_end: float, *, label: bool) -> None:
    if math.isfinite(onset) and onset <= t_end:
        ax.axvline(
            onset,
            color="#444444",
            linestyle=":",
            linewidth=1.4,
            label="fault onset" if label else None,
            zorder=0,
        )


def _zoom_limits(
    curves: Sequence[_Curve], window: tuple[float, float]
) -> tuple[float, float] | None:
    """y-limits covering every curve inside the time window, with a small margin.

    A chattering curve counts by its bin means: its band may leave the panel rather than
    squash the smooth curves.
    """
    lo, hi = math.inf, -math.inf
    for c in curves:
        mask = (c.t >= window[0]) & (c.t <= window[1])
        t, values = c.t[mask], c.y[mask]
        if c.chatter and t.size:
            span = (t[-1] - t[0]) if t.size > 1 else _BIN
            _, values, _, _ = _binned(t, values, min(_BIN, max(span / 300.0, 1e-9)))
        values = values[np.isfinite(values)]
        if values.size:
            lo, hi = min(lo, float(values.min())), max(hi, float(values.max()))
    if not math.isfinite(lo):
        return None
    pad = 0.06 * (hi - lo) if hi > lo else max(1e-6, 0.06 * abs(hi))
    return lo - pad, hi + pad


def _log_floor(curves: Sequence[_Curve]) -> float:
    """Lower edge of a log panel: nine decades below the largest |e| (and above 1e-12)."""
    top = max((float(np.nanmax(np.abs(c.y))) for c in curves if c.y.size), default=1.0)
    return max(top * 1e-9, 1e-12) if top > 0 else 1e-12


def _new_figure(rows: int, cols: int, ratios: Sequence[float]) -> tuple[Figure, Any]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    row_height = min(2.1, max(1.55, 11.5 / rows))
    fig = Figure(figsize=(_WIDTH, 0.9 + row_height * rows), dpi=_DPI, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, cols, sharex="col", squeeze=False, width_ratios=tuple(ratios))
    return fig, axes


def _window_title(name: str, window: tuple[float, float]) -> str:
    return f"{name}: {window[0]:g}–{window[1]:g} s"


def _linear_panels(
    axes_row: Any,
    curves: Sequence[_Curve],
    *,
    onset: float,
    t_end: float,
    windows: Sequence[tuple[str, tuple[float, float]]],
    ylabel: str,
    title: str,
    legend_row: bool,
) -> None:
    """Full run in the first axes, one zoom per further axes."""
    full = axes_row[0]
    for c in curves:
        _draw(full, c, None, label=legend_row)
    _mark_fault(full, onset, t_end, label=legend_row)
    full.set_xlim(0.0, t_end)
    full.set_ylabel(ylabel)
    full.set_title(title, loc="left")
    for ax, (name, window) in zip(axes_row[1:], windows, strict=True):
        limits = _zoom_limits(curves, window)
        notes: list[str] = []
        for c in curves:
            _draw(ax, c, window, label=False, limits=limits, notes=notes)
        _mark_fault(ax, onset, window[1], label=False)
        ax.set_xlim(*window)
        if limits is not None:
            ax.set_ylim(*limits)
        ax.set_title(_window_title(name, window), loc="left")


def _log_panel(
    ax: Axes, curves: Sequence[_Curve], *, onset: float, t_end: float, ylabel: str, title: str
) -> None:
    floor = _log_floor(curves)
    for c in curves:
        _draw_log(ax, c, floor)
    _mark_fault(ax, onset, t_end, label=False)
    ax.set_xlim(0.0, t_end)
    ax.set_ylim(bottom=floor)
    ax.set_ylabel(ylabel)
    ax.set_title(title, loc="left")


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
            and 6), ``"errors"`` (e1, e2 and their magnitudes on log scales; Figures 4
            and 7) or ``"control"`` (τ; Figures 5 and 8).
        results: Runs by key (``"aftsmc"``, ``"ref25"``...), all of the same scenario;
            the first is drawn on top of the other smooth curves, chattering curves go
            underneath.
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
    labels = run_labels(results)
    styles = {
        key: {
            "color": _colour(key, i),
            "label": labels[key],
            "zorder": 3 + len(results) - i,
            # dashed, so it shows where it overlaps the paper-gain run drawn above it
            "linestyle": "--" if key == "aftsmc-tuned" else "-",
        }
        for i, (key, r) in enumerate(results.items())
    }
    initial, post = zoom_windows(onset, t_end)
    post_name = "after the fault" if math.isfinite(onset) and onset < t_end else "second half"
    windows = [("start", initial), (post_name, post)]
    suffix = f" — {title}" if title else ""
    any_chatter = False

    def curves_of(signal: str, joint: int) -> list[_Curve]:
        nonlocal any_chatter
        out = []
        for key, r in results.items():
            y = _angles(r)[:, joint] if signal == "q" else getattr(r, signal)[:, joint]
            chatter = signal != "q" and is_chattering(r.t, y)
            any_chatter |= chatter
            out.append(_Curve(r.t, y, styles[key], chatter))
        return out

    if kind == "errors":
        fig, axes = _new_figure(n, 4, (3.0, 2.2, 3.0, 2.2))
        for i in range(n):
            row = axes[i]
            for col, (attr, unit, what) in enumerate(
                (("e1", "rad", "position error"), ("e2", "rad/s", "velocity error"))
            ):
                curves = curves_of(attr, i)
                _linear_panels(
                    row[2 * col : 2 * col + 1],
                    curves,
                    onset=onset,
                    t_end=t_end,
                    windows=[],
                    ylabel=f"{attr} joint {i + 1} [{unit}]",
                    title=f"{names[i]}: {what}",
                    legend_row=i == 0 and col == 0,
                )
                _log_panel(
                    row[2 * col + 1],
                    curves,
                    onset=onset,
                    t_end=t_end,
                    ylabel=f"|{attr}| [{unit}]",
                    title=f"|{attr}| (max over {_BIN * 1e3:g} ms), log scale",
                )
        heading = "Tracking errors"
    else:
        fig, axes = _new_figure(n, 3, (3.0, 1.6, 1.9))
        reference = {
            "color": _REFERENCE_COLOUR,
            "linestyle": "--",
            "linewidth": 1.5,
            "label": "reference q_d",
            "zorder": 50,  # dashed on top: the curves show between the dashes
        }
        for i in range(n):
            if kind == "tracking":
                curves = [_Curve(first.t, first.q_ref[:, i], reference), *curves_of("q", i)]
                ylabel, what = f"q{i + 1} [rad]", "joint angle"
            else:
                curves = curves_of("tau", i)
                ylabel, what = f"τ{i + 1} [N m]", "commanded torque"
            _linear_panels(
                axes[i],
                curves,
                onset=onset,
                t_end=t_end,
                windows=windows,
                ylabel=ylabel,
                title=f"{names[i]}: {what}",
                legend_row=i == 0,
            )
        heading = "Joint tracking" if kind == "tracking" else "Control inputs"
    note = (
        f"shaded: min–max band of a chattering signal over {_BIN * 1e3:g} ms bins, "
        "line: its bin mean"
        if any_chatter
        else ""
    )
    _finish(fig, axes, f"{heading}{suffix}", note)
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
        labels = run_labels(results)  # the legends' labels, so the titles tell runs apart
        for key, result in results.items():  # runs with a fault detector (S25)
            if result.residual is not None:
                fig = residual_figure(result, title=f"{labels[key]} {title}".strip())
                written.append(_save(fig, folder / f"{prefix}-residual-{key}.png"))
    return written


def residual_figure(result: Result, *, title: str = "") -> Figure:
    """The detector's residual |r_i| per joint with its threshold θ_i (S25).

    Vertical lines mark the fault onset and the detection time.

    Raises:
        ParameterError: the run had no detector.
    """
    from matplotlib.figure import Figure

    if result.residual is None:
        raise ParameterError("result", "no residual", "a run with a detector (Scenario.detector)")
    n = result.residual.shape[1]
    fig = Figure(figsize=(_WIDTH, 0.9 + 1.1 * n), dpi=_DPI, layout="constrained")
    axes = fig.subplots(n, 1, sharex=True, squeeze=False)
    threshold = result.detection.get("threshold_used") or [math.nan] * n
    names = result.joint_names or tuple(f"joint {i + 1}" for i in range(n))
    detected = result.detected_at
    for i, ax in enumerate(axes[:, 0]):
        ax.plot(result.t, np.abs(result.residual[:, i]), color="#0072B2", label="|r| (S25)")
        ax.axhline(threshold[i], color="#D55E00", linestyle="--", label="threshold θ")
        if math.isfinite(result.fault_onset):
            ax.axvline(result.fault_onset, color="#000000", linestyle=":", label="fault onset")
        if math.isfinite(detected):
            ax.axvline(detected, color="#009E73", linestyle="-.", label="detection")
        ax.set_ylabel(f"{names[i]} [N m]")
    axes[-1, 0].set_xlabel("time t [s]")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=len(labels))
    isolated = ", ".join(result.isolated_joints) or "none"
    fig.suptitle(f"fault detection {title} (isolated: {isolated})".strip(), fontsize=10)
    return fig


def _finish(fig: Figure, axes: Any, title: str, note: str) -> None:
    for ax in axes[-1]:
        ax.set_xlabel("time t [s]")
    handles, labels = axes[0][0].get_legend_handles_labels()
    legend = fig.legend(handles, labels, loc="outside lower center", ncols=min(len(labels), 4))
    if note:
        from matplotlib.font_manager import FontProperties

        legend.set_title(note, prop=FontProperties(size=8))
    fig.suptitle(title, fontsize=10)
