"""Comparison figures (pinftc/plotting.py): content, no display needed, byte-identical PNGs."""

from __future__ import annotations

import dataclasses
import math
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import pinftc
from pinftc import Result
from pinftc.errors import ParameterError
from pinftc.plotting import (
    CONTROLLER_COLOURS,
    FIGURE_KINDS,
    comparison_figure,
    comparison_figures,
    figure_style,
    is_chattering,
    run_labels,
    zoom_windows,
)

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def runs() -> dict[str, Result]:
    """Three controllers on a 0.4 s paper scenario with the fault moved to 0.2 s."""
    base = pinftc.paper_scenario(duration=0.4)
    fault = dataclasses.replace(base.faults[0], onset=0.2)
    scenario = dataclasses.replace(base, faults=(fault,))
    return {name: pinftc.simulate(scenario, name) for name in ("aftsmc", "ref25", "ref27")}


def columns(kind: str) -> int:
    return 4 if kind == "errors" else 3  # errors: e1, |e1| log, e2, |e2| log


@pytest.mark.parametrize("kind", FIGURE_KINDS)
def test_figure_has_labelled_axes_legend_and_fault_marker(
    kind: str, runs: dict[str, Result]
) -> None:
    with figure_style():
        fig = comparison_figure(kind, runs, title="test")
    axes = fig.axes
    assert len(axes) == 2 * columns(kind)  # one row per joint
    for ax in axes[:: columns(kind)]:
        label = ax.get_ylabel()
        assert "[" in label and "]" in label  # a unit
    for ax in axes[-columns(kind) :]:
        assert ax.get_xlabel() == "time t [s]"
    legend = fig.legends[0]
    texts = [t.get_text() for t in legend.get_texts()]
    for key, result in runs.items():
        assert result.controller["label"] in texts, key
    assert "fault onset" in texts
    if kind == "tracking":
        assert "reference q_d" in texts
    # the fault onset is a vertical line at 0.2 s in every panel whose time range holds it
    marked = 0
    for ax in axes:
        t0, t1 = ax.get_xlim()
        xs = [line.get_xdata() for line in ax.get_lines() if line.get_linestyle() == ":"]
        has_marker = any(np.allclose(x, 0.2) for x in xs)
        assert has_marker == (t0 <= 0.2 <= t1), (ax.get_title(), t0, t1)
        marked += has_marker
    assert marked >= 2 * (columns(kind) - 1)
    # every controller's curve is in the full-run panel
    assert len(axes[0].get_lines()) >= len(runs)


def test_zoom_windows_are_relative_to_the_run() -> None:
    """Initial [0, min(1, 0.15 T)]; post-fault [T_k - min(0.5, 0.05 T), T_k + min(2, 0.2 T)]."""
    assert zoom_windows(5.0, 10.0) == ((0.0, 1.0), (4.5, 7.0))
    (i0, i1), (p0, p1) = zoom_windows(0.2, 0.4)
    assert (i0, i1) == (0.0, pytest.approx(0.06))
    assert (p0, p1) == (pytest.approx(0.18), pytest.approx(0.28))
    assert zoom_windows(0.0, 10.0)[1] == (0.0, 2.0)  # clipped at the start of the run
    assert zoom_windows(9.5, 10.0)[1] == (9.0, 10.0)  # clipped at the end
    for onset in (math.inf, 10.0, 12.0):  # no fault inside the run: its second half
        assert zoom_windows(onset, 10.0)[1] == (5.0, 10.0)


@pytest.mark.parametrize("kind", ["tracking", "control"])
def test_zoom_columns_use_the_run_relative_windows(kind: str, runs: dict[str, Result]) -> None:
    with figure_style():
        fig = comparison_figure(kind, runs)
    initial, post = zoom_windows(0.2, 0.4)
    assert fig.axes[1].get_xlim() == pytest.approx(initial)
    assert fig.axes[2].get_xlim() == pytest.approx(post)
    assert fig.axes[0].get_xlim() == pytest.approx((0.0, 0.4))


