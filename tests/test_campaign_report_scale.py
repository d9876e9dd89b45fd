"""Campaign reports for large and sampled campaigns (issue 21): bounded figures, quantile
bins, recovery against severity with Wilson intervals (S29), where recovery stops, and
not-converged and infeasible runs counted apart; from stores filled by hand."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import pinftc
from pinftc.campaign.coordinator import CampaignResult
from pinftc.campaign.report import Z95, level_bins, wilson_interval, write_report
from pinftc.campaign.runs import RunRecord, RunSpec
from pinftc.campaign.store import Store


# ----------------------------------------------------------------------------- Wilson (S29)
def test_wilson_interval_matches_newcombes_published_values() -> None:
    # R. G. Newcombe, Stat. Med. 17 (1998) 857-872, Table I, method 3 (Wilson score)
    for (k, n), (low, high) in {
        (81, 263): (0.2553, 0.3662),
        (15, 148): (0.0624, 0.1605),
        (0, 20): (0.0, 0.1611),
        (1, 29): (0.0061, 0.1718),
    }.items():
        got = wilson_interval(k, n)
        assert got[0] == pytest.approx(low, abs=5e-5) and got[1] == pytest.approx(high, abs=5e-5)


@pytest.mark.parametrize("n", [1, 2, 7, 18, 512])
def test_wilson_interval_closed_forms_at_the_ends_and_symmetry(n: int) -> None:
    z2 = 1.959963984540054**2
    assert wilson_interval(0, n) == (0.0, pytest.approx(z2 / (n + z2), rel=1e-12))
    assert wilson_interval(n, n) == (pytest.approx(n / (n + z2), rel=1e-12), 1.0)
    for k in range(0, n + 1, max(1, n // 5)):
        low, high = wilson_interval(k, n)
        mirror = wilson_interval(n - k, n)
        assert low == pytest.approx(1 - mirror[1], abs=1e-12)
        assert 0.0 <= low <= k / n <= high <= 1.0
        # the bounds solve |p_hat - p| = z sqrt(p (1 - p) / n) (the score test's equality)
        for p in (low, high):
            if 0.0 < p < 1.0:
                assert abs(k / n - p) == pytest.approx(Z95 * math.sqrt(p * (1 - p) / n))


@pytest.mark.parametrize(
    ("k", "n", "name"), [(1, 0, "n"), (-1, 5, "k"), (6, 5, "k"), (1.5, 5, "k"), (True, 5, "k")]
)
def test_wilson_interval_refuses_bad_counts(k, n, name) -> None:
    with pytest.raises(pinftc.errors.ParameterError, match=f"^{name} "):
        wilson_interval(k, n)


# ----------------------------------------------------------------------------- helpers
def _spec(kappa: float, onset: float, joints: list[str], controller: str = "aftsmc") -> RunSpec:
    fault = {
        "kind": "loss_of_effectiveness",
        "joints": joints,
        "onset": onset,
        "rate": "inf",
        "kappa": [kappa],
    }
    scenario = {"name": "hand", "faults": [fault], "criteria": {"band": 0.01, "hold": 1.0}}
    levels = {"fault.kappa": kappa, "fault.onset": onset, "fault.joints": joints}
    return RunSpec.make(scenario, controller, {"k": 1.0}, levels)


def _store(folder: Path, rows: list[tuple[RunSpec, str, float, bool | None]]) -> CampaignResult:
    """A campaign folder filled through the store's own API, loaded as a result."""
    with Store(folder) as store:
        store.set_meta(
            {
                "name": "hand",
                "campaign": 'name = "hand"',
                "axes": ["fault.kappa", "fault.onset", "fault.joints"],
                "keys": [s.key for s, *_ in rows],
                "versions": {},
            }
        )
        for spec, outcome, err, feasible in rows:
            record = RunRecord(spec.key, outcome, {}, 0.1, final_error=err, feasible=feasible)
            store.add(spec, record)
    return CampaignResult.load(folder)


def _section(text: str, title: str) -> str:
    return text.split(f"## {title}")[1].split("\n## ")[0]


def _png_size(path: Path) -> tuple[int, int]:
    head = path.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n"
    return int.from_bytes(head[16:20], "big"), int.from_bytes(head[20:24], "big")


