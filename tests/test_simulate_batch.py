"""simulate_batch: many scenarios in lockstep, each run equal to simulate's for it alone.

``simulate`` runs its compiled path through the same engine as a batch of one, so the
batch-vs-single comparison checks the lockstep machinery (per-run parameter rows, masking
of runs that end or diverge, Pinocchio's parallel calls, log chunking), not the physics.
The physics has independent truths elsewhere, which keep checking the same engine: the
closed forms in tests/_truths.py, computed torque's analytic error dynamics
(tests/test_ctc.py) and the generic path's agreement (tests/test_compiled_loop.py). Here each
member of a mixed batch is also compared with the generic path directly.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import pinftc
import pinftc.engine
from pinftc import SampledMode, Scenario, batch_compatible, simulate, simulate_batch
from pinftc.batch import _groups
from pinftc.controllers import AFTSMCGains, ComputedTorqueGains
from pinftc.defaults import home_posture
from pinftc.disturbances import Friction, SinusoidalDisturbance
from pinftc.errors import ParameterError
from pinftc.faults import Bias, LossOfEffectiveness
from pinftc.references import CallableReference, MinimumJerkReference, SinusoidalReference
from pinftc.simulator import _PreparedRun, _resolve_controller


def assert_equal_runs(batch, single, rtol=1e-12):
    """Same length, status, message and metadata; q, v, τ (and every array) to ``rtol``."""
    assert len(batch) == len(single)
    assert (batch.status, batch.message) == (single.status, single.message)
    assert batch.scenario == single.scenario and batch.controller == single.controller
    expected = single.arrays()
    assert batch.arrays().keys() == expected.keys()
    for name, arr in batch.arrays().items():
        if arr.dtype == bool:
            np.testing.assert_array_equal(arr, expected[name], err_msg=name)
        else:
            np.testing.assert_allclose(arr, expected[name], rtol=rtol, atol=0, err_msg=name)


def two_link_batch() -> list[Scenario]:
    """Runs of the paper's arm differing in everything a run carries as parameters."""
    base = dataclasses.replace(pinftc.paper_scenario(duration=0.3), integrator="bs3")
    return [
        dataclasses.replace(base, faults=(LossOfEffectiveness(kappa=0.3, onset=0.1, rate=10.0),)),
        dataclasses.replace(
            base,
            q0=np.array([0.2, -0.4]),
            v0=np.array([0.5, -1.0]),
            saturation=[30.0, 8.0],
            friction=Friction([0.5, 0.2], [0.3, 0.1]),
            faults=(
                LossOfEffectiveness(kappa=[0.3, 0.5], onset=0.05, rate=math.inf, joints=["joint2"]),
                Bias(bias=[1.0, -0.5], onset=0.1, rate=3.0),
            ),
            reference=MinimumJerkReference(
                start=[0.5, 0.5], goal=[1.0, -0.3], duration=0.2, t_start=0.05
            ),
        ),
        dataclasses.replace(base, faults=(), disturbance=None, duration=0.2),  # ends early
        dataclasses.replace(
            base,
            q0=np.array([-1.0, 1.2]),
            faults=(Bias(bias=[5.0, -3.0], onset=0.0, rate=math.inf, joints=["joint1"]),),
            disturbance=SinusoidalDisturbance(amplitude=[1.0, -2.0], frequency=[5.0, 1.0]),
            reference=SinusoidalReference(
                amplitude=[0.4, 0.2], frequency=[1.0, 4.0], phase=[0.3, 0.0], offset=[0.1, 0.2]
            ),
            duration=0.25,
        ),
    ]


def generic(scenario: Scenario) -> Scenario:
    ref = scenario.reference
    return dataclasses.replace(scenario, reference=CallableReference(ref.__call__, ref.n))


