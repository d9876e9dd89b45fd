"""MuJoCo as the plant (pinftc.plants.mujoco), against pinftc's plant and closed forms."""

from __future__ import annotations

import dataclasses
import sys
import warnings
from pathlib import Path

import mujoco
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import pinftc
from pinftc.defaults import default_scenario, heuristic_gains
from pinftc.errors import ModelError, ParameterError, PinftcWarning
from pinftc.plants import PinocchioPlant
from pinftc.plants.mujoco import MIN_ROTATIONAL_INERTIA, MuJoCoPlant

# One rigid link on a revolute joint: mass 2 kg, centre of mass 0.3 m out along x,
# I_zz = 0.5 kg m² about it, so the inertia about the joint axis is 0.5 + 2 * 0.3² = 0.68.
LINK_MASS, LINK_COM, LINK_IZZ = 2.0, 0.3, 0.5
AXIS_INERTIA = LINK_IZZ + LINK_MASS * LINK_COM**2

ONE_JOINT_URDF = """<?xml version="1.0"?>
<robot name="one_joint">
  <link name="base"/>
  <joint name="hinge" type="revolute">
    <parent link="base"/><child link="arm"/>
    <axis xyz="{axis}"/>
    <limit lower="-100" upper="100" effort="50" velocity="100"/>
    <dynamics damping="0.25"/>
  </joint>
  <link name="arm">
    <inertial>
      <origin xyz="0.3 0 0"/>
      <mass value="2"/>
      <inertia ixx="0.5" ixy="0" ixz="0" iyy="0.5" iyz="0" izz="0.5"/>
    </inertial>
  </link>
</robot>
"""


def one_joint_robot(tmp_path: Path, axis: str) -> pinftc.RobotModel:
    path = tmp_path / f"one_joint_{axis.replace(' ', '')}.urdf"
    path.write_text(ONE_JOINT_URDF.format(axis=axis), encoding="utf-8")
    return pinftc.load_robot(path)


def open_loop_scenario(robot, *, duration, step, integrator="rk4", q0=0.0) -> pinftc.Scenario:
    """No tracking reference, sampled at 1 kHz (plant step ``step``)."""
    return pinftc.Scenario(
        robot=robot,
        nominal=robot,
        reference=None,
        q0=np.full(robot.nv, q0),
        v0=np.zeros(robot.nv),
        duration=duration,
        step=step,
        integrator=integrator,
        mode=pinftc.SampledMode(period=1e-3),
    )


def sampled_rk4(scenario: pinftc.Scenario, step: float = 5e-4) -> pinftc.Scenario:
    return dataclasses.replace(
        scenario, mode=pinftc.SampledMode(period=1e-3), integrator="rk4", step=step
    )


def test_agrees_with_pinocchio_plant_two_link_10s_with_fault() -> None:
    """Identical models: the paper run (AFTSMC, 30 % fault at 5 s, disturbance) on both plants.

    Faults and disturbance are evaluated at MuJoCo's RK4 stage times through mjcb_control,
    so the two plants integrate the same ODE with the same tableau; what remains is
    round-off and the 1e-12 kg m² the MuJoCo model adds to the point masses.
    """
    scenario = sampled_rk4(pinftc.paper_scenario())
    assert scenario.duration == 10.0 and scenario.faults
    reference = pinftc.simulate(scenario, "aftsmc")
    result = pinftc.simulate(scenario, "aftsmc", plant="mujoco")
    assert result.status == "completed" and len(result) == len(reference)
    assert np.abs(result.q - reference.q).max() <= 1e-9  # measured 3.9e-14
    assert np.abs(result.v - reference.v).max() <= 1e-8
    # The fault really acts: torque applied differs from the command after the onset.
    after = result.t > 6.0
    assert np.abs(result.tau_applied[after] - result.tau[after]).max() > 1.0
    np.testing.assert_allclose(result.tau_applied, reference.tau_applied, atol=1e-7)
    assert result.scenario["plant"]["name"] == "mujoco"
    np.testing.assert_allclose(
        result.metrics().per_joint["rms_e1"], reference.metrics().per_joint["rms_e1"], rtol=1e-8
    )


