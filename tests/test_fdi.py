"""Fault detection and isolation: the generalized-momentum observer (S25), docs/method.md.

Known answers on the two-link arm with the exact model (nominal = plant) and no friction,
where (S25) gives ṙ = K_O (ψ + τ_d − r) exactly: the residual is a first-order low-pass of
the disturbance and of the torque the faulty actuator did not deliver.
"""

from __future__ import annotations

import dataclasses
import math
import textwrap

import numpy as np
import pytest
import tomllib
from _truths import exact_model_scenario

import pinftc
from pinftc.errors import ParameterError, ScenarioError
from pinftc.faults import LossOfEffectiveness
from pinftc.fdi import MomentumObserver, ResidualObserver
from pinftc.scenario_file import parse_scenario

POSE = np.array([0.3, 0.2])
HOLD = pinftc.references.SinusoidalReference(
    amplitude=[0.0, 0.0], frequency=[1.0, 1.0], offset=POSE
)
CTC = {"kp": 100.0, "kd": 20.0}


def _scenario(two_link, *, faults=(), disturbance=None, detector=None, duration=2.0):
    return exact_model_scenario(
        two_link,
        HOLD,
        q0=POSE,
        v0=np.zeros(2),
        duration=duration,
        step=1e-3,
        faults=tuple(faults),
        disturbance=disturbance,
        detector=detector,
    )


def test_residual_is_the_low_pass_of_the_disturbance_and_no_fault_is_detected(two_link):
    """τ_d = A sin(ωt): r = A k/(k²+ω²) (k sin ωt − ω cos ωt + ω e^{−kt}), below A always."""
    amp, omega, k = np.array([2.0, 4.0]), math.pi, 20.0
    disturbance = pinftc.disturbances.SinusoidalDisturbance(amplitude=amp, frequency=omega)
    detector = MomentumObserver(gain=k, threshold=(1.05 * amp).tolist())
    result = pinftc.simulate(
        _scenario(two_link, disturbance=disturbance, detector=detector), "ctc", gains=CTC
    )
    t = result.t[:, None]
    expected = (
        amp * k / (k**2 + omega**2)
        * (k * np.sin(omega * t) - omega * np.cos(omega * t) + omega * np.exp(-k * t))
    )  # fmt: skip
    np.testing.assert_allclose(result.residual, expected, rtol=0, atol=1e-5)  # measured 1.2e-6
    assert math.isnan(result.detected_at) and result.isolated_joints == ()
    metrics = result.metrics()
    assert math.isnan(metrics["detection_delay"])
    assert metrics["false_alarm"] == 0.0 and metrics["isolation_correct"] == 1.0


def test_auto_threshold_without_a_fault_never_detects(two_link):
    disturbance = pinftc.disturbances.SinusoidalDisturbance(amplitude=[2.0, 4.0], frequency=math.pi)
    scenario = _scenario(two_link, disturbance=disturbance, detector=MomentumObserver())
    result = pinftc.simulate(scenario, "ctc", gains=CTC)
    calibration = result.detection["calibration"]
    # The fault-free run is this run: θ = 3 max|r| over the calibration window.
    window = result.t >= calibration["from"]
    level = np.abs(result.residual[window]).max(axis=0)
    np.testing.assert_allclose(calibration["fault_free_max"], level, rtol=1e-12)
    np.testing.assert_allclose(result.detection["threshold_used"], 3 * level, rtol=1e-12)
    assert result.detection["detected_at"] is None
    assert result.metrics()["false_alarm"] == 0.0


def _step_fault_run(two_link, threshold, gain=50.0, kappa=0.3, onset=0.5, duration=2.0):
    fault = LossOfEffectiveness(joints=["joint1"], onset=onset, rate=math.inf, kappa=kappa)
    detector = MomentumObserver(gain=gain, threshold=threshold, dwell=2)
    scenario = _scenario(two_link, faults=[fault], detector=detector, duration=duration)
    return pinftc.simulate(scenario, "ctc", gains=CTC)


