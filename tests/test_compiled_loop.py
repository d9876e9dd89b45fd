"""The simulator's compiled continuous-mode path against its generic path.

Two independent implementations of the same closed loop: the generic path calls the
reference, fault, disturbance, friction and controller objects through their Python
interfaces; the compiled path reimplements them in numba stage kernels. Wrapping the
reference in a :class:`CallableReference` (which has no compiled form) forces the generic
path on an otherwise identical run, so every logged array must agree to round-off.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import pinftc
from pinftc import Scenario, simulate
from pinftc.controllers import AFTSMCGains, make_controller
from pinftc.defaults import home_posture
from pinftc.disturbances import Friction, SinusoidalDisturbance
from pinftc.faults import Bias, LossOfEffectiveness
from pinftc.references import CallableReference, MinimumJerkReference, SinusoidalReference
from pinftc.simulator import _ClosedLoop, _StageKernels


def generic(scenario: Scenario) -> Scenario:
    ref = scenario.reference
    return dataclasses.replace(scenario, reference=CallableReference(ref.__call__, ref.n))


def assert_same_run(fast, slow, scale_tolerance=None):
    """Same length, status and arrays: each element to 1e-12 (absolute plus relative), or,
    with ``scale_tolerance``, to ``scale_tolerance * max(1, max |array|)``."""
    assert len(fast) == len(slow)
    assert (fast.status, fast.message) == (slow.status, slow.message)
    expected = slow.arrays()
    for name, arr in fast.arrays().items():
        if arr.dtype == bool:
            np.testing.assert_array_equal(arr, expected[name], err_msg=name)
        elif scale_tolerance is None:
            np.testing.assert_allclose(arr, expected[name], rtol=1e-12, atol=1e-12, err_msg=name)
        else:
            scale = max(1.0, float(np.max(np.abs(arr)))) if arr.size else 1.0
            np.testing.assert_allclose(
                arr, expected[name], rtol=0, atol=scale_tolerance * scale, err_msg=name
            )
    assert fast.internals.keys() == slow.internals.keys()


def paper(duration: float = 0.3, **changes) -> Scenario:
    scenario = pinftc.paper_scenario(duration=duration)
    faults = (LossOfEffectiveness(kappa=0.3, onset=0.1, rate=10.0),)  # active within the run
    return dataclasses.replace(scenario, faults=faults, **changes)


def mixed() -> Scenario:
    return dataclasses.replace(
        paper(),
        saturation=[30.0, 8.0],
        friction=Friction([0.5, 0.2], [0.3, 0.1]),
        faults=(
            LossOfEffectiveness(kappa=[0.3, 0.5], onset=0.05, rate=math.inf, joints=["joint2"]),
            Bias(bias=[1.0, -0.5], onset=0.1, rate=3.0),
        ),
        reference=MinimumJerkReference(
            start=[0.5, 0.5], goal=[1.0, -0.3], duration=0.2, t_start=0.05
        ),
    )


def panda_run(robot) -> Scenario:
    n = robot.nv
    centre = home_posture(robot)  # inside the joint limits (neutral is not, for joint 4)
    return Scenario(
        robot=robot,
        nominal=robot.scaled(0.98),
        reference=SinusoidalReference(
            amplitude=np.full(n, 0.3),
            frequency=np.linspace(1, 2, n),
            phase=np.zeros(n),
            offset=centre,
        ),
        q0=centre + 0.1,
        v0=np.zeros(n),
        duration=0.15,
        faults=(LossOfEffectiveness(kappa=0.3, onset=0.05, rate=5.0),),
        disturbance=SinusoidalDisturbance(amplitude=np.full(n, 1.0)),
        saturation="urdf",
    )


@pytest.mark.parametrize("controller", ["aftsmc", "ctc"])
@pytest.mark.parametrize("build", [paper, mixed], ids=["paper", "mixed"])
def test_two_link_runs_agree(build, controller):
    scenario = build()
    assert_same_run(simulate(scenario, controller), simulate(generic(scenario), controller))


# Longer runs (0.8 s) with the tuned gains, one configuration per plant input. Over 0.8 s
# the two paths' round-off (numba's pow need not round like NumPy's) grows through the
# switching terms to ~1e-11 of each array's scale, so these runs compare at that scale.
PATH_CONFIGS = {
    "paper fault": {"faults": (LossOfEffectiveness(kappa=0.3, onset=0.4, rate=1.0),)},
    "abrupt fault and bias": {
        "faults": (
            LossOfEffectiveness(kappa=[0.3, 0.5], joints=["joint2"], onset=0.2, rate=math.inf),
            Bias(bias=[5.0, -3.0], onset=0.5, rate=4.0),
        )
    },
    "friction and saturation": {
        "friction": Friction(viscous=[2.0, 1.0], coulomb=[5.0, 2.0], smoothing_velocity=0.05),
        "saturation": [400.0, 60.0],
    },
    "minimum jerk, rk4": {
        "reference": MinimumJerkReference(
            start=[0.5, 0.5], goal=[1.0, -0.5], duration=0.6, t_start=0.1
        ),
        "integrator": "rk4",
    },
    "euler": {"integrator": "euler"},
}


@pytest.mark.parametrize("config", sorted(PATH_CONFIGS))
@pytest.mark.parametrize("controller", ["ctc", "aftsmc"])
def test_built_in_and_user_callable_inputs_give_the_same_run(config, controller):
    """Built-in inputs are evaluated by compiled kernels; a user callable wrapping the same
    reference goes through the Python interfaces. Both must produce the same run."""
    scenario = dataclasses.replace(pinftc.paper_scenario(duration=0.8), **PATH_CONFIGS[config])
    gains = AFTSMCGains.tuned() if controller == "aftsmc" else None
    assert_same_run(
        simulate(scenario, controller, gains=gains),
        simulate(generic(scenario), controller, gains=gains),
        scale_tolerance=1e-11,
    )


@pytest.mark.parametrize("integrator", ["euler", "rk4"])
def test_other_integrators_agree(integrator):
    scenario = paper(duration=0.1, integrator=integrator)
    assert_same_run(simulate(scenario), simulate(generic(scenario)))


def test_panda_run_agrees(panda):
    scenario = panda_run(panda)
    assert_same_run(simulate(scenario), simulate(generic(scenario)))


def test_divergence_is_reported_alike():
    scenario = paper(velocity_bound=2.0)
    fast = simulate(scenario, raise_on_divergence=False)
    assert fast.status == "diverged" and "joint" in fast.message
    assert_same_run(fast, simulate(generic(scenario), raise_on_divergence=False))


def test_compiled_path_is_taken_for_supported_runs_only(two_link):
    def lowered(scenario, controller="aftsmc"):
        loop = _ClosedLoop(scenario, make_controller(controller, scenario.nominal))
        return _StageKernels.lower(loop)

    assert lowered(paper()) is not None
    assert lowered(mixed(), "ctc") is not None
    assert lowered(generic(paper())) is None
    custom = dataclasses.replace(paper(), faults=(Bias(bias=lambda t: np.ones(2)),))
    assert lowered(custom) is None