def test_agrees_with_pinocchio_plant_panda_and_kinova(panda, kinova) -> None:
    """7-dof arm with saturation at the URDF limits; 6-dof arm with continuous joints."""
    for robot, duration in ((panda, 4.0), (kinova, 1.0)):
        scenario = sampled_rk4(default_scenario(robot, duration=duration, fault_onset=0.4))
        gains = heuristic_gains(scenario.nominal, scenario.reference)
        reference = pinftc.simulate(scenario, pinftc.AFTSMC(scenario.nominal, gains))
        result = pinftc.simulate(scenario, pinftc.AFTSMC(scenario.nominal, gains), plant="mujoco")
        assert result.q.shape == reference.q.shape == (len(reference), robot.nq)
        assert np.abs(result.q - reference.q).max() <= 1e-9, robot.name


def test_driver_with_pinocchio_plant_equals_simulate(two_link) -> None:
    """The Plant interface with pinftc's plant reproduces simulate()'s own sampled mode."""
    scenario = sampled_rk4(pinftc.paper_scenario(duration=1.0))
    scenario = dataclasses.replace(scenario, faults=(pinftc.faults.LossOfEffectiveness(onset=0.5),))
    reference = pinftc.simulate(scenario, "aftsmc")
    result = pinftc.simulate(scenario, "aftsmc", plant=PinocchioPlant())
    np.testing.assert_allclose(result.q, reference.q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(result.tau, reference.tau, rtol=0, atol=1e-9)


def test_damping_and_armature_match_the_closed_form(tmp_path) -> None:
    """One joint about the vertical (no gravity torque), constant τ: (I + a) q̈ + b q̇ = τ.

    q(t) = τ/b (t − T (1 − e^(−t/T))), T = (I + a)/b; pinftc's plant (no damping, no
    armature) gives τ t² / (2 I). The MuJoCo − Pinocchio difference is the difference of
    the two closed forms: negative (both terms slow the joint) and of the predicted size.
    """
    robot = one_joint_robot(tmp_path, "0 0 1")
    tau, b, a = 1.5, 0.8, 0.12
    scenario = open_loop_scenario(robot, duration=2.0, step=1e-3)
    ctrl = pinftc.controllers.OpenLoop(robot, [tau])
    plant = MuJoCoPlant(damping=[b], armature=[a], directory=tmp_path)
    damped = pinftc.simulate(scenario, ctrl, plant=plant)
    rigid = pinftc.simulate(scenario, ctrl)
    t = damped.t
    inertia = AXIS_INERTIA + a
    lag = inertia / b
    q_damped = tau / b * (t - lag * (1.0 - np.exp(-t / lag)))
    q_rigid = tau * t**2 / (2.0 * AXIS_INERTIA)
    np.testing.assert_allclose(damped.q[:, 0], q_damped, rtol=0, atol=1e-10)
    np.testing.assert_allclose(rigid.q[:, 0], q_rigid, rtol=0, atol=1e-10)
    delta = damped.q[:, 0] - rigid.q[:, 0]
    np.testing.assert_allclose(delta, q_damped - q_rigid, rtol=0, atol=1e-10)
    # Measured: both plants on their closed forms to 1.1e-13 rad; the difference at 2 s is
    # −2.283 rad, as predicted (to 1.1e-13).
    assert delta[-1] < -2.0
    assert damped.scenario["plant"]["damping"] == [b]
    assert any("joint damping: 0.8" in note for note in damped.scenario["plant"]["notes"])


def test_damped_pendulum_matches_an_independent_integration(tmp_path) -> None:
    """Joint about y under gravity, damping from the URDF (``damping="model"``), armature.

    (I + a) θ̈ = m g c cos θ − b θ̇, integrated independently by scipy's DOP853.
    """
    robot = one_joint_robot(tmp_path, "0 1 0")
    a = 0.05
    scenario = open_loop_scenario(robot, duration=3.0, step=5e-4, q0=0.4)
    plant = MuJoCoPlant(damping="model", armature=a, directory=tmp_path)
    result = pinftc.simulate(scenario, pinftc.controllers.ZeroTorque(robot), plant=plant)
    g, b = robot.gravity, 0.25  # the URDF's <dynamics damping>

    def rhs(_t, x):
        # Rotation about +y by θ moves the centre of mass (c, 0, 0) to (c cos θ, 0, −c sin θ):
        # V = −m g c sin θ, so gravity's torque about +y is −dV/dθ = m g c cos θ.
        theta, omega = x
        return [omega, (LINK_MASS * g * LINK_COM * np.cos(theta) - b * omega) / (AXIS_INERTIA + a)]

    truth = solve_ivp(rhs, (0, 3.0), [0.4, 0.0], method="DOP853", rtol=1e-12, atol=1e-12,
                      t_eval=result.t)  # fmt: skip
    np.testing.assert_allclose(result.q[:, 0], truth.y[0], rtol=0, atol=1e-9)
    undamped = pinftc.simulate(scenario, pinftc.controllers.ZeroTorque(robot))
    assert np.abs(undamped.q[:, 0] - truth.y[0]).max() > 0.1  # the terms matter


def test_mujoco_euler_is_semi_implicit_closed_form(tmp_path) -> None:
    """Constant acceleration α: MuJoCo's Euler gives q_N = h² α N(N+1)/2, pinftc's N(N−1)/2."""
    robot = one_joint_robot(tmp_path, "0 0 1")
    tau, h = 2.0, 1e-3
    scenario = open_loop_scenario(robot, duration=0.5, step=h, integrator="euler")
    ctrl = pinftc.controllers.OpenLoop(robot, [tau])
    mj = pinftc.simulate(scenario, ctrl, plant="mujoco")
    explicit = pinftc.simulate(scenario, ctrl)
    alpha = tau / AXIS_INERTIA
    n = np.arange(len(mj))
    np.testing.assert_allclose(mj.q[:, 0], h**2 * alpha * n * (n + 1) / 2, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(
        explicit.q[:, 0], h**2 * alpha * n * (n - 1) / 2, rtol=1e-12, atol=1e-15
    )
    assert any("semi-implicit" in note for note in mj.scenario["plant"]["notes"])


def test_zero_inertias_are_raised_and_reported(two_link, tmp_path) -> None:
    scenario = sampled_rk4(pinftc.paper_scenario(duration=0.01))
    plant = MuJoCoPlant(directory=tmp_path)
    result = pinftc.simulate(scenario, "aftsmc", plant=plant)
    notes = [n for n in result.scenario["plant"]["notes"] if "raised to 1e-12" in n]
    assert [n.split(":")[0] for n in notes] == ["link link1", "link link2"]
    np.testing.assert_array_equal(plant.model.body_inertia[1:], MIN_ROTATIONAL_INERTIA)
    np.testing.assert_array_equal(plant.model.body_mass[1:], [10.0, 1.0])
    # The written MuJoCo-ready copy loads back by itself.
    assert plant.model_file is not None and plant.model_file.parent == tmp_path
    again = mujoco.MjModel.from_xml_path(str(plant.model_file))
    np.testing.assert_array_equal(again.body_mass, plant.model.body_mass)
    assert np.array(two_link.model.inertias[1].inertia).max() == 0.0  # pinftc's is untouched


def test_limits_and_damping_are_mapped_only_when_asked(panda, tmp_path) -> None:
    scenario = sampled_rk4(default_scenario(panda, duration=0.002))  # saturation "urdf"
    plant = MuJoCoPlant(directory=tmp_path)
    plant.build(scenario)
    # pinftc saturates the command; MuJoCo must not clip the faulty torque again.
    assert not plant.model.actuator_ctrllimited.any()
    assert not plant.model.actuator_forcelimited.any()
    assert any("N m (the model file's effort limits)" in n for n in plant.notes)
    np.testing.assert_array_equal(plant.model.dof_damping, 0.0)  # URDF says 0.003
    assert not plant.model.jnt_limited.any()
    assert plant.model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT
    unsaturated = dataclasses.replace(scenario, saturation=None)
    plant = MuJoCoPlant(damping="model", joint_limits=True, directory=tmp_path)
    plant.build(unsaturated)
    assert not plant.model.actuator_ctrllimited.any()
    np.testing.assert_array_equal(plant.model.dof_damping, panda.damping)
    assert plant.model.jnt_limited.all()
    np.testing.assert_array_equal(plant.model.jnt_range[:, 0], panda.lower_position_limit)


def test_refusals(two_link) -> None:
    scenario = pinftc.paper_scenario(duration=0.01)
    sampled = dataclasses.replace(scenario, mode=pinftc.SampledMode(period=1e-3))
    assert sampled.integrator == "bs3"
    with pytest.raises(ParameterError, match=r"integrator must be one of 'euler', 'rk4'.*bs3"):
        pinftc.simulate(sampled, "aftsmc", plant="mujoco")
    assert mujoco.get_mjcb_control() is None  # nothing left installed
    with pytest.raises(ParameterError, match="SampledMode"):
        pinftc.simulate(dataclasses.replace(scenario, integrator="rk4"), "aftsmc", plant="mujoco")
    with pytest.raises(ParameterError, match="plant must be one of mujoco, pinocchio"):
        pinftc.simulate(sampled, "aftsmc", plant="bullet")
    with pytest.raises(ParameterError, match="damping"):
        MuJoCoPlant(damping=-1.0)


def test_user_function_error_in_a_stage_is_raised_and_the_callback_restored(tmp_path) -> None:
    """An exception inside MuJoCo's control callback reaches the caller."""
    robot = one_joint_robot(tmp_path, "0 0 1")

    def failing(t, q, v):
        if t > 0.0305:  # inside an RK4 stage of the step from 0.030 s
            raise ValueError("disturbance failed")
        return np.zeros(1)

    scenario = dataclasses.replace(
        open_loop_scenario(robot, duration=0.1, step=1e-3),
        disturbance=pinftc.disturbances.CallableDisturbance(failing),
    )
    with pytest.raises(ValueError, match="disturbance failed"):
        pinftc.simulate(scenario, pinftc.controllers.ZeroTorque(robot), plant="mujoco")
    assert mujoco.get_mjcb_control() is None


def test_missing_mujoco_gives_the_install_hint(monkeypatch, two_link) -> None:
    monkeypatch.setitem(sys.modules, "mujoco", None)
    with pytest.raises(ModelError, match=r"pip install 'pinftc\[mujoco\]'"):
        MuJoCoPlant()


TAPPER_URDF = """<?xml version="1.0"?>
<robot name="tapper">
  <link name="base">
    <collision><origin xyz="0.3 0 -0.3"/><geometry><box size="1 1 0.2"/></geometry></collision>
  </link>
  <joint name="hinge" type="revolute">
    <parent link="base"/><child link="arm"/><axis xyz="0 1 0"/>
    <limit lower="-10" upper="10" effort="50" velocity="100"/>
  </joint>
  <link name="arm">
    <inertial><origin xyz="0.3 0 0"/><mass value="2"/>
      <inertia ixx="0.5" ixy="0" ixz="0" iyy="0.5" iyz="0" izz="0.5"/></inertial>
    <collision><origin xyz="0.3 0 0"/><geometry><sphere radius="0.05"/></geometry></collision>
  </link>
</robot>
"""


def test_contacts_stop_the_link_on_the_base(tmp_path) -> None:
    """A sphere of radius 0.05 m at 0.3 m falls onto a box whose top is at z = −0.2 m.

    The sphere's centre is at z = −0.3 sin θ, so it touches at sin θ = 0.5: θ = π/6.
    """
    path = tmp_path / "tapper.urdf"
    path.write_text(TAPPER_URDF, encoding="utf-8")
    robot = pinftc.load_robot(path)
    scenario = open_loop_scenario(robot, duration=3.0, step=1e-3)
    free = pinftc.simulate(
        scenario, pinftc.controllers.ZeroTorque(robot), plant=MuJoCoPlant(damping=1.0)
    )
    plant = MuJoCoPlant(damping=1.0, contacts=True, directory=tmp_path)
    stopped = pinftc.simulate(scenario, pinftc.controllers.ZeroTorque(robot), plant=plant)
    assert free.q[:, 0].max() > 2.0  # without contacts it swings through the box
    # Soft contact: at rest the sphere sinks in by 4e-5 m (1.5e-4 rad measured).
    assert stopped.q[-1, 0] == pytest.approx(np.pi / 6, abs=1e-3)
    assert plant.data.ncon == 1
    assert any(n == "contacts: on" for n in stopped.scenario["plant"]["notes"])


def test_friction_loss_holds_below_and_slides_above_its_level(tmp_path) -> None:
    """Dry friction f = 1 N m: τ = 1.5 N m slides with q̈ = (τ − f)/I; τ = 0.5 N m holds."""
    robot = one_joint_robot(tmp_path, "0 0 1")
    scenario = open_loop_scenario(robot, duration=1.0, step=1e-3)
    plant = MuJoCoPlant(frictionloss=1.0)
    sliding = pinftc.simulate(scenario, pinftc.controllers.OpenLoop(robot, [1.5]), plant=plant)
    expected = (1.5 - 1.0) * sliding.t**2 / (2 * AXIS_INERTIA)
    np.testing.assert_allclose(sliding.q[:, 0], expected, rtol=0, atol=1e-9)
    held = pinftc.simulate(scenario, pinftc.controllers.OpenLoop(robot, [0.5]), plant=plant)
    # MuJoCo's friction loss is a soft constraint: a held joint creeps (7.7e-4 rad in 1 s
    # measured), against 0.37 rad without it.
    assert np.abs(held.q[:, 0]).max() < 2e-3


def test_mujoco_result_saves_plots_and_plays_back(tmp_path) -> None:
    """The same Result: save/load round trip, comparison figures, a playback page."""
    from pinftc.plotting import comparison_figures
    from pinftc.viewer.recording import record_html

    scenario = sampled_rk4(pinftc.paper_scenario(duration=0.3))
    pinocchio_run = pinftc.simulate(scenario, "aftsmc")
    mujoco_run = pinftc.simulate(scenario, "aftsmc", plant=MuJoCoPlant(directory=tmp_path))
    mujoco_run.save(tmp_path / "mujoco")
    loaded = pinftc.Result.load(tmp_path / "mujoco")
    np.testing.assert_array_equal(loaded.q, mujoco_run.q)
    assert loaded.scenario["plant"]["notes"] == mujoco_run.scenario["plant"]["notes"]
    pngs = comparison_figures(
        {"mujoco": mujoco_run, "pinocchio": pinocchio_run}, tmp_path / "fig", prefix="plants"
    )
    assert all(p.stat().st_size > 1000 for p in pngs)
    page = Path(record_html(mujoco_run, tmp_path / "run.html"))
    assert "<html" in page.read_text(encoding="utf-8").lower()


def test_disturbance_acts_at_every_rk4_stage_closed_form(tmp_path) -> None:
    """τ_d = A sin(ω t) on a free joint: q(t) = A/(I ω²) (ω t − sin ω t).

    RK4 with the input evaluated at its stage times is accurate to O(h⁴); held over each
    step (evaluated at the step's start only) the error would be O(h): 1.2e-4 rad here.
    """
    robot = one_joint_robot(tmp_path, "0 0 1")
    amplitude, omega = 3.0, 40.0
    disturbance = pinftc.disturbances.SinusoidalDisturbance(
        amplitude=[amplitude], frequency=[omega]
    )
    scenario = dataclasses.replace(
        open_loop_scenario(robot, duration=1.0, step=1e-3), disturbance=disturbance
    )
    result = pinftc.simulate(scenario, pinftc.controllers.ZeroTorque(robot), plant="mujoco")
    t = result.t
    expected = amplitude / (AXIS_INERTIA * omega**2) * (omega * t - np.sin(omega * t))
    np.testing.assert_allclose(result.q[:, 0], expected, rtol=0, atol=1e-9)


def test_agrees_with_pinocchio_plant_under_bias_and_saturation() -> None:
    """A bias fault on a saturated command: τ_a = sat(τ) + ψ exceeds the limit, on both plants.

    pinftc clips the command τ; the faulty torque τ_a (S2) is what the broken actuator
    delivers and must not be clipped again (here it peaks at 1500 + 400 N m on joint 1).
    """
    scenario = dataclasses.replace(
        sampled_rk4(pinftc.paper_scenario(duration=0.2)),
        saturation="urdf",
        faults=(pinftc.faults.Bias(bias=[400.0, 100.0], onset=0.0, rate=float("inf")),),
    )
    reference = pinftc.simulate(scenario, "aftsmc", raise_on_divergence=False)
    result = pinftc.simulate(scenario, "aftsmc", plant="mujoco", raise_on_divergence=False)
    limits = scenario.torque_limits()
    assert reference.saturated[:, 0].any()  # the command really saturates
    assert np.abs(reference.tau_applied[:, 0]).max() == pytest.approx(limits[0] + 400.0)
    np.testing.assert_allclose(result.tau_applied, reference.tau_applied, rtol=0, atol=1e-7)
    assert np.abs(result.q - reference.q).max() <= 1e-9
    plant = result.scenario["plant"]
    assert not any("ctrlrange" in note and "same" in note for note in plant["notes"])
    assert any("not clipped again" in note for note in plant["notes"])


def test_model_file_folder_is_removed_unless_a_directory_is_given(tmp_path) -> None:
    import tempfile

    scenario = sampled_rk4(pinftc.paper_scenario(duration=0.005))
    before = set(Path(tempfile.gettempdir()).glob("pinftc_mujoco_*"))
    plant = MuJoCoPlant()
    pinftc.simulate(scenario, "aftsmc", plant=plant)
    assert set(Path(tempfile.gettempdir()).glob("pinftc_mujoco_*")) == before
    assert plant.model_file is not None and not plant.model_file.exists()
    kept = MuJoCoPlant(directory=tmp_path)
    pinftc.simulate(scenario, "aftsmc", plant=kept)
    assert kept.model_file is not None and kept.model_file.is_file()


def test_a_nested_run_in_the_same_thread_is_refused_not_deadlocked(tmp_path) -> None:
    robot = one_joint_robot(tmp_path, "0 0 1")
    scenario = open_loop_scenario(robot, duration=0.01, step=1e-3)
    nested: list[BaseException] = []

    def disturbance(t, q, v):
        if not nested:
            try:
                pinftc.simulate(scenario, pinftc.controllers.ZeroTorque(robot), plant="mujoco")
            except pinftc.PinftcError as exc:
                nested.append(exc)
        return np.zeros(1)

    outer = dataclasses.replace(
        scenario, disturbance=pinftc.disturbances.CallableDisturbance(disturbance)
    )
    result = pinftc.simulate(outer, pinftc.controllers.ZeroTorque(robot), plant="mujoco")
    assert result.status == "completed"
    assert len(nested) == 1 and "already running" in str(nested[0])
    assert mujoco.get_mjcb_control() is None
    # The lock was released: a later run works.
    pinftc.simulate(scenario, pinftc.controllers.ZeroTorque(robot), plant="mujoco")


def test_agrees_with_pinocchio_plant_under_lock_hard_over_sensor_fault_and_anti_windup() -> None:
    """The one sampled loop on both plants: S23 faults, a sensor bias (S24), anti-windup (S27).

    Lock-in-place and hard-over replay the held command recorded by the loop into the plant's
    fault model; the sensor bias changes only what the controller reads. MuJoCo is a second
    engine integrating the same ODE, so the two runs agree to round-off.
    """
    scenario = dataclasses.replace(
        sampled_rk4(pinftc.paper_scenario(duration=2.0)),
        saturation="urdf",
        faults=(
            pinftc.faults.LockInPlace(joints=[1], onset=0.8, rate=float("inf")),
            pinftc.faults.HardOver(joints=[0], onset=1.5, rate=float("inf")),
            pinftc.faults.SensorBias(joints=[0], onset=0.3, bias=0.02),
        ),
    )
    law = pinftc.make_controller("aftsmc", scenario.nominal, reference=scenario.reference)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PinftcWarning)  # the paper's λ = 0.9
        gains = dataclasses.replace(law.gains, anti_windup="conditional")
    ctrl = pinftc.AFTSMC(scenario.nominal, gains)
    assert ctrl.saturation_aware
    reference = pinftc.simulate(scenario, ctrl, raise_on_divergence=False)
    result = pinftc.simulate(scenario, ctrl, plant="mujoco", raise_on_divergence=False)
    assert result.status == reference.status == "completed"
    limits = scenario.torque_limits()
    locked = reference.t > 0.8 + 1e-9
    # The faults really act: joint 2 holds one torque, joint 1 sits at +τ̄ after 1.5 s.
    assert np.ptp(reference.tau_applied[locked, 1]) == 0.0
    assert reference.tau_applied[-1, 0] == pytest.approx(limits[0])
    assert reference.saturated.any()
    biased = reference.t > 0.3 + 1e-9
    np.testing.assert_allclose(
        (reference.q_measured - reference.q)[biased, 0], 0.02, rtol=0, atol=1e-12
    )
    np.testing.assert_allclose(result.tau_applied, reference.tau_applied, rtol=0, atol=1e-7)
    assert np.abs(result.q - reference.q).max() <= 1e-9  # measured 1.4e-11
    assert np.abs(result.q_measured - reference.q_measured).max() <= 1e-9
