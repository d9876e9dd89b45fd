"""Metrics (docs/method.md §8) on synthetic signals whose answers are known in closed form."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pinftc.errors import ParameterError
from pinftc.metrics import METRIC_DEFINITIONS, MetricsConfig, compute_metrics, convergence_time

DT = 1e-3
T = np.round(np.arange(0, 10 + DT / 2, DT), 12)  # 0, 1e-3, ..., 10


def signals(e1, e2=None, tau=None):
    n = e1.shape[1]
    e2 = np.zeros_like(e1) if e2 is None else e2
    tau = np.zeros((T.size, n)) if tau is None else tau
    return e1, e2, tau


def test_convergence_time_of_exponentials():
    """max_i |e_i| = exp(−t) enters the 0.01 band at t = ln 100 and stays: first sample after."""
    e1 = np.column_stack((np.exp(-T), 0.5 * np.exp(-2 * T)))
    m = compute_metrics(T, *signals(e1))
    expected = math.ceil(math.log(100) / DT) * DT
    assert m["convergence_time_e1"] == pytest.approx(expected, abs=1e-12)
    assert m["convergence_time_e2"] == 0.0  # e2 ≡ 0 is inside from the start
    wide = compute_metrics(T, *signals(e1), config=MetricsConfig(band_e1=0.1))
    assert wide["convergence_time_e1"] == pytest.approx(math.ceil(math.log(10) / DT) * DT)


def test_convergence_time_is_the_last_entry_into_the_band():
    """An error that enters the band, leaves it at t = 3 s and comes back at 3.5 s."""
    e = np.zeros((T.size, 1))
    e[T < 1.0, 0] = 1.0
    e[(T >= 3.0) & (T < 3.5), 0] = 0.02
    assert convergence_time(T, e, 0.01, math.inf) == pytest.approx(3.5)
    # samples from the fault onset on do not count: a spike at t >= 5 s is ignored
    e[T >= 5.0, 0] = 10.0
    assert convergence_time(T, e, 0.01, 5.0) == pytest.approx(3.5)
    m = compute_metrics(T, *signals(e), fault_onset=5.0)
    assert m["convergence_time_e1"] == pytest.approx(3.5)
    assert m.t_end == 5.0


def test_never_converging_is_nan():
    e = np.ones((T.size, 2))
    assert math.isnan(convergence_time(T, e, 0.01, math.inf))
    e[:, 1] = 0.0
    e[T >= 4.999, 0] = 0.0  # converges only at the fault onset: too late
    assert math.isnan(convergence_time(T, e, 0.01, 4.999))
    m = compute_metrics(T, *signals(e), fault_onset=4.999)
    d = m.to_dict()
    assert d["values"]["convergence_time_e1"] is None  # NaN -> null in JSON


def test_steady_state_windows_pre_and_post_fault():
    """Pre-fault: [T_end − 1, T_end), T_end = onset; post-fault: the last second, inclusive."""
    e1 = np.zeros((T.size, 2))
    e2 = np.zeros((T.size, 2))
    at = {t: int(round(t / DT)) for t in (3.999, 4.0, 4.5, 5.0, 8.999, 9.0, 10.0)}
    e1[at[3.999], 0] = 9.0  # before the pre-fault window: ignored
    e1[at[4.0], 1] = -0.25  # first sample of the window: counted
    e1[at[4.5], 0] = 0.125
    e1[at[5.0], 0] = 7.0  # the onset itself is excluded from the pre-fault window
    e1[at[8.999], 1] = 5.0  # before the post-fault window
    e1[at[9.0], 0] = 0.0625
    e1[at[10.0], 1] = -0.03125  # last sample: counted
    e2[at[4.5], 1] = -0.5
    e2[at[10.0], 0] = 0.75
    m = compute_metrics(T, e1, e2, np.zeros((T.size, 2)), fault_onset=5.0)
    assert m["steady_state_error_e1"] == 0.25
    assert m["steady_state_error_e2"] == 0.5
    assert m["post_fault_steady_state_error_e1"] == 0.0625  # [9, 10]: t = 8.999 excluded
    assert m["post_fault_steady_state_error_e2"] == 0.75
    shorter = compute_metrics(
        T, e1, e2, np.zeros((T.size, 2)), fault_onset=5.0, config=MetricsConfig(window=0.4)
    )
    assert shorter["steady_state_error_e1"] == 0.0  # [4.6, 5) holds no spike
    assert shorter["post_fault_steady_state_error_e1"] == 0.03125


def test_without_fault_the_pre_fault_window_ends_the_run():
    e1 = np.zeros((T.size, 1))
    e1[-1, 0] = 0.5
    m = compute_metrics(T, *signals(e1))
    assert m.t_end == 10.0
    assert m["steady_state_error_e1"] == 0.5  # last sample included
    assert math.isnan(m["convergence_time_e1"])


def test_peaks_energy_and_integrals():
    e1 = np.column_stack((np.sin(T), np.full(T.size, -0.3)))
    tau = np.column_stack((np.full(T.size, 1.0), np.full(T.size, 2.0)))
    tau[1234, 0] = -40.0
    m = compute_metrics(T, e1, np.zeros_like(e1), tau)
    assert m["peak_u1"] == 40.0
    assert m["peak_u2"] == 2.0
    assert m.per_joint["peak_u"] == [40.0, 2.0]
    # IAE: ∫0^10 |sin t| dt = 3 humps of 2, plus ∫_{3π}^{10} |sin t| dt = 1 − cos(10 − 3π)
    iae_sin = 2 * 3 + (1 - math.cos(10 - 3 * math.pi))
    np.testing.assert_allclose(m.per_joint["iae_e1"], [iae_sin, 3.0], rtol=1e-6)
    assert m["iae_e1"] == pytest.approx(iae_sin + 3.0, rel=1e-6)
    # sample RMS sqrt(mean_k e[k]²) over the N + 1 samples t_k = k h: with
    # Σ_{k=0}^{N} cos(2kh) = sin((N + 1) h) cos(N h) / sin h,
    # Σ sin²(kh) = (N + 1)/2 − sin((N + 1) h) cos(N h) / (2 sin h); constant 0.3 → 0.3
    n = T.size - 1
    sum_sin2 = (n + 1) / 2 - math.sin((n + 1) * DT) * math.cos(n * DT) / (2 * math.sin(DT))
    rms_sin = math.sqrt(sum_sin2 / (n + 1))
    np.testing.assert_allclose(m.per_joint["rms_e1"], [rms_sin, 0.3], rtol=1e-12)
    assert m["rms_e1"] == pytest.approx(rms_sin, rel=1e-12)
    # energy ∫‖τ‖² = (1 + 4)·10, plus the spike's trapezoid share ((40² − 1)·DT)
    assert m["control_energy"] == pytest.approx(50.0 + (1600 - 1) * DT, rel=1e-12)


def test_chattering_index_is_total_variation_per_second():
    tau = np.column_stack((np.sin(T), np.where(np.arange(T.size) % 2 == 0, 1.0, -1.0)))
    m = compute_metrics(T, np.zeros_like(tau), np.zeros_like(tau), tau)
    # TV of sin on [0, 10] = ∫|cos t| dt = 1 + 2 + 2 + (1 − sin 10)  (last extremum at 5π/2)
    tv_sin = np.sum(np.abs(np.diff(np.sin(T))))
    analytic_tv = 6 - math.sin(10)
    assert tv_sin == pytest.approx(analytic_tv, rel=1e-6)
    np.testing.assert_allclose(
        m.per_joint["chattering_index"], [analytic_tv / 10, 2 * (T.size - 1) / 10], rtol=1e-6
    )
    assert m["chattering_index"] == pytest.approx(2 * (T.size - 1) / 10)


def test_saturation_duty():
    sat = np.zeros((T.size, 2), dtype=bool)
    sat[:100, 0] = True
    sat[50:300, 1] = True
    zeros = np.zeros((T.size, 2))
    m = compute_metrics(T, zeros, zeros, zeros, saturated=sat)
    assert m["saturation_duty"] == pytest.approx(300 / T.size)
    assert compute_metrics(T, zeros, zeros, zeros)["saturation_duty"] == 0.0


def test_every_metric_has_a_definition_and_parameters_travel_with_it():
    zeros = np.zeros((T.size, 3))
    m = compute_metrics(T, zeros, zeros, zeros, fault_onset=5.0)
    for key in m.values:
        generic = "peak_u{i}" if key.startswith("peak_u") else key
        assert generic in METRIC_DEFINITIONS, key
    d = m.to_dict()
    assert d["parameters"] == {"band_e1": 0.01, "band_e2": 0.05, "window": 1.0, "t_end": 5.0}
    assert d["definitions"] == METRIC_DEFINITIONS
    assert {"peak_u1", "peak_u2", "peak_u3"} <= set(d["values"])


@pytest.mark.parametrize("field", ["band_e1", "band_e2", "window"])
@pytest.mark.parametrize("value", [0.0, -1.0, float("nan"), float("inf")])
def test_metrics_config_validation(field, value):
    with pytest.raises(ParameterError, match=f"metrics.{field}"):
        MetricsConfig(**{field: value})


def test_post_fault_metrics_need_a_fault_inside_the_run():
    """e1 = t on [0, 10]: post-fault windows start at the onset, never before it."""
    e1 = T.reshape(-1, 1).copy()
    none = compute_metrics(T, *signals(e1))
    late = compute_metrics(T, *signals(e1), fault_onset=10.0)  # onset at the last sample
    for m in (none, late):
        assert math.isnan(m["post_fault_steady_state_error_e1"])
        assert math.isnan(m["post_fault_steady_state_error_e2"])
        assert math.isnan(m["post_fault_peak_e1"])
    mid = compute_metrics(T, *signals(e1), fault_onset=5.0)
    assert mid["post_fault_steady_state_error_e1"] == pytest.approx(10.0)  # max over [9, 10]
    assert mid["post_fault_peak_e1"] == pytest.approx(10.0)


def test_post_fault_peak_sees_the_fault_transient():
    """A bump of 0.3 rad right after a fault at 4 s, settled by the end of the run."""
    e1 = np.zeros((T.size, 2))
    bump = (T >= 4.0) & (T < 4.5)
    e1[bump, 1] = -0.3 * np.sin(np.pi * (T[bump] - 4.0) / 0.5)
    m = compute_metrics(T, *signals(e1), fault_onset=4.0)
    assert m["post_fault_peak_e1"] == pytest.approx(0.3, rel=1e-6)
    assert m["post_fault_steady_state_error_e1"] == 0.0
    e1[T >= 9.0, 0] = 1.0  # before the onset: outside the shrunken window [9.8, 10]
    e1[T >= 9.8, 0] = 0.25
    near_end = compute_metrics(T, *signals(e1), fault_onset=9.8)
    assert near_end["post_fault_steady_state_error_e1"] == pytest.approx(0.25)
    assert "post_fault_peak_e1" in METRIC_DEFINITIONS