def test_step_loss_of_effectiveness_is_detected_when_the_observer_gain_predicts(two_link):
    """ψ = −κ τ from T_k: r_1 = LP(ψ_1), r_2 = 0; the delay t_d = T_k − ln(1 − θ/|ψ|)/k_O."""
    onset, gain, kappa = 0.5, 50.0, 0.3
    probe = _step_fault_run(two_link, [1e9, 1e9], gain, kappa, onset, duration=0.6)
    k0 = int(np.flatnonzero(probe.t >= onset)[0])
    psi0 = abs(probe.tau_applied[k0, 0] - probe.tau[k0, 0])  # |ψ| at the onset
    assert psi0 == pytest.approx(kappa * abs(probe.tau[k0, 0]))
    theta = 0.5 * psi0
    result = _step_fault_run(two_link, [theta, 1e9], gain, kappa, onset)
    psi = result.tau_applied - result.tau
    # The residual is the low-pass of what the actuator did not deliver (exact model).
    # ψ starts at T_k (a sample): ẏ = k(ψ − y), y(T_k) = 0, trapezoid over the samples after it.
    k1 = int(np.flatnonzero(result.t >= onset)[0])
    expected = np.zeros_like(psi)
    for k in range(k1 + 1, len(result.t)):
        half = 0.5 * (result.t[k] - result.t[k - 1])
        rate = gain * (psi[k - 1] + psi[k] - expected[k - 1])
        expected[k] = (expected[k - 1] + half * rate) / (1 + half * gain)
    np.testing.assert_allclose(result.residual, expected, rtol=0, atol=1e-3 * psi0)
    np.testing.assert_allclose(result.residual[:, 1], 0.0, atol=1e-6 * psi0)
    # Predicted crossing with |ψ(T_k)|; bounded by the smallest and largest |ψ| meanwhile.
    predicted = onset - math.log(1 - theta / psi0) / gain
    window = (result.t >= onset) & (result.t <= predicted + 0.01)
    psi_lo, psi_hi = np.abs(psi[window, 0]).min(), np.abs(psi[window, 0]).max()
    t_early = onset - math.log(1 - theta / psi_hi) / gain
    t_late = onset - math.log(1 - theta / psi_lo) / gain
    h, dwell = 1e-3, 2
    crossing = result.detected_at - (dwell - 1) * h  # detected_at is the decision sample
    assert t_early - h <= crossing <= t_late + h
    assert crossing == pytest.approx(predicted, abs=2e-3)  # ln 2 / 50 = 13.9 ms after onset
    assert result.isolated_joints == ("joint1",)
    metrics = result.metrics()
    assert metrics["detection_delay"] == pytest.approx(result.detected_at - onset)
    assert metrics["false_alarm"] == 0.0 and metrics["isolation_correct"] == 1.0
    # κ̂ → κ on the faulty joint, 0 on the healthy one.
    assert result.kappa_hat[-1, 0] == pytest.approx(kappa, abs=1e-3)
    # Joint 2 holds |τ_2| = 8.6 N m, under the floor 5 % of 500 N m: κ̂_2 is undefined.
    assert np.abs(result.tau[:, 1]).max() < 0.05 * 500
    assert np.all(np.isnan(result.kappa_hat[:, 1]))


def test_auto_threshold_detects_and_isolates_the_step_fault(two_link):
    result = _step_fault_run(two_link, "auto")
    assert result.isolated_joints == ("joint1",)
    assert 0 < result.metrics()["detection_delay"] < 0.01
    assert result.metrics()["false_alarm"] == 0.0


def test_the_online_observer_is_the_one_the_simulator_uses(two_link):
    result = _step_fault_run(two_link, "auto", duration=1.0)
    observer = ResidualObserver(two_link, 50.0)
    online = [
        observer.update(float(t), q, v, tau)
        for t, q, v, tau in zip(
            result.t, result.q_measured, result.v_measured, result.tau, strict=True
        )
    ]
    np.testing.assert_array_equal(np.array(online), result.residual)
    with pytest.raises(ParameterError, match="previous sample"):
        observer.update(0.5, POSE, np.zeros(2), np.zeros(2))


