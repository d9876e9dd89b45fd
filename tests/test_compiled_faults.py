"""Every actuator fault kind on the compiled engine (issue 19): drift, lock-in-place, float,
hard-over, intermittent (period and windows) and their combinations, beside loss of
effectiveness and bias.

The truth is the generic path's results stored *before* these kinds were compiled
(``tests/data/generic_fault_results.npz``, made by ``make_generic_path_results.py``): the
compiled engine must give those numbers bit for bit.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

import pinftc
from pinftc import _kernels, simulator
from pinftc.faults import (
    Bias,
    CustomFault,
    Drift,
    Float,
    FrozenSensor,
    HardOver,
    Intermittent,
    LockInPlace,
    LossOfEffectiveness,
    SensorNoise,
)

DATA = Path(__file__).parent / "data"
sys.path.insert(0, str(DATA))
import make_generic_path_results as stored  # noqa: E402

STORED = np.load(DATA / "generic_fault_results.npz")
CASES = stored.fault_cases()
SENSED = np.load(DATA / "generic_sensor_results.npz")
SENSOR_CASES = stored.sensor_cases()
FIELDS = ("t", "q", "v", "tau", "tau_applied", "controller_state")


def test_every_stored_case_is_tested() -> None:
    assert sorted({k.split("/")[0] for k in STORED.files if "/" in k}) == sorted(CASES)
    assert sorted({k.split("/")[0] for k in SENSED.files if "/" in k}) == sorted(SENSOR_CASES)


@pytest.mark.parametrize("key", sorted(SENSOR_CASES))
def test_compiled_sensor_faults_equal_the_stored_generic_path(key: str, monkeypatch) -> None:
    """(S24) on the compiled engine: what the controller reads, and all that follows."""
    scenario, controller = SENSOR_CASES[key]
    used = []
    original = simulator.run_lockstep
    monkeypatch.setattr(
        simulator, "run_lockstep", lambda *a, **k: used.append(1) or original(*a, **k)
    )
    result = pinftc.simulate(scenario, controller)
    assert used, f"{key} did not take the compiled engine"
    n = result.t.size
    keep = np.unique(np.r_[np.arange(0, n, stored.EVERY), n - 1])
    for field in (*FIELDS, "q_measured", "v_measured"):
        np.testing.assert_array_equal(
            np.asarray(getattr(result, field))[keep], SENSED[f"{key}/{field}"], err_msg=field
        )


def test_a_batch_mixing_sensed_and_unsensed_runs_equals_single_runs() -> None:
    base = pinftc.paper_scenario(duration=0.3)
    sets = [
        (SensorNoise(std=1e-3, velocity_std=1e-2, seed=4, onset=0.1),),
        (),
        (FrozenSensor(onset=0.15, joints=[0]), LossOfEffectiveness(kappa=0.3, onset=0.0)),
        (SensorNoise(std=2e-3, velocity_std=0.0, seed=9),),
    ]
    scenarios = [pinftc.Scenario(**{**vars_of(base), "faults": s}) for s in sets]
    batch = pinftc.simulate_batch(scenarios, "ref27")
    for scenario, got in zip(scenarios, batch, strict=True):
        want = pinftc.simulate(scenario, "ref27")
        for field in (*FIELDS, "q_measured", "v_measured"):
            np.testing.assert_array_equal(getattr(got, field), getattr(want, field), field)
    assert not batch[1].q_measured.flags.writeable  # no sensor fault: a view of q
    np.testing.assert_array_equal(batch[1].q_measured, batch[1].q)


@pytest.mark.parametrize("key", sorted(CASES))
def test_compiled_fault_kinds_equal_the_stored_generic_path(key: str, monkeypatch) -> None:
    scenario, controller = CASES[key]
    used = []
    original = simulator.run_lockstep
    monkeypatch.setattr(
        simulator, "run_lockstep", lambda *a, **k: used.append(1) or original(*a, **k)
    )
    result = pinftc.simulate(scenario, controller)
    assert used, f"{key} did not take the compiled engine"
    n = result.t.size
    keep = np.unique(np.r_[np.arange(0, n, stored.EVERY), n - 1])
    for field in FIELDS:
        np.testing.assert_array_equal(
            np.asarray(getattr(result, field))[keep], STORED[f"{key}/{field}"], err_msg=field
        )


def test_the_overrides_hold_what_s23_says(two_link) -> None:
    """Closed forms of (S23) read off a compiled run: lock holds τ(T_k⁻) (the saturated
    command of the last logged sample before T_k), float applies 0, hard-over ±τ̄."""
    base = pinftc.paper_scenario(duration=0.6)
    onset = 0.3
    step = base.step
    k = math.ceil(onset / step - 1e-9)  # first sample at or after T_k
    lock = pinftc.simulate(
        pinftc.Scenario(**{**vars_of(base), "faults": (LockInPlace(onset=onset, joints=[0]),)}),
        "ctc",
    )
    held = lock.tau[k - 1, 0]  # unsaturated here: the paper arm's limits are 1500, 500 N m
    assert np.all(lock.tau_applied[k:, 0] == held)
    assert np.all(lock.tau_applied[:k, 0] == lock.tau[:k, 0])
    assert np.all(lock.tau_applied[:, 1] == lock.tau[:, 1])
    free = pinftc.simulate(
        pinftc.Scenario(**{**vars_of(base), "faults": (Float(onset=onset, joints=[1]),)}), "ctc"
    )
    assert np.all(free.tau_applied[k:, 1] == 0.0) and np.all(free.tau_applied[:k, 1] != 0.0)
    limits = base.robot.effort_limit
    over = pinftc.simulate(
        pinftc.Scenario(**{**vars_of(base), "faults": (HardOver(onset=onset),)}), "ctc"
    )
    sign = np.where(over.tau[k - 1] < 0, -1.0, 1.0)
    np.testing.assert_array_equal(
        over.tau_applied[k:], np.broadcast_to(sign * limits, (over.t.size - k, 2))
    )


def vars_of(scenario: pinftc.Scenario) -> dict:
    import dataclasses

    return {f.name: getattr(scenario, f.name) for f in dataclasses.fields(scenario)}


def test_drift_and_windows_closed_forms(two_link) -> None:
    """ψ = clip(r (t − T_k), ±b_max) and χ = 1 only inside [t_a, t_b), read off the log."""
    base = pinftc.paper_scenario(duration=0.5)
    drift = Drift(slope=[300.0, -50.0], cap=[40.0, 5.0], onset=0.1)
    result = pinftc.simulate(pinftc.Scenario(**{**vars_of(base), "faults": (drift,)}), "ctc")
    t = result.t
    psi = np.clip(np.array([300.0, -50.0]) * (t[:, None] - 0.1), [-40.0, -5.0], [40.0, 5.0])
    psi[t < 0.1] = 0.0
    np.testing.assert_allclose(result.tau_applied - result.tau, psi, rtol=0, atol=1e-9)
    windows = Intermittent(fault=Bias(bias=[7.0, 0.0], onset=0.05, rate=math.inf),
                           windows=[(0.1, 0.2), (0.3, 0.35)])  # fmt: skip
    result = pinftc.simulate(pinftc.Scenario(**{**vars_of(base), "faults": (windows,)}), "ctc")
    inside = ((t >= 0.1) & (t < 0.2)) | ((t >= 0.3) & (t < 0.35))
    np.testing.assert_allclose(result.tau_applied[:, 0] - result.tau[:, 0], 7.0 * inside, atol=1e-9)


@pytest.mark.parametrize(
    ("fault", "needle"),
    [
        (CustomFault(function=lambda t, q, v, tau: 0 * tau), "CustomFault"),
        (Bias(bias=lambda t: np.ones(2)), "callable bias"),
        (
            (SensorNoise(std=1e-3, seed=1), SensorNoise(std=1e-3, seed=2, joints=[0])),
            "sensor-noise",
        ),
        (
            Intermittent(
                fault=Float(onset=0.0),
                windows=[(0.1 * i, 0.1 * i + 0.05) for i in range(_kernels.MAX_WINDOWS + 1)],
            ),
            "windows",
        ),
    ],
)
def test_what_has_no_compiled_form_says_why(fault, needle) -> None:
    base = pinftc.paper_scenario(duration=0.1)
    faults = fault if isinstance(fault, tuple) else (fault,)
    scenario = pinftc.Scenario(**{**vars_of(base), "faults": faults})
    compatible, reason = pinftc.batch_compatible(scenario)
    assert not compatible and needle in reason, reason


def test_a_subclass_of_a_kind_runs_on_the_generic_path() -> None:
    class Mine(LossOfEffectiveness):
        def signature(self, t, q, v, tau):
            return -2 * super().signature(t, q, v, tau)

    rows = Mine(kappa=0.2).lower(np.ones(2), np.full(2, 10.0))
    assert isinstance(rows, str) and "subclasses LossOfEffectiveness" in rows
    plain = LossOfEffectiveness(kappa=0.2).lower(np.ones(2), np.full(2, 10.0))
    assert not isinstance(plain, str) and plain.shape == (_kernels.FAULT_ROWS, 2)


def test_batches_mix_every_kind_and_equal_single_runs() -> None:
    base = pinftc.paper_scenario(duration=0.4)
    sets = [
        (LockInPlace(onset=0.1),),
        (HardOver(onset=0.2, joints=[1]), LossOfEffectiveness(kappa=0.4, onset=0.05)),
        (Intermittent(fault=LockInPlace(onset=0.0), period=0.1, duty=0.5),),
        (Drift(slope=10.0, onset=0.1), Float(onset=0.3, joints=[0])),
        (),
    ]
    scenarios = [pinftc.Scenario(**{**vars_of(base), "faults": s}) for s in sets]
    batch = pinftc.simulate_batch(scenarios, "aftsmc")
    for scenario, got in zip(scenarios, batch, strict=True):
        want = pinftc.simulate(scenario, "aftsmc")
        for field in FIELDS:
            np.testing.assert_array_equal(getattr(got, field), getattr(want, field), field)


def test_two_threads_give_the_one_thread_numbers_with_latches_and_sensors() -> None:
    """Latched τ(T_k⁻), frozen readings and noise tables are per run: threads change nothing."""
    base = pinftc.paper_scenario(duration=0.3)
    sets = [
        (LockInPlace(onset=0.1), SensorNoise(std=1e-3, velocity_std=1e-2, seed=2)),
        (Intermittent(fault=FrozenSensor(onset=0.0), period=0.05, duty=0.5),),
        (HardOver(onset=0.2, joints=[1]), Drift(slope=3.0, onset=0.1)),
        (),
    ]
    scenarios = [pinftc.Scenario(**{**vars_of(base), "faults": s}) for s in sets]
    one = pinftc.simulate_batch(scenarios, "aftsmc", threads=1)
    two = pinftc.simulate_batch(scenarios, "aftsmc", threads=2)
    for a, b in zip(one, two, strict=True):
        for field in (*FIELDS, "q_measured", "v_measured"):
            np.testing.assert_array_equal(getattr(a, field), getattr(b, field), field)