def test_zoom_column_frames_the_curves(runs: dict[str, Result]) -> None:
    """The zoom panel's y-range covers every curve inside its time window, and no more than 13 %."""
    with figure_style():
        fig = comparison_figure("tracking", runs)
    zoom = fig.axes[2]  # post-fault zoom of joint 1
    lo, hi = zoom.get_ylim()
    t0, t1 = zoom.get_xlim()
    first = next(iter(runs.values()))
    window = (first.t >= t0) & (first.t <= t1)
    values = np.concatenate(
        [first.q_ref[window, 0]]
        + [(r.q_ref + r.e1)[(r.t >= t0) & (r.t <= t1), 0] for r in runs.values()]
    )
    span = values.max() - values.min()
    assert lo <= values.min() and hi >= values.max()
    assert (hi - lo) <= 1.13 * span


def test_errors_figure_has_log_magnitude_panels(runs: dict[str, Result]) -> None:
    """|e| on a log scale keeps a 1e-6 error visible next to a 0.1 one."""
    with figure_style():
        fig = comparison_figure("errors", runs)
    scales = [ax.get_yscale() for ax in fig.axes]
    assert scales == ["linear", "log", "linear", "log"] * 2
    log_e1 = fig.axes[1]
    lo, hi = log_e1.get_ylim()
    smallest = min(float(np.min(np.abs(r.e1[:, 0])[np.abs(r.e1[:, 0]) > 0])) for r in runs.values())
    assert hi >= max(float(np.max(np.abs(r.e1[:, 0]))) for r in runs.values())
    assert lo <= max(smallest, hi * 1e-9) * 1.0001  # down to nine decades below the top
    for line in log_e1.get_lines():
        if line.get_linestyle() != ":":
            assert np.all(np.asarray(line.get_ydata()) > 0)


# Machado, Oliveira & Fernandes (2009), severity 1.0, on linear sRGB.
_VISION = {
    "normal": np.eye(3),
    "protanopia": np.array(
        [[0.152286, 1.052583, -0.204868], [0.114503, 0.786281, 0.099216],
         [-0.003882, -0.048116, 1.051998]]
    ),
    "deuteranopia": np.array(
        [[0.367322, 0.860646, -0.227968], [0.280085, 0.672501, 0.047413],
         [-0.011820, 0.042940, 0.968881]]
    ),
}  # fmt: skip


def _lab(hex_colour: str, vision: np.ndarray) -> np.ndarray:
    """CIELAB (D65) of an sRGB colour as seen with the given vision matrix."""
    c = np.array([int(hex_colour[i : i + 2], 16) for i in (1, 3, 5)]) / 255.0
    c = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    c = np.clip(vision @ c, 0.0, 1.0)
    xyz = np.array([[0.4124, 0.3576, 0.1805], [0.2126, 0.7152, 0.0722], [0.0193, 0.1192, 0.9505]])
    x, y, z = xyz @ c / np.array([0.95047, 1.0, 1.08883])
    f = [t ** (1 / 3) if t > (6 / 29) ** 3 else t / (3 * (6 / 29) ** 2) + 4 / 29 for t in (x, y, z)]
    return np.array([116 * f[1] - 16, 500 * (f[0] - f[1]), 200 * (f[1] - f[2])])


def min_colour_distance(palette: dict[str, str]) -> float:
    """Smallest CIE76 ΔE between two colours of the palette, over the three visions."""
    return min(
        float(np.linalg.norm(_lab(palette[a], m) - _lab(palette[b], m)))
        for m in _VISION.values()
        for a in palette
        for b in palette
        if a < b
    )


def test_each_controller_has_a_fixed_distinct_colour(runs: dict[str, Result]) -> None:
    keys = ("aftsmc", "aftsmc-tuned", "ref25", "ref27", "smc", "ctc")
    assert set(keys) <= set(CONTROLLER_COLOURS)
    # Apart for normal, protanope and deuteranope vision; matplotlib's tab10 picks of the
    # old figures came within ΔE 5 (green/orange for a protanope).
    old = {"a": "#d62728", "b": "#9467bd", "c": "#1f77b4", "d": "#2ca02c", "e": "#ff7f0e",
           "f": "#8c564b"}  # fmt: skip
    assert min_colour_distance(old) < 5.0  # the yardstick tells the old palette apart
    assert min_colour_distance({k: CONTROLLER_COLOURS[k] for k in keys}) > 15.0

    def colours(results: dict[str, Result]) -> dict[str, str]:
        with figure_style():
            fig = comparison_figure("tracking", results)
        legend = fig.legends[0]
        labels = [t.get_text() for t in legend.get_texts()]
        handles = legend.legend_handles
        return {lab: str(h.get_color()).upper() for lab, h in zip(labels, handles, strict=True)}

    forward = colours(runs)
    backward = colours(dict(reversed(list(runs.items()))))
    for key, result in runs.items():
        label = result.controller["label"]
        assert forward[label] == backward[label] == CONTROLLER_COLOURS[key].upper(), key


