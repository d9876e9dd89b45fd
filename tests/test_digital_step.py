"""DigitalController.step on the compiled law (issue 19 point 4): same numbers, out=, timing."""

from __future__ import annotations

import math
import sys
import tracemalloc
import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import pinftc
from pinftc import loop
from pinftc.defaults import default_reference
from pinftc.errors import ParameterError
from pinftc.loop import DigitalController

DATA = Path(__file__).parent / "data"
sys.path.insert(0, str(DATA))
import make_digital_before as before  # noqa: E402

LAWS = before.CONTROLLERS


def pair(
    robot_name: str, law: str
) -> tuple[pinftc.RobotModel, DigitalController, DigitalController]:
    """The arm, its compiled DigitalController and the same one with compiled=False."""
    robot, ctrl = before.build(robot_name, law)
    generic = DigitalController(
        ctrl.controller,
        ctrl.reference,
        ctrl.period,
        acceleration_filter=ctrl.acceleration_filter,
        torque_limit=ctrl.torque_limit,
        compiled=False,
    )
    return robot, ctrl, generic


@pytest.mark.parametrize("robot_name", before.ROBOTS)
@pytest.mark.parametrize("law", LAWS)
def test_step_equals_the_stored_results_of_the_code_before(robot_name: str, law: str) -> None:
    """The stored inputs replayed: torque, z and diagnostics bit for bit (make_digital_before)."""
    stored = np.load(DATA / "digital_controller_before.npz")
    key = f"{robot_name}-{law}-"
    _, ctrl = before.build(robot_name, law)
    assert ctrl.generic_reason is None
    names = [k[len(key) + 5 :] for k in stored.files if k.startswith(key + "info_")]
    for k in range(before.STEPS):
        tau, info = ctrl.step(
            float(stored[key + "t"][k]),
            stored[key + "q"][k],
            stored[key + "v"][k],
            diagnostics=True,
        )
        np.testing.assert_array_equal(tau, stored[key + "tau"][k])
        np.testing.assert_array_equal(ctrl.z, stored[key + "z"][k])
        assert sorted(info) == sorted(names)
        for name in names:
            np.testing.assert_array_equal(info[name], stored[key + "info_" + name][k], err_msg=name)


@pytest.mark.parametrize("robot_name", before.ROBOTS)
@pytest.mark.parametrize("law", LAWS)
def test_closed_loop_equals_the_generic_path_bit_for_bit(robot_name: str, law: str) -> None:
    """2,000 closed-loop steps (pin.aba, explicit Euler): compiled=False and the compiled step.

    Each drives its own plant from the same start, so any difference would grow; torques,
    z and (every 10th step) the diagnostics agree exactly, with clipping and the filter on.
    """
    robot, ctrl, generic = pair(robot_name, law)
    assert ctrl.generic_reason is None
    assert generic.generic_reason == "compiled=False"
    data = robot.model.createData()
    q, v = before.start(robot, ctrl)
    clipped = 0
    out = np.empty(robot.nv)
    for k in range(2000):
        t = k * ctrl.period
        diagnostics = k % 10 == 0
        if diagnostics:
            tau_g, info_g = generic.step(t, q, v, diagnostics=True)
            tau_c, info_c = ctrl.step(t, q, v, diagnostics=True)
            assert sorted(info_c) == sorted(info_g)
            for name, value in info_g.items():
                np.testing.assert_array_equal(info_c[name], value, err_msg=name)
            clipped += int(np.any(info_g["tau_unclipped"] != tau_g))
        else:
            tau_g = generic.step(t, q, v)
            tau_c = ctrl.step(t, q, v, out=out)
            assert tau_c is out
        np.testing.assert_array_equal(tau_c, tau_g)
        np.testing.assert_array_equal(ctrl.z, generic.z)
        a = pin.aba(robot.model, data, q, v, tau_g)
        q, v = q + ctrl.period * v, v + ctrl.period * a
    assert clipped > 0 or (robot_name, law) == ("panda", "ctc")  # the limit was hit
    assert ctrl.steps == generic.steps == 2000


def test_update_and_step_share_the_state(two_link) -> None:
    """update() (sampled mode) between compiled steps: the same numbers as generic steps."""
    _, ctrl, generic = pair("two_link", "aftsmc")
    assert ctrl.generic_reason is None  # the compiled step is the one under test
    q, v = before.start(two_link, ctrl)
    for k in range(6):
        t = k * ctrl.period
        vk = v + 0.01 * k
        tau_c = ctrl.update(t, q, vk, ctrl.period).tau if k in (2, 3) else ctrl.step(t, q, vk)
        np.testing.assert_array_equal(tau_c, generic.step(t, q, vk))
        np.testing.assert_array_equal(ctrl.z, generic.z)