# ----------------------------------------------------------------------------- bounded figures
def test_sampled_axes_are_binned_and_every_figure_stays_small(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    rows = []
    for kappa, onset in rng.uniform([0.05, 1.0], [0.95, 4.0], size=(60, 2)):
        outcome = "recovered" if kappa < 0.6 else "degraded"
        rows.append((_spec(float(kappa), float(onset), ["j1"]), outcome, 0.02 * kappa, True))
    result = _store(tmp_path / "c", rows)
    text = write_report(result, html=False).read_text()
    width, height = _png_size(tmp_path / "c" / "figures" / "heatmap-aftsmc.png")
    # at most 12 x 12 cells: (2.4 + 0.9 * 12) x (1.6 + 0.45 * 12) in at 110 dpi
    assert width <= (2.4 + 0.9 * 12) * 110 + 1 and height <= (1.6 + 0.45 * 12) * 110 + 1
    assert "8 quantile bins of its 60 levels" in text
    scatter = tmp_path / "c" / "figures" / "scatter-aftsmc.png"
    assert _png_size(scatter) == (round(6.4 * 110), round(3.6 * 110))
    assert "![aftsmc: 60 runs](figures/scatter-aftsmc.png)" in text
    assert len(text) < 20000


def test_quantile_bins_hold_equal_counts_and_cover_every_value() -> None:
    values = [i / 100 for i in range(100)]  # 100 distinct levels
    labels, bin_of, how = level_bins(values)
    assert how == "8 quantile bins of its 100 levels" and len(labels) == 8
    counts = np.bincount([bin_of(v) for v in values], minlength=8)
    assert counts.sum() == 100 and counts.max() - counts.min() <= 1  # 12 or 13 each
    assert labels[0].startswith("[0, ") and labels[-1].endswith(", 0.99]")
    few, bin_few, how_few = level_bins([0.3, 0.1, 0.2, 0.1])
    assert few == ["0.1", "0.2", "0.3"] and how_few == "" and bin_few(0.2) == 1
    names = [f"n{i % 20}" for i in range(100)] + ["n0"] * 5
    labels, bin_of, how = level_bins(names)
    assert len(labels) == 12 and labels[0] == "n0" and labels[-1] == "other (9 levels)"
    assert bin_of("n0") == 0 and bin_of("n10") == 10 and bin_of("n19") == 11  # n19: other


# ----------------------------------------------------------------------------- counts
def _hand_rows() -> list[tuple[RunSpec, str, float, bool | None]]:
    rows = []
    # joint j1: recovers at kappa 0.1 and 0.2, fails at 0.3, recovers at 0.4 (fault's luck)
    for kappa, outcome in ((0.1, "recovered"), (0.2, "recovered"), (0.3, "degraded")):
        err = 0.005 if outcome == "recovered" else 0.05
        rows.append((_spec(kappa, 2.0, ["j1"]), outcome, err, True))
    rows.append((_spec(0.4, 2.0, ["j1"]), "recovered", 0.004, True))
    # joint j2: never fails among the runs made, one run not converged before the fault
    rows.append((_spec(0.1, 2.0, ["j2"]), "recovered", 0.001, True))
    rows.append((_spec(0.3, 2.0, ["j2"]), "not_converged", 0.03, True))
    # an infeasible failure: not the controller's, counted apart
    rows.append((_spec(0.4, 3.0, ["j2"]), "diverged", math.nan, False))
    rows.append((_spec(0.1, 3.0, ["j1"]), "error", math.nan, None))
    return rows


def test_counts_from_a_hand_filled_store(tmp_path: Path) -> None:
    result = _store(tmp_path / "c", _hand_rows())
    text = write_report(result, html=False).read_text()
    outcomes = _section(text, "Outcomes per controller")
    assert "| controller | recovered | degraded | not_converged | diverged | error |" in outcomes
    assert "| aftsmc | 4 | 1 | 1 | 1 | 1 |" in outcomes
    recovery = _section(text, "Recovery rate per controller and fault kind")
    assert "| aftsmc | 4/8 (50 %; 1 not converged; 1 infeasible) |" in recovery
    assert "1 run(s) were outside the band already when the first fault struck" in recovery
    severity = _section(text, "Recovery against fault severity")
    # counted: not the not-converged, infeasible or error runs
    z2 = Z95**2

    def wilson(k: int, n: int) -> tuple[int, int]:  # the closed form, in whole percent
        p = k / n
        c = (p + z2 / (2 * n)) / (1 + z2 / n)
        h = Z95 / (1 + z2 / n) * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n))
        return round(100 * max(0.0, c - h)), round(100 * min(1.0, c + h))

    field = "kappa"
    expected = {  # severity: (runs counted, recovered, not converged, infeasible, error)
        "0.1": (2, 2, 0, 0, 1),
        "0.2": (1, 1, 0, 0, 0),
        "0.3": (1, 0, 1, 0, 0),
        "0.4": (1, 1, 0, 1, 0),
    }
    for level, (n, k, nc, inf, err) in expected.items():
        lo, hi = wilson(k, n)
        row = (
            f"| aftsmc | loss_of_effectiveness | {field} {level} | {n} | {k} | "
            f"{round(100 * k / n)} % [{lo}, {hi}] | {nc} | {inf} | {err} |"
        )
        assert row in severity, row
    stops = _section(text, "Where recovery stops")
    assert f"| aftsmc | loss_of_effectiveness | j1 | 4 | 0.2 | 0.3 | {field} |" in stops
    assert f"| aftsmc | loss_of_effectiveness | j2 | 1 | 0.1 | never (up to 0.1) | {field} |" in (
        stops
    )