@pytest.mark.parametrize("controller", ["aftsmc", "ctc"])
def test_two_link_batch_equals_single_runs_and_the_generic_path(controller):
    scenarios = two_link_batch()
    if controller == "aftsmc":  # per-run gains too
        gains = [None, AFTSMCGains.tuned(), None, AFTSMCGains.paper()]
    else:
        gains = [None, ComputedTorqueGains(kp=[50.0, 80.0], kd=[10.0, 15.0]), None, None]
    results = simulate_batch(scenarios, controller, gains=gains)
    for scenario, g, result in zip(scenarios, gains, results, strict=True):
        assert result.status == "completed"
        assert result.t[-1] == pytest.approx(scenario.duration)
        assert_equal_runs(result, simulate(scenario, controller, gains=g))
        # The independent implementation: the generic path (its own plant and law code),
        # every object through its Python interface.
        slow = simulate(generic(scenario), controller, gains=g, compiled=False)
        for name in ("q", "v", "tau"):
            np.testing.assert_allclose(
                getattr(result, name), getattr(slow, name), rtol=1e-12, atol=1e-12, err_msg=name
            )


def panda_batch(robot, joints) -> list[Scenario]:
    """Single-joint faults of different kinds and onsets on the panda (0.1 s)."""
    n = robot.nv
    centre = home_posture(robot)
    out = []
    for i, joint in enumerate(joints):
        fault = (
            LossOfEffectiveness(kappa=0.2 + 0.1 * i, onset=0.02 * i, rate=20.0, joints=[joint])
            if i % 2 == 0
            else Bias(bias=3.0 * i, onset=0.03, rate=math.inf, joints=[joint])
        )
        out.append(
            Scenario(
                robot=robot,
                nominal=robot.scaled(0.98),
                reference=SinusoidalReference(
                    amplitude=np.full(n, 0.3),
                    frequency=np.linspace(1, 2, n) + 0.1 * i,
                    phase=np.zeros(n),
                    offset=centre,
                ),
                q0=centre + 0.05 * (i + 1),
                v0=np.zeros(n),
                duration=0.1,
                faults=(fault,),
                disturbance=SinusoidalDisturbance(amplitude=np.full(n, 1.0)),
                saturation="urdf",
            )
        )
    return out


@pytest.mark.parametrize("controller", ["aftsmc", "ctc"])
def test_panda_batch_equals_single_runs(panda, controller):
    scenarios = panda_batch(panda, panda.joint_names[:4])
    results = simulate_batch(scenarios, controller)
    assert {r.status for r in results} == {"completed"}
    for scenario, result in zip(scenarios, results, strict=True):
        assert_equal_runs(result, simulate(scenario, controller))
    for got, want in zip(simulate_batch(scenarios, controller, threads=2), results, strict=True):
        assert_equal_runs(got, want, rtol=0)  # bit for bit on 2 threads too


@pytest.mark.parametrize("threads", [1, 2])  # 2: Pinocchio's and the kernels' threads
def test_a_diverging_member_gets_its_partial_result_and_leaves_the_others_alone(threads):
    scenarios = two_link_batch()
    diverging = dataclasses.replace(scenarios[0], velocity_bound=2.0)
    batch = [scenarios[1], diverging, scenarios[2], scenarios[3]]
    results = simulate_batch(batch, threads=threads)
    assert [r.status for r in results] == ["completed", "diverged", "completed", "completed"]
    alone = simulate(diverging, raise_on_divergence=False)
    assert alone.status == "diverged" and len(alone) < 0.3 / 5e-4
    assert_equal_runs(results[1], alone)
    for i in (0, 2, 3):
        assert_equal_runs(results[i], simulate(batch[i]))


def test_threads_group_size_log_chunks_and_order_do_not_change_any_run(monkeypatch):
    scenarios = two_link_batch()
    reference = simulate_batch(scenarios)
    for kwargs in ({"threads": 2}, {"group_size": 3}, {"group_size": 1}):
        for got, want in zip(simulate_batch(scenarios, **kwargs), reference, strict=True):
            assert_equal_runs(got, want, rtol=0)
    # A log buffer of 16 samples: copied out to the runs many times, also mid-chunk when
    # runs end.
    monkeypatch.setattr(pinftc.engine, "LOG_CHUNK_BYTES", 1)
    for got, want in zip(simulate_batch(scenarios), reference, strict=True):
        assert_equal_runs(got, want, rtol=0)
    reversed_results = simulate_batch(scenarios[::-1])
    for got, want in zip(reversed_results[::-1], reference, strict=True):
        assert_equal_runs(got, want, rtol=0)