def test_generic_reasons(two_link, kinova) -> None:
    """Why the compiled step is not taken, for each fall-back."""
    reference = default_reference(two_link)
    aftsmc = pinftc.make_controller("aftsmc", two_link, reference=reference)
    assert DigitalController(aftsmc, reference, 1e-3, compiled=False).generic_reason == (
        "compiled=False"
    )
    with warnings.catch_warnings():  # the paper's λ is outside the proof's range: known
        warnings.simplefilter("ignore", pinftc.errors.PinftcWarning)
        windup = pinftc.make_controller(
            "aftsmc", two_link, {**aftsmc.gains.to_dict(), "anti_windup": "conditional"}
        )
    reason = DigitalController(windup, reference, 1e-3).generic_reason
    assert reason is not None and "anti-windup" in reason

    class Custom(pinftc.references.SinusoidalReference):
        def __call__(self, t):  # noqa: ANN001, ANN204
            return super().__call__(t)

    custom = Custom(amplitude=[0.1, 0.1], frequency=[1.0, 1.0])
    reason = DigitalController(aftsmc, custom, 1e-3).generic_reason
    assert reason is not None and ("Custom" in reason or "compiled form" in reason)
    arm = pinftc.make_controller("ctc", kinova)
    reason = DigitalController(arm, default_reference(kinova), 1e-3).generic_reason
    assert reason is not None and "Euclidean" in reason


@pytest.mark.parametrize("compiled", [True, False])
def test_out_is_written_and_returned(two_link, compiled: bool) -> None:
    reference = default_reference(two_link)
    controller = pinftc.make_controller("aftsmc", two_link.scaled(0.98), reference=reference)
    ctrl = DigitalController(controller, reference, 1e-3, compiled=compiled)
    twin = DigitalController(controller, reference, 1e-3, compiled=compiled)
    out = np.full(2, np.nan)
    q, v = np.array([0.3, -0.2]), np.array([0.1, 0.0])
    assert ctrl.step(0.0, q, v, out=out) is out
    np.testing.assert_array_equal(out, twin.step(0.0, q, v))
    tau, info = ctrl.step(1e-3, q, v, out=out, diagnostics=True)
    assert tau is out
    np.testing.assert_array_equal(out, twin.step(1e-3, q, v))


@pytest.mark.parametrize(
    ("bad", "what"),
    [
        (np.zeros(3), "shape (3,)"),
        (np.zeros(2, dtype=np.float32), "float32"),
        (np.zeros((2, 2))[:, 0], "shape (2,)"),  # not contiguous
        ([0.0, 0.0], "list"),
        (np.zeros(2).view(), None),  # read-only, set below
    ],
)
def test_bad_out_is_refused_naming_it(two_link, bad, what) -> None:
    reference = default_reference(two_link)
    controller = pinftc.make_controller("ctc", two_link, reference=reference)
    ctrl = DigitalController(controller, reference, 1e-3)
    if what is None:
        bad.flags.writeable = False
        what = "read-only"
    with pytest.raises(ParameterError, match="out") as caught:
        ctrl.step(0.0, np.zeros(2), np.zeros(2), out=bad)
    assert what in str(caught.value)
    assert "float64 array of shape (2,)" in str(caught.value)
    assert ctrl.steps == 0  # nothing happened


@pytest.mark.parametrize("compiled", [True, False])
def test_bool_dt_and_non_finite_measurements_are_refused(two_link, compiled: bool) -> None:
    reference = default_reference(two_link)
    controller = pinftc.make_controller("aftsmc", two_link, reference=reference)
    ctrl = DigitalController(controller, reference, 1e-3, compiled=compiled)
    ctrl.step(0.0, np.zeros(2), np.zeros(2))
    z = ctrl.z.copy()
    with pytest.raises(ParameterError, match="dt"):
        ctrl.step(1e-3, np.zeros(2), np.zeros(2), dt=True)
    with pytest.raises(ParameterError, match="'q'|q"):
        ctrl.step(1e-3, np.array([0.0, np.nan]), np.zeros(2))
    with pytest.raises(ParameterError, match="v"):
        ctrl.step(1e-3, np.zeros(2), np.array([np.inf, 0.0]))
    assert ctrl.steps == 1
    np.testing.assert_array_equal(ctrl.z, z)


@pytest.mark.parametrize("robot_name", before.ROBOTS)
def test_step_with_out_allocates_nothing_per_call(robot_name: str) -> None:
    """1,000 steps with out=: net and peak traced memory a few KB, not growing with steps."""
    robot, ctrl = before.build(robot_name, "aftsmc")
    ctrl.warmup()
    q, v = before.start(robot, ctrl)
    out = np.empty(robot.nv)
    for k in range(50):  # first calls: caches, warnings registry
        ctrl.step(k * ctrl.period, q, v, out=out)
    peaks = []
    for steps in (200, 1000):
        tracemalloc.start()
        try:
            base = tracemalloc.get_traced_memory()[0]
            offset = ctrl.steps
            for k in range(steps):
                ctrl.step((offset + k) * ctrl.period, q, v, out=out)
            current, peak = tracemalloc.get_traced_memory()
        finally:
            tracemalloc.stop()
        assert current - base < 2048, (steps, current - base)
        assert peak - base < 4096, (steps, peak - base)
        peaks.append(peak - base)
    assert peaks[1] <= peaks[0] + 512  # not growing with the step count


