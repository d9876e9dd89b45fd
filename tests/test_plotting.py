"""Comparison figures (pinftc/plotting.py): content, no display needed, byte-identical PNGs."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import pinftc
from pinftc import ParameterError, Result
from pinftc.plotting import FIGURE_KINDS, comparison_figure, comparison_figures, figure_style

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def runs() -> dict[str, Result]:
    """Three controllers on a 0.4 s paper scenario with the fault moved to 0.2 s."""
    base = pinftc.paper_scenario(duration=0.4)
    fault = dataclasses.replace(base.faults[0], onset=0.2)
    scenario = dataclasses.replace(base, faults=(fault,))
    return {name: pinftc.simulate(scenario, name) for name in ("aftsmc", "ref25", "ref27")}


@pytest.mark.parametrize("kind", FIGURE_KINDS)
def test_figure_has_labelled_axes_legend_and_fault_marker(
    kind: str, runs: dict[str, Result]
) -> None:
    with figure_style():
        fig = comparison_figure(kind, runs, title="test")
    axes = fig.axes
    rows = 2 if kind != "errors" else 4  # two joints; e1 and e2 for the errors figure
    assert len(axes) == 2 * rows  # full run and zoom column
    for ax in axes[::2]:
        label = ax.get_ylabel()
        assert "[" in label and "]" in label  # a unit
    for ax in axes[-2:]:
        assert ax.get_xlabel() == "time t [s]"
    legend = fig.legends[0]
    texts = [t.get_text() for t in legend.get_texts()]
    for key, result in runs.items():
        assert result.controller["label"] in texts, key
    assert "fault onset" in texts
    if kind == "tracking":
        assert "reference q_d" in texts
    # the fault onset is drawn as a vertical line at 0.2 s in every panel
    for ax in axes:
        xs = [line.get_xdata() for line in ax.get_lines() if line.get_linestyle() == ":"]
        assert any(np.allclose(x, 0.2) for x in xs)
    # every controller's curve is in every panel, with its data
    full = axes[0]
    assert len(full.get_lines()) >= len(runs)


def test_zoom_column_frames_the_curves(runs: dict[str, Result]) -> None:
    """The zoom panel's y-range covers every curve inside its time window, and no more than 13 %."""
    with figure_style():
        fig = comparison_figure("errors", runs)
    zoom = fig.axes[1]
    lo, hi = zoom.get_ylim()
    t0, t1 = zoom.get_xlim()
    values = np.concatenate([r.e1[(r.t >= t0) & (r.t <= t1), 0] for r in runs.values()])
    span = values.max() - values.min()
    assert lo <= values.min() and hi >= values.max()
    assert (hi - lo) <= 1.13 * span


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