def test_incompatible_runs_fall_back_to_simulate_with_a_reason(two_link):
    base = two_link_batch()[0]
    sampled = dataclasses.replace(base, mode=SampledMode(period=1e-3))
    custom_fault = dataclasses.replace(base, faults=(Bias(bias=lambda t: np.ones(2)),))
    cases = {
        "reference": (generic(base), "aftsmc"),
        "sampled": (sampled, "aftsmc"),
        "callable bias": (custom_fault, "aftsmc"),
    }
    for needle, (scenario, controller) in cases.items():
        compatible, reason = batch_compatible(scenario, controller)
        assert not compatible and needle in reason, (needle, reason)
        assert not batch_compatible(scenario, controller)
    assert batch_compatible(base) and tuple(batch_compatible(base, "ctc")) == (True, "")
    scenarios = [base] + [s for s, _ in cases.values()]
    controllers = ["aftsmc"] + [c for _, c in cases.values()]
    fractions: list[float] = []
    results = simulate_batch(scenarios, controllers, progress=fractions.append)
    assert fractions == [(i + 1) / len(scenarios) for i in range(len(scenarios))]
    for scenario, controller, result in zip(scenarios, controllers, results, strict=True):
        assert_equal_runs(result, simulate(scenario, controller, raise_on_divergence=False))


def test_groups_are_formed_by_equal_models_law_integrator_and_step(two_link):
    base = two_link_batch()[0]
    reloaded = pinftc.load_robot("two_link")  # another object, equal model
    variants = [
        base,
        dataclasses.replace(base, robot=reloaded, nominal=reloaded.scaled(0.98)),
        dataclasses.replace(base, nominal=two_link.scaled(0.97)),  # another nominal
        dataclasses.replace(base, integrator="rk4"),
        dataclasses.replace(base, step=2.5e-4),
        base,
    ]
    runs = [_PreparedRun.build(s, _resolve_controller(s, "aftsmc", None)) for s in variants]
    runs.append(_PreparedRun.build(base, _resolve_controller(base, "ctc", None)))
    groups, fallback = _groups(runs)
    assert groups == [[0, 1, 5], [2], [3], [4], [6]] and fallback == []


def test_bad_arguments_are_rejected():
    scenarios = two_link_batch()[:2]
    for kwargs in ({"threads": 0}, {"threads": 1.5}, {"group_size": 0}, {"threads": True}):
        with pytest.raises(ParameterError):
            simulate_batch(scenarios, **kwargs)
    with pytest.raises(ParameterError, match="controllers"):
        simulate_batch(scenarios, ["aftsmc"])
    with pytest.raises(ParameterError, match="gains"):
        simulate_batch(scenarios, gains=[None, None, None])
    with pytest.raises(ParameterError, match="scenarios"):
        simulate_batch([scenarios[0], "paper"])
    assert simulate_batch([]) == []