class FakeClock:
    """perf_counter_ns stand-in: each step call reads it twice (start, end)."""

    def __init__(self, readings: list[int]) -> None:
        self.readings = iter(readings)

    def __call__(self) -> int:
        return next(self.readings)


@pytest.mark.parametrize("compiled", [True, False])
def test_statistics_arithmetic_with_a_fake_clock(
    two_link, monkeypatch: pytest.MonkeyPatch, compiled: bool
) -> None:
    """Known starts and durations [ns] give exact min, mean, max, p99, count, overruns."""
    period_ns = 1_000_000  # T_c = 1 ms
    # 200 steps: starts every 1 ms except step 50 (1.2 ms after step 49: late by 20 % >
    # OVERRUN_TOLERANCE) and step 120 (1.05 ms: late by 5 %, not an overrun); durations
    # 10 µs, except 2 steps of 1.5 ms (overruns) and 3 of 500 µs.
    durations = [10_000] * 200
    durations[7] = durations[99] = 1_500_000
    durations[30] = durations[31] = durations[32] = 500_000
    gaps = [period_ns] * 199
    gaps[49] = 1_200_000
    gaps[119] = 1_050_000
    starts = np.concatenate(([5_000_000], 5_000_000 + np.cumsum(gaps))).tolist()
    readings = [x for s, d in zip(starts, durations, strict=True) for x in (s, s + d)]
    reference = default_reference(two_link)
    controller = pinftc.make_controller("aftsmc", two_link, reference=reference)
    ctrl = DigitalController(controller, reference, 1e-3, compiled=compiled)
    empty = ctrl.statistics()
    assert empty.execution_time.count == 0 and math.isnan(empty.execution_time.mean)
    monkeypatch.setattr(loop, "_clock", FakeClock(readings))
    for k in range(200):
        ctrl.step(k * 1e-3, np.zeros(2), np.zeros(2))
    stats = ctrl.statistics()
    ex, per = stats.execution_time, stats.periodicity
    assert (ex.count, per.count) == (200, 199)
    assert ex.min == 10e-6 and ex.max == 1.5e-3
    # mean: (195 * 10 µs + 2 * 1.5 ms + 3 * 500 µs) / 200 = 32.25 µs (an exact ns count)
    assert ex.mean == 32_250 / 1e9
    # nearest rank 99 %: sorted[ceil(198) - 1] = sorted[197], the third largest: 500 µs
    assert ex.p99 == 500e-6
    assert per.min == 1e-3 and per.max == 1.2e-3
    assert per.mean == (199 * period_ns + 200_000 + 50_000) / 199 / 1e9
    # sorted[ceil(197.01) - 1] = sorted[197]: the second largest, 1.05 ms
    assert per.p99 == 1.05e-3
    assert stats.overruns == 3  # steps 7 and 99 (execution), step 50 (periodicity)
    ctrl.reset()
    cleared = ctrl.statistics()
    assert cleared.overruns == 0 and cleared.execution_time.count == 0
    assert cleared.periodicity.count == 0


def test_statistics_window_is_a_ring(two_link, monkeypatch: pytest.MonkeyPatch) -> None:
    """Past STATISTICS_WINDOW steps the oldest samples leave the window."""
    monkeypatch.setattr(loop, "STATISTICS_WINDOW", 4)
    reference = default_reference(two_link)
    controller = pinftc.make_controller("ctc", two_link, reference=reference)
    ctrl = DigitalController(controller, reference, 1e-3)
    durations = [900_000, 1, 2, 3, 4, 5]  # the 0.9 ms step leaves the window
    readings = [x for k, d in enumerate(durations) for x in (k * 1_000_000, k * 1_000_000 + d)]
    monkeypatch.setattr(loop, "_clock", FakeClock(readings))
    for k in range(6):
        ctrl.step(k * 1e-3, np.zeros(2), np.zeros(2))
    ex = ctrl.statistics().execution_time
    assert (ex.count, ex.min, ex.max) == (4, 2e-9, 5e-9)
    assert ctrl.statistics().periodicity.count == 4


def test_statistics_types_are_frozen_and_checked() -> None:
    stats = loop.TimingStatistics(1.0, 1.0, 1.0, 1.0, 1)
    with pytest.raises(AttributeError):
        stats.min = 2.0  # type: ignore[misc]
    with pytest.raises(ParameterError, match="count"):
        loop.TimingStatistics(1.0, 1.0, 1.0, 1.0, True)
    with pytest.raises(ParameterError, match="overruns"):
        loop.LoopStatistics(stats, stats, -1)