def test_infeasible_cells_are_hatched_in_the_heatmap(tmp_path: Path) -> None:
    def red_pixels(feasible: bool) -> int:
        import matplotlib.image

        rows = [
            (_spec(k, o, ["j1"]), "degraded", 0.05, feasible if k == 0.3 else True)
            for k in (0.1, 0.3)
            for o in (1.0, 2.0)
        ]
        folder = tmp_path / f"c{feasible}"
        text = write_report(_store(folder, rows), html=False).read_text()
        assert "hatched cells hold a run the feasibility check (S26) found infeasible" in text
        image = matplotlib.image.imread(folder / "figures" / "heatmap-aftsmc.png")
        r, g, b = image[..., 0], image[..., 1], image[..., 2]
        return int(np.sum((r > 0.8) & (g < 0.3) & (b < 0.3)))

    # viridis has no red: only the band line on the colour bar, then the hatching + legend
    assert red_pixels(False) > red_pixels(True) + 200


# ----------------------------------------------------------------------------- memory
def test_store_rows_stream_one_row_at_a_time(tmp_path: Path) -> None:
    import tracemalloc

    rows = 80
    padding = "x" * 250_000  # a 250 kB field per spec: 20 MB of specs in the store
    with Store(tmp_path / "c") as store:
        store.db.execute("PRAGMA synchronous=OFF")  # speed only: not what is tested
        for i in range(rows):
            spec = RunSpec.make({"name": f"r{i}", "note": padding}, "ctc", {"k": 1.0}, {})
            store.add(spec, RunRecord(spec.key, "recovered", {}, 0.1, final_error=0.001))
        tracemalloc.start()
        stream = store.rows()
        first = next(stream)
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        assert first["spec"]["scenario"]["note"] == padding
        assert peak < 5 * 250_000  # a few rows' worth, never the 20 MB of all of them
        assert 1 + sum(1 for _ in stream) == rows


def test_campaign_result_keeps_each_spec_once(tmp_path: Path) -> None:
    result = _store(tmp_path / "c", _hand_rows())
    assert len(result.runs) == len(result.rows) == 8
    assert all("spec" not in row for row in result.rows.values())
    assert {r.key for r in result.runs} == set(result.rows)


def test_report_bench_pieces_run(tmp_path: Path) -> None:
    import importlib.util
    import sys

    path = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_report.py"
    spec = importlib.util.spec_from_file_location("_bench_report", path)
    assert spec is not None and spec.loader is not None
    bench = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = bench
    spec.loader.exec_module(bench)
    bench.fill(tmp_path / "c", 16)
    out = bench.measure(tmp_path / "c")
    assert out["rows"] == 16 and out["peak_rss_mb"] >= out["rss_after_imports_mb"] > 0
    assert bench.measure(tmp_path / "c", trace=True)["tracemalloc_peak_mb"] > 0