def test_is_chattering_tells_switching_from_smooth() -> None:
    t = np.arange(0.0, 1.0, 5e-4)
    smooth = 100.0 * np.sin(2.0 * np.pi * t)
    switching = smooth + 5.0 * np.where(np.arange(t.size) % 2 == 0, 1.0, -1.0)
    assert not is_chattering(t, smooth)
    assert not is_chattering(t, np.exp(-20.0 * t))  # a fast but smooth transient
    # total variation 2 * 5 per step against ~400 N m/s of the sinusoid: chattering
    assert is_chattering(t, switching)


def test_chattering_curve_is_a_band_under_its_mean(runs: dict[str, Result]) -> None:
    from matplotlib.collections import PolyCollection

    base = runs["aftsmc"]
    flip = np.where(np.arange(base.t.size) % 2 == 0, 1.0, -1.0)[:, None]
    label = {**base.controller, "label": "switching"}
    noisy = dataclasses.replace(base, tau=base.tau + 50.0 * flip, controller=label)
    with figure_style():
        fig = comparison_figure("control", {"aftsmc": base, "ref25": noisy})
    full = fig.axes[0]
    bands = [c for c in full.collections if isinstance(c, PolyCollection)]
    assert len(bands) == 1 and bands[0].get_alpha() < 0.5
    curves = {line.get_label(): line for line in full.get_lines() if line.get_linestyle() != ":"}
    smooth, mean = curves[base.controller["label"]], curves[noisy.controller["label"]]
    # underneath: band below the chattering curve's mean, both below the smooth curve
    assert bands[0].get_zorder() < mean.get_zorder() < smooth.get_zorder()
    assert mean.get_linewidth() < smooth.get_linewidth()
    # the band spans the switching: +-50 N m around the mean
    ys = bands[0].get_paths()[0].vertices[:, 1]
    assert ys.max() - ys.min() >= 100.0
    assert "chattering" in fig.legends[0].get_title().get_text()


def test_tuned_and_paper_gains_are_named_in_the_legend(runs: dict[str, Result]) -> None:
    both = {"aftsmc": runs["aftsmc"], "aftsmc-tuned": runs["aftsmc"], "ref25": runs["ref25"]}
    labels = run_labels(both)
    assert labels["aftsmc"] == "AFTSMC (paper gains)"
    assert labels["aftsmc-tuned"] == "AFTSMC (tuned gains)"
    assert labels["ref25"] == runs["ref25"].controller["label"]
    assert run_labels({"aftsmc": runs["aftsmc"]})["aftsmc"] == runs["aftsmc"].controller["label"]


def test_seven_joint_figures_stay_readable_in_height(runs: dict[str, Result]) -> None:
    """Seven joints: one row per joint, the figure at most 1500 px tall."""
    base = runs["aftsmc"]
    wide = {name: np.tile(getattr(base, name), (1, 4))[:, :7] for name in
            ("q", "v", "a", "q_ref", "v_ref", "a_ref", "tau", "tau_applied", "saturated",
             "e1", "e2")}  # fmt: skip
    seven = dataclasses.replace(base, joint_names=tuple(f"j{i}" for i in range(7)), **wide)
    for kind in FIGURE_KINDS:
        with figure_style():
            fig = comparison_figure(kind, {"aftsmc": seven})
        width, height = fig.get_size_inches() * fig.dpi
        assert len(fig.axes) == 7 * columns(kind)
        assert height <= 1500 and width <= 1500, (kind, width, height)


def test_unknown_kind_and_empty_results() -> None:
    with pytest.raises(ParameterError, match="tracking, errors, control"):
        comparison_figure("bode", {})
    with pytest.raises(ParameterError, match="at least one result"):
        comparison_figure("errors", {})


def test_pngs_are_written_and_byte_identical(runs: dict[str, Result], tmp_path: Path) -> None:
    first = comparison_figures(runs, tmp_path / "a", prefix="exp")
    second = comparison_figures(runs, tmp_path / "b", prefix="exp")
    assert [p.name for p in first] == [f"exp-{kind}.png" for kind in FIGURE_KINDS]
    for a, b in zip(first, second, strict=True):
        data = a.read_bytes()
        assert data.startswith(PNG_SIGNATURE) and len(data) > 10_000
        assert data == b.read_bytes()
        assert b"Software" not in data  # no matplotlib version stamp