def test_regulation_runs_hold_reference_are_batched_bit_equal_to_the_hold() -> None:
    """Scenario(reference=None) holds q0: lowered as a zero-amplitude sinusoid about q0."""
    base = pinftc.paper_scenario(duration=0.2)
    runs = [
        dataclasses.replace(base, reference=None),
        dataclasses.replace(base, reference=None, q0=np.array([-0.3, 1.1]), v0=np.array([1.0, 0])),
    ]
    hold = runs[1].reference
    assert type(hold) is pinftc.references.HoldReference
    kind, rows = pinftc.engine.lower_reference(hold, 2)
    out = np.empty((3, 2))
    for t in np.linspace(0.0, 50.0, 1001):
        pinftc._kernels.reference_values(t, kind, rows, out)
        for got, want in zip(out, hold(t), strict=True):
            np.testing.assert_array_equal(got, want)
    for scenario in runs:
        assert tuple(batch_compatible(scenario)) == (True, "")
    results = simulate_batch(runs)
    for scenario, result in zip(runs, results, strict=True):
        assert_equal_runs(result, simulate(scenario), rtol=0)
        slow = simulate(scenario, compiled=False)
        for name in ("q", "v", "tau", "q_ref", "v_ref", "a_ref"):
            np.testing.assert_allclose(
                getattr(result, name), getattr(slow, name), rtol=1e-12, atol=1e-12, err_msg=name
            )
        np.testing.assert_array_equal(result.q_ref, np.broadcast_to(scenario.q0, result.q.shape))
        np.testing.assert_array_equal(result.v_ref, 0.0)


def test_a_run_that_ends_early_keeps_only_its_samples(two_link):
    """The Result's arrays are views of the run's log: of its written rows only."""
    base = two_link_batch()[0]
    diverging = dataclasses.replace(base, velocity_bound=2.0)
    result = simulate(diverging, raise_on_divergence=False)
    assert result.status == "diverged" and len(result) < round(base.duration / base.step)
    owner = result.q
    while owner.base is not None:
        owner = owner.base
    assert owner.shape[0] == len(result)


def test_default_gains_are_computed_once_per_arm_and_reference(panda, monkeypatch):
    """Heuristic gains depend on the nominal arm and the reference only: a batch of runs
    differing in faults sizes them once per distinct (arm, reference), as each run alone."""
    import pinftc.batch

    calls = []
    original = pinftc.batch.controller_defaults

    def counted(name, nominal, reference=None, **kwargs):
        calls.append(name)
        return original(name, nominal, reference, **kwargs)

    monkeypatch.setattr(pinftc.batch, "controller_defaults", counted)
    n, centre = panda.nv, home_posture(panda)

    def scenario(i, amplitude):
        return Scenario(
            robot=panda,
            nominal=panda.scaled(0.98),  # a new, equal nominal model each time
            reference=SinusoidalReference(
                amplitude=np.full(n, amplitude), frequency=np.ones(n), offset=centre
            ),
            q0=centre,
            v0=np.zeros(n),
            duration=0.02,
            faults=(LossOfEffectiveness(kappa=0.1 * i, onset=0.01, joints=[i]),),
        )

    scenarios = [scenario(i, 0.3) for i in range(3)] + [scenario(i, 0.5) for i in range(2)]
    results = simulate_batch(scenarios)
    assert calls == ["aftsmc", "aftsmc"]  # one per reference
    gains = [r.controller["gains"] for r in results]
    assert gains[0] == gains[1] == gains[2] and gains[3] == gains[4]
    assert gains[0]["epsilon"] != gains[3]["epsilon"]  # ε is sized from the reference
    for s, r in zip(scenarios, results, strict=True):
        assert r.controller == simulate(s).controller


def test_numpy_scalar_reference_fields_batch_as_plain_floats():
    """A minimum-jerk duration or start time given as a NumPy scalar (JSON cannot write it)."""
    import json

    base = pinftc.paper_scenario(duration=0.05)
    scenarios = [
        dataclasses.replace(
            base,
            reference=MinimumJerkReference(
                start=[0.0, 0.0], goal=[1.0, 0.5], duration=duration, t_start=t_start
            ),
        )
        for duration, t_start in ((np.int64(1), np.float32(0.01)), (1.0, float(np.float32(0.01))))
    ]
    first, second = (s.reference for s in scenarios)
    assert type(first.duration) is float and type(first.t_start) is float
    assert json.dumps(first.to_dict()) == json.dumps(second.to_dict())  # the same values
    results = simulate_batch(scenarios)
    for scenario, result in zip(scenarios, results, strict=True):
        assert_equal_runs(result, simulate(scenario), rtol=0)