def test_detector_round_trips_and_saves(two_link, tmp_path):
    result = _step_fault_run(two_link, "auto", duration=0.8)
    assert result.scenario["detector"]["kind"] == "momentum_observer"
    assert MomentumObserver.from_dict(result.scenario["detector"]) == MomentumObserver(gain=50.0)
    result.save(tmp_path / "r")
    loaded = pinftc.Result.load(tmp_path / "r")
    np.testing.assert_array_equal(loaded.residual, result.residual)
    assert loaded.detected_at == result.detected_at
    assert loaded.metrics()["isolation_correct"] == 1.0


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"gain": 0.0}, "gain"),
        ({"threshold": "sometimes"}, "threshold"),
        ({"threshold": -1.0}, "threshold"),
        ({"dwell": 0}, "dwell"),
        ({"torque_floor": 1.5}, "torque_floor"),
        ({"calibration_start": -1.0}, "calibration_start"),
    ],
)
def test_bad_detector_settings_are_typed_errors(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        MomentumObserver(**kwargs)


def test_detector_table_in_a_scenario_file():
    text = textwrap.dedent(
        """
        [robot]
        name = "two_link"
        [detector]
        kind = "momentum_observer"
        gain = 30.0
        threshold = [5.0, 2.0]
        dwell = 3
        """
    )
    scenario = parse_scenario(tomllib.loads(text)).scenario
    assert scenario.detector == MomentumObserver(gain=30.0, threshold=[5.0, 2.0], dwell=3)
    bad = text.replace("threshold = [5.0, 2.0]", "threshold = [5.0]\nmystery = 1")
    with pytest.raises(ScenarioError) as info:
        parse_scenario(tomllib.loads(bad))
    assert "detector.mystery is not a known key" in str(info.value)
    assert dataclasses.replace(scenario, detector=None).detector is None


def test_residual_figure_shows_threshold_onset_and_detection(two_link, tmp_path):
    from pinftc.plotting import comparison_figures, residual_figure

    result = _step_fault_run(two_link, [10.0, 10.0], duration=0.8)
    fig = residual_figure(result)
    axes = fig.axes
    assert len(axes) == 2
    lines = axes[0].get_lines()
    labels = [line.get_label() for line in lines]
    assert labels == ["|r| (S25)", "threshold θ", "fault onset", "detection"]
    assert lines[1].get_ydata()[0] == 10.0
    assert lines[2].get_xdata()[0] == 0.5 and lines[3].get_xdata()[0] == result.detected_at
    assert "isolated: joint1" in fig.get_suptitle()
    paths = comparison_figures({"ctc": result}, tmp_path, prefix="x")
    assert paths[-1].name == "x-residual-ctc.png" and paths[-1].stat().st_size > 0
    plain = dataclasses.replace(result, residual=None)
    with pytest.raises(ParameterError, match="detector"):
        residual_figure(plain)


def test_playback_page_marks_the_detection_on_the_isolated_joint(two_link, tmp_path):
    from _viewer_support import animation_clips, html_commands, track

    from pinftc.viewer import record_html

    result = _step_fault_run(two_link, [10.0, 10.0], duration=0.8)
    page = record_html(result, tmp_path / "run.html", robot=two_link)
    clips = animation_clips(html_commands(page))
    times, shown = track(clips["/meshcat/pinftc/detected/joint1/<object>"], ".visible")
    before = [s for t, s in zip(times, shown, strict=True) if t < result.detected_at - 1 / 30]
    after = [s for t, s in zip(times, shown, strict=True) if t >= result.detected_at]
    assert before and not any(before) and after and all(after)
    assert not any("detected/joint2" in p for p in clips)
    assert f"fault detected at t = {result.detected_at:g} s on joint1" in page.read_text()


def test_detector_and_feasibility_on_the_mujoco_plant(two_link):
    """The detector runs over any plant's logged run, and lock-in-place works there too."""
    import mujoco  # noqa: F401

    fault = LossOfEffectiveness(joints=["joint1"], onset=0.3, rate=math.inf, kappa=0.3)
    scenario = dataclasses.replace(
        _scenario(two_link, faults=[fault], detector=MomentumObserver(gain=50.0), duration=0.6),
        mode=pinftc.SampledMode(period=1e-3),
        integrator="rk4",
    )
    result = pinftc.simulate(scenario, "ctc", gains=CTC, plant="mujoco")
    assert result.feasibility["feasible"] is True
    assert result.isolated_joints == ("joint1",)
    assert 0 < result.metrics()["detection_delay"] < 0.02
    assert result.metrics()["false_alarm"] == 0.0
    # Lock-in-place (S23) runs on MuJoCo too: the one sampled loop records the command
    # into the plant's fault model, which holds the last command before the onset.
    locked = dataclasses.replace(scenario, faults=(pinftc.faults.LockInPlace(onset=0.3),))
    on_mujoco = pinftc.simulate(locked, "ctc", gains=CTC, plant="mujoco")
    after = on_mujoco.t >= 0.3
    held = on_mujoco.tau[np.flatnonzero(~after)[-1]]
    np.testing.assert_array_equal(
        on_mujoco.tau_applied[after], np.broadcast_to(held, (after.sum(), 2))
    )
    on_pinocchio = pinftc.simulate(locked, "ctc", gains=CTC)
    np.testing.assert_allclose(on_mujoco.q, on_pinocchio.q, rtol=0, atol=1e-9)


def test_a_fault_after_the_end_of_the_run_is_not_in_it(two_link):
    """Only faults with their onset inside the run count as truly faulty (S25 metrics)."""
    # A fault at 5 s in a 2 s run: no fault in the run at all.
    late = LossOfEffectiveness(joints=["joint2"], onset=5.0, rate=math.inf, kappa=0.3)
    quiet = pinftc.simulate(
        _scenario(two_link, faults=[late], detector=MomentumObserver(), duration=2.0),
        "ctc",
        gains=CTC,
    )
    assert quiet.detection["faulty_joints"] == []
    assert quiet.detected_at is None or math.isnan(quiet.detected_at)
    metrics = quiet.metrics()
    assert math.isnan(metrics["detection_delay"])
    assert metrics["false_alarm"] == 0.0  # judged as a fault-free run: nothing detected
    assert metrics["isolation_correct"] == 1.0  # documented: without a fault, nothing isolated
    # The step fault on joint 1 at 0.5 s plus the late one on joint 2: isolation is judged
    # against joint 1 alone.
    step = LossOfEffectiveness(joints=["joint1"], onset=0.5, rate=math.inf, kappa=0.3)
    both = pinftc.simulate(
        _scenario(two_link, faults=[step, late], detector=MomentumObserver(), duration=2.0),
        "ctc",
        gains=CTC,
    )
    assert both.detection["faulty_joints"] == ["joint1"]
    assert both.isolated_joints == ("joint1",)
    assert both.metrics()["isolation_correct"] == 1.0
    assert both.metrics()["false_alarm"] == 0.0
    assert 0 < both.metrics()["detection_delay"] < 0.01