def test_no_display_needed_and_import_stays_light(tmp_path: Path) -> None:
    """In a process with no display and an interactive backend requested, figures still
    render (Agg canvas, no pyplot); importing pinftc does not load matplotlib."""
    script = textwrap.dedent(
        f"""
        import dataclasses, sys
        import pinftc, pinftc.reproduce, pinftc.report
        assert "matplotlib" not in sys.modules, "import pinftc loaded matplotlib"
        from pinftc.plotting import comparison_figures
        result = pinftc.simulate(pinftc.paper_scenario(duration=0.05), "ctc")
        paths = comparison_figures({{"ctc": result}}, {str(tmp_path)!r}, prefix="x")
        assert "matplotlib.pyplot" not in sys.modules
        print(len(paths))
        """
    )
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env["MPLBACKEND"] = "TkAgg"  # would fail without a display if pyplot were used
    out = subprocess.run(
        [sys.executable, "-c", script], env=env, capture_output=True, text=True, check=False
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "3"
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "x-control.png",
        "x-errors.png",
        "x-tracking.png",
    ]


def test_reproduce_colours_are_far_apart() -> None:
    """Issue 8 item 18: AFTSMC (vermillion) and Ref. [25] (orange) were ΔE 18 apart."""
    from pinftc.reproduce import COMPARED_CONTROLLERS, TUNED_KEY

    keys = (*COMPARED_CONTROLLERS, TUNED_KEY)
    assert min_colour_distance({"a": "#D55E00", "b": "#E69F00"}) < 20.0  # the old pair
    assert min_colour_distance({k: CONTROLLER_COLOURS[k] for k in keys}) > 35.0


def _tinted_fraction(fig: object, ax: object, colour: str, alpha: float) -> float:
    """Fraction of an axes' pixels painted with ``colour`` at ``alpha`` over white."""
    canvas = fig.canvas  # type: ignore[attr-defined]
    canvas.draw()
    rgba = np.asarray(canvas.buffer_rgba(), dtype=float)[..., :3]
    box = ax.get_window_extent()  # type: ignore[attr-defined]
    height = rgba.shape[0]
    x0, x1 = int(box.x0) + 2, int(box.x1) - 2
    y0, y1 = height - int(box.y1) + 2, height - int(box.y0) - 2
    panel = rgba[y0:y1, x0:x1]
    c = np.array([int(colour[i : i + 2], 16) for i in (1, 3, 5)], dtype=float)
    tint = (1.0 - alpha) * 255.0 + alpha * c
    return float(np.mean(np.all(np.abs(panel - tint) <= 4.0, axis=-1)))


def test_a_wide_chattering_band_does_not_paint_a_zoom_panel(runs: dict[str, Result]) -> None:
    """Issue 8 item 18: a ±500 N m switching band filled the whole zoom panel.

    Counted on the rendered pixels: the band's tint may cover at most half of a zoom
    panel; the band is named in a note instead, and still shaded in the full-run panel.
    """
    base = runs["aftsmc"]
    flip = np.where(np.arange(base.t.size) % 2 == 0, 1.0, -1.0)[:, None]
    label = {**base.controller, "label": "switching"}
    noisy = dataclasses.replace(base, tau=base.tau + 500.0 * flip, controller=label)
    with figure_style():
        fig = comparison_figure("control", {"aftsmc": base, "ref25": noisy})
    colour = CONTROLLER_COLOURS["ref25"]
    full, start, post = fig.axes[3:6]  # joint 2: its torque is small next to ±500 N m
    assert _tinted_fraction(fig, full, colour, 0.15) > 0.05  # shaded where it fits
    for zoom in (start, post):
        assert _tinted_fraction(fig, zoom, colour, 0.15) < 0.5, zoom.get_title()
        notes = [t.get_text() for t in zoom.texts]
        assert any("off scale" in n for n in notes), (zoom.get_title(), notes)
        # the note gives the band's true range: about ±500 N m about the smooth torque
        (note,) = [n for n in notes if "off scale" in n]
        low, high = (float(x) for x in note.removeprefix("band ").split(", ")[0].split(" to "))
        assert low < -400.0 and high > 400.0
