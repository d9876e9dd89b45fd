"""Defaults that work on any listed arm: home posture, reference, AFTSMC gains, scenario.

The paper tunes its gains for one planar two-link arm (docs/method.md, section 3). For another arm
pinftc derives them from the arm itself:

* **Home posture.** A known "ready" posture for the common arms (:data:`HOME_POSTURES`),
  else an MJCF file's ``home`` keyframe, else the middle of each joint's limits (0 for
  continuous joints or ranges over 2π).
* **Reference.** Per-joint sinusoids about home (``amplitude`` 0.15 rad, shrunk to stay
  inside the limits with a margin and under half the velocity limit), at incommensurate
  frequencies so the joints do not move in lockstep.
* **Gains** (:func:`heuristic_gains`). The AFTSMC law is in acceleration form
  (S13: τ = M̂ a_cmd + Ĉq̇ + Ĝ), so its gains are rates [1/s] and accelerations [rad/s²].
  Per joint, the acceleration the actuator can still produce at home is
  ``a_avail_i = (τ_max,i − |Ĝ_i|) / Σ_j |M̂_ij|`` (effort left after holding gravity,
  divided by the torque one unit acceleration of every joint costs, a conservative bound
  for coupled motion). The closed-loop bandwidth is ``ω_i = sqrt(f · a_avail_i / e_design)``
  clipped to [``omega_min``, ``omega_max``]: a ``e_design`` tracking error must not ask for
  more than the fraction ``f`` of what is available. Then on σ = 0 (S7) the position error
  decays at rate α + βk = ω (near e1 = 0, where φ'(0) = k by S6), and σ itself at rate
  c1 = ω (S9), like a critically damped PD with K_p = ω², K_d = 2ω. u_sw (S11) must
  follow the acceleration a fault takes away, which changes at most at ε + ρ̂; so ε is
  sized to how fast a 30 % loss of effectiveness on *any* set of joints can build up along
  the reference (:func:`acceleration_demand`, fault rate ι = 1 s⁻¹):
  ``ε_i = max(1, 0.3 (ι max_t D_i + max_t Ḋ_i))`` [rad/s³], and ρ̂ (S12) adapts on top.
  A small leakage (interpretation 4, docs/method.md) keeps ρ̂ from drifting up on chattering.

Measured with these defaults (10 s, fault at 5 s, BS3, h = 1 ms, URDF torque limits): the
largest post-fault |e1| is 1.3e-5 rad on panda (worst of all-joint and the 7 single-joint
faults), 5e-7 rad on ur5, 1.6e-4 rad on kinova; over every listed arm (69 cases: all
joints and each single joint) the median is 6.6e-6 rad and the worst 2.7e-4 rad
(double_pendulum, fault on joint2); no torque reaches its limit. xarm7 has a home posture
of its own for this (:data:`HOME_POSTURES`); an arm whose home is infeasible under the
fault (S26) gets :func:`feasible_home` (see :func:`default_scenario`).

:func:`default_scenario` puts these together with a nominal model 5 % lighter than the
plant and a 30 % loss-of-effectiveness fault.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from pinftc._validation import is_real
from pinftc.controllers.aftsmc import AFTSMCGains
from pinftc.controllers.base import Gains
from pinftc.controllers.registry import controller_class
from pinftc.errors import ModelError, ParameterError, PinftcWarning
from pinftc.faults import LossOfEffectiveness
from pinftc.limits import (
    angle_limits,
    reference_limit_violations,
    warn_initial_limits,
    warn_reference_limits,
)
from pinftc.reference import Reference, SinusoidalReference
from pinftc.robot import RobotModel, load_robot
from pinftc.scenario import Scenario

__all__ = [
    "HOME_POSTURES",
    "GainHeuristic",
    "acceleration_demand",
    "angle_limits",
    "available_acceleration",
    "bandwidth",
    "controller_defaults",
    "default_reference",
    "default_scenario",
    "feasible_home",
    "gravity_load",
    "heuristic_gains",
    "home_posture",
    "keyframes",
    "middle_posture",
    "reference_limit_violations",
    "require_regular_mass_matrix",
    "warn_initial_limits",
    "warn_reference_limits",
]

Array = np.ndarray

HOME_POSTURES: dict[str, tuple[float, ...]] = {
    # Franka's "ready" posture.
    "panda": (0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785),
    # Universal Robots: upper arm up, forearm horizontal, wrist down (away from singularities).
    "ur3": (0.0, -1.571, 1.571, -1.571, -1.571, 0.0),
    "ur5": (0.0, -1.571, 1.571, -1.571, -1.571, 0.0),
    "ur10": (0.0, -1.571, 1.571, -1.571, -1.571, 0.0),
    # UFactory xArm 7: shoulder and elbow bent. Mid-limits puts joint 2 at 0 (upper arm
    # vertical), where the axes of joints 1 and 3 are colinear: their mass-matrix rows
    # nearly coincide, and a 30 % loss on joint 1 or 3 alone is a large input mismatch in
    # that nearly singular pair (0.80 rad post-fault error, 25 % of samples clipped).
    "xarm7": (0.0, 0.5, 0.0, 1.2, 0.0, 0.7, 0.0),
}
"""Home postures [rad] of catalog arms (joint angles in velocity order).

Keyed by the :func:`pinftc.robot_names` entry the arm was loaded from
(``RobotModel.catalog_name``), not by the URDF's file name: a KUKA URDF saved
as ``panda.urdf`` is not a Franka arm and gets mid-limits.
"""

PAPER_ARM = "two_link"
"""The catalog arm of the paper; a controller given by name gets the paper's gains on it."""

_ANGLE_MARGIN = 0.05  # [rad] kept between the reference and a joint limit


HOME_KEYFRAME = "home"
"""The MJCF ``<key name=...>`` taken as the home posture of an arm given by path."""

_HOME_ROOM = 0.15 + _ANGLE_MARGIN  # [rad] a keyframe home keeps from a limit (default amplitude)


def home_posture(robot: RobotModel) -> Array:
    """The home posture [rad]: catalog, else the MJCF ``home`` keyframe, else mid-limits.

    Catalog arms get :data:`HOME_POSTURES`, looked up by ``RobotModel.catalog_name`` (the
    name the arm was loaded by), so a file given by path never gets a catalog posture
    whatever its name. An MJCF file with a ``<key name="home">`` (MuJoCo Menagerie's arms
    have one) gets that keyframe's joint angles, each moved at least 0.2 rad inside its
    limits (with a :class:`PinftcWarning`) so the default reference has room. Otherwise
    :func:`middle_posture`.
    """
    known = HOME_POSTURES.get(robot.catalog_name) if robot.catalog_name else None
    if known is not None and len(known) == robot.nv:
        return np.array(known, dtype=float)
    keyed = keyframes(robot).get(HOME_KEYFRAME)
    if keyed is not None:
        return _inside_limits(robot, keyed, f"keyframe {HOME_KEYFRAME!r}")
    return middle_posture(robot)


def keyframes(robot: RobotModel) -> dict[str, Array]:
    """The named postures of the model file: MJCF ``<keyframe>`` keys, as joint angles [rad].

    Read by Pinocchio's MJCF parser (``model.referenceConfigurations``, locked joints
    removed; ``qpos0`` is MuJoCo's default configuration). Empty for a URDF.
    """
    out = {}
    for entry in robot.model.referenceConfigurations:
        q = np.array(entry.data(), dtype=float)
        if q.shape == (robot.nq,):
            out[str(entry.key())] = robot.angles(q)
    return out


_WARNED_HOMES: set[tuple[str, tuple[str, ...], str]] = set()


def _inside_limits(robot: RobotModel, angles: Array, label: str) -> Array:
    """``angles`` moved at least :data:`_HOME_ROOM` inside each joint's limits (warns)."""
    lower, upper = angle_limits(robot)
    lo, hi = lower + _HOME_ROOM, upper - _HOME_ROOM
    middle = middle_posture(robot)
    target = np.where(hi >= lo, np.clip(angles, lo, hi), middle)
    target = np.where(np.isfinite(target), target, angles)
    moved = np.flatnonzero(np.abs(target - angles) > 1e-12)
    key = (str(robot.urdf_path), robot.locked_joints, label)
    if moved.size and key not in _WARNED_HOMES:  # once per file: home is looked up often
        _WARNED_HOMES.add(key)
        what = ", ".join(
            f"{robot.joint_names[i]} {angles[i]:.4g} -> {target[i]:.4g}" for i in moved
        )
        warnings.warn(
            f"{robot.name}: {label} is within {_HOME_ROOM:g} rad of a joint limit; the home "
            f"posture moves it inside ({what} rad)",
            PinftcWarning,
            stacklevel=3,
        )
    return target


def middle_posture(robot: RobotModel) -> Array:
    """The middle of each joint's limits [rad]; 0 without limits or for ranges over 2π."""
    lower, upper = angle_limits(robot)
    home = np.zeros(robot.nv)
    bounded = np.isfinite(lower) & np.isfinite(upper) & (upper - lower <= 2 * math.pi)
    home[bounded] = 0.5 * (lower[bounded] + upper[bounded])
    return home


def default_reference(
    robot: RobotModel,
    *,
    home: Sequence[float] | Array | None = None,
    amplitude: float | Sequence[float] | Array = 0.15,
    base_frequency: float = 1.0,
) -> SinusoidalReference:
    """Per-joint sinusoids about ``home`` that stay inside the joint limits.

    ``q_d,i = home_i + A_i sin(ω_i t)``, ``ω_i = base_frequency · (1 + 0.17 i)`` [rad/s], and
    ``A_i = min(amplitude_i, room_i − margin, 0.5 v_max,i / ω_i)`` where ``room_i`` is the
    distance from home to the nearer joint limit and the margin is 0.05 rad.

    Args:
        robot: The arm.
        home: Centre posture [rad]; default :func:`home_posture`.
        amplitude: Largest amplitude [rad]: one number for every joint, or one per joint.
        base_frequency: ω of the first joint [rad/s].

    Raises:
        ParameterError: home is outside the limits, amplitude is not one number or nv
            numbers, or amplitude/frequency not > 0.
    """
    n = robot.nv
    centre = home_posture(robot) if home is None else np.asarray(home, dtype=float)
    if centre.shape != (n,) or not np.all(np.isfinite(centre)):
        raise ParameterError("home", centre.tolist(), f"{n} finite joint angles [rad]")
    try:
        amp_max = np.broadcast_to(np.asarray(amplitude, dtype=float), (n,)).copy()
    except (TypeError, ValueError):
        raise ParameterError(
            "amplitude", amplitude, f"a number or {n} numbers (one per joint) [rad]"
        ) from None
    if not np.all(np.isfinite(amp_max) & (amp_max > 0)):
        raise ParameterError("amplitude", amplitude, "finite numbers > 0 [rad]")
    if not (math.isfinite(base_frequency) and base_frequency > 0):
        raise ParameterError("base_frequency", base_frequency, "a finite number > 0")
    lower, upper = angle_limits(robot)
    room = np.minimum(centre - lower, upper - centre) - _ANGLE_MARGIN
    if np.any(room < 0):
        bad = int(np.flatnonzero(room < 0)[0])
        raise ParameterError(
            f"home[{bad}] ({robot.joint_names[bad]})",
            float(centre[bad]),
            f"inside the joint limits [{lower[bad]:.4g}, {upper[bad]:.4g}] with a "
            f"{_ANGLE_MARGIN} rad margin",
        )
    frequency = base_frequency * (1.0 + 0.17 * np.arange(n))
    vmax = robot.velocity_limit
    vmax = np.where(np.isfinite(vmax) & (vmax > 0), vmax, np.inf)
    amp = np.minimum.reduce([amp_max, room, 0.5 * vmax / frequency])
    return SinusoidalReference(amplitude=amp, frequency=frequency, phase=np.zeros(n), offset=centre)


def available_acceleration(
    robot: RobotModel, posture: Sequence[float] | Array | None = None
) -> tuple[Array, Array, Array]:
    """Per-joint acceleration headroom at ``posture`` (default home).

    Returns:
        ``(a_avail, a_gravity, torque_limit)``: ``a_avail_i = (τ_max,i − |G_i|) / Σ_j |M_ij|``
        [rad/s²], ``a_gravity = |M⁻¹ G|`` [rad/s²] and the effort limit used [N m]. Joints
        without a URDF effort limit get ``10 (|G_i| + Σ_j |M_ij|)``: room for 10 rad/s² on
        top of gravity.

    Raises:
        ModelError: M is singular at ``posture`` (:func:`require_regular_mass_matrix`).
    """
    angles = home_posture(robot) if posture is None else np.asarray(posture, dtype=float)
    require_regular_mass_matrix(robot, angles)
    q = robot.configuration(angles)
    data = robot.model.createData()
    mass = pin.crba(robot.model, data, q)
    mass = np.triu(mass) + np.triu(mass, 1).T
    gravity = np.array(pin.computeGeneralizedGravity(robot.model, data, q))
    row = np.sum(np.abs(mass), axis=1)
    limit = robot.effort_limit.copy()
    missing = ~(np.isfinite(limit) & (limit > 0))
    limit[missing] = 10.0 * (np.abs(gravity[missing]) + row[missing])
    headroom = limit - np.abs(gravity)
    a_gravity = np.abs(np.linalg.solve(mass, gravity))
    return headroom / row, a_gravity, limit


@dataclass(frozen=True)
class GainHeuristic:
    """Parameters of :func:`heuristic_gains`.

    Attributes:
        design_error: Position error e_design [rad] that may use the fraction ``fraction``
            of the available acceleration.
        fraction: Fraction f of the available acceleration (0, 1].
        omega_min: Lowest bandwidth [rad/s].
        omega_max: Highest bandwidth [rad/s] (keep well below 1/(10 T_c) in sampled mode).
        k: Gain k of φ (S5): |e1| < k^(−1/λ) is its linear region.
        lam: λ of φ, in (1, 2) (S5).
        eta: η of the terminal term (S9).
        fault_fraction: Loss of effectiveness κ_f the switching floor ε is sized for.
        fault_rate: Fault evolution rate ι_f [1/s] ε is sized for (S3).
        iota_a: Adaptation gain ι_a (S12).
        leakage: ρ̂ leakage l (interpretation 4, docs/method.md).
    """

    design_error: float = 0.05
    fraction: float = 0.5
    omega_min: float = 5.0
    omega_max: float = 30.0
    k: float = 10.0
    lam: float = 1.5
    eta: float = 0.5
    fault_fraction: float = 0.3
    fault_rate: float = 1.0
    iota_a: float = 1.0
    leakage: float = 0.1

    def __post_init__(self) -> None:
        for item in dataclasses.fields(self):
            value = getattr(self, item.name)
            if not is_real(value):
                raise ParameterError(item.name, value, "a number")
        for name in (
            "design_error",
            "fraction",
            "omega_min",
            "omega_max",
            "k",
            "iota_a",
            "fault_rate",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ParameterError(name, value, "a finite number > 0")
        if self.omega_max < self.omega_min:
            raise ParameterError("omega_max", self.omega_max, f">= omega_min = {self.omega_min}")
        if not 0 < self.fraction <= 1:
            raise ParameterError("fraction", self.fraction, "in (0, 1]")
        if not (math.isfinite(self.leakage) and self.leakage >= 0):
            raise ParameterError("leakage", self.leakage, "a finite number >= 0")
        if not 0 <= self.fault_fraction <= 1:
            raise ParameterError("fault_fraction", self.fault_fraction, "in [0, 1]")


def bandwidth(robot: RobotModel, heuristic: GainHeuristic | None = None) -> Array:
    """Per-joint closed-loop bandwidth ω_i [rad/s] of :func:`heuristic_gains`."""
    h = heuristic or GainHeuristic()
    a_avail, _, _ = available_acceleration(robot)
    if np.any(a_avail <= 0):
        bad = int(np.flatnonzero(a_avail <= 0)[0])
        warnings.warn(
            f"{robot.name}: joint {robot.joint_names[bad]!r} cannot hold its own weight at "
            "home within its effort limit; using the lowest bandwidth",
            PinftcWarning,
            stacklevel=3,
        )
    a_avail = np.maximum(a_avail, 0.0)
    omega = np.sqrt(h.fraction * a_avail / h.design_error)
    return np.clip(omega, h.omega_min, h.omega_max)


def acceleration_demand(
    robot: RobotModel, reference: Reference, horizon: float = 20.0, samples: int = 801
) -> tuple[Array, Array]:
    """How much acceleration a loss of actuator effectiveness takes away along a reference.

    Under ψ = −κ τ on a set J of joints (S2) the plant loses ``κ Σ_{j∈J} (M⁻¹)_ij τ_j`` of
    acceleration on joint i, with τ ≈ the inverse dynamics of the reference,
    ``τ(t) = RNEA(q_d, q̇_d, q̈_d)``. ``D_i(t) = Σ_j |(M⁻¹)_ij τ_j|`` bounds it for every J.
    The switching control (S11) can follow a disturbance changing no faster than ε + ρ̂, so
    :func:`heuristic_gains` sizes ε from ``max|D|`` and the matching bound on its rate.

    Args:
        robot: The arm (the nominal model).
        reference: The desired trajectory.
        horizon: Time span sampled [s].
        samples: Number of samples.

    Returns:
        ``(max_t D_i, max_t Σ_j |d/dt (M⁻¹)_ij τ_j|)`` per joint [rad/s², rad/s³].
    """
    times = np.linspace(0.0, horizon, samples)
    qd, vd, ad = reference.sample(times)
    tau = robot.inverse_dynamics(qd, vd, ad)
    # parts[k, i, j] = (M⁻¹)_ij τ_j: what losing joint j's torque takes from joint i.
    parts = robot.mass_matrix_inverse(qd) * tau[:, None, :]
    # Summing |parts| over j bounds the loss from any subset of faulty joints.
    peak = np.max(np.sum(np.abs(parts), axis=2), axis=0)
    rate = np.max(np.sum(np.abs(np.diff(parts, axis=0)), axis=2), axis=0) / (times[1] - times[0])
    return peak, rate


def heuristic_gains(
    robot: RobotModel,
    reference: Reference | None = None,
    heuristic: GainHeuristic | None = None,
) -> AFTSMCGains:
    """AFTSMC gains for ``robot`` from its inertia and effort limits (see module docstring).

    Args:
        robot: The arm (use the controller's nominal model: it is what the controller knows).
        reference: The trajectory to track; default :func:`default_reference`.
        heuristic: Parameters; default :class:`GainHeuristic`.

    Returns:
        Per-joint gains: α = 0.1 ω, β = 0.9 ω / k (so α + βk = ω), c1 = ω, c2 = 0.1 ω,
        ε = max(1, κ_f (ι_f max|D| + max|Ḋ|)) [rad/s³] with D from
        :func:`acceleration_demand`, κ_f = ``fault_fraction``, ι_f = ``fault_rate``.
    """
    h = heuristic or GainHeuristic()
    omega = bandwidth(robot, h)
    ref = reference if reference is not None else default_reference(robot)
    peak, rate = acceleration_demand(robot, ref)
    epsilon = np.maximum(1.0, h.fault_fraction * (h.fault_rate * peak + rate))
    return AFTSMCGains(
        alpha=0.1 * omega,
        beta=0.9 * omega / h.k,
        lam=h.lam,
        k=h.k,
        c1=omega,
        c2=0.1 * omega,
        eta=h.eta,
        epsilon=epsilon,
        iota_a=h.iota_a,
        rho0=0.0,
        leakage=h.leakage,
    )


def controller_defaults(
    name: str,
    nominal: RobotModel,
    reference: Reference | None = None,
    *,
    heuristic: Callable[..., Gains] | None = None,
) -> tuple[Gains, str]:
    """The gains a controller given only by name gets, and where they come from.

    The one place this is decided, for :func:`pinftc.simulate`,
    :func:`pinftc.make_controller`, scenario files without gains and ``pinftc run``:

    * AFTSMC on the paper's arm (``PAPER_ARM``, loaded by that name): the paper's gains
      (:meth:`AFTSMCGains.paper`), preset ``"paper"``;
    * AFTSMC on any other arm: :func:`heuristic_gains` of ``nominal`` for ``reference``,
      preset ``"heuristic"``;
    * other controllers, an installed plugin's included: their ``default()`` gains, else
      their dataclass defaults, preset ``"default"``.

    Args:
        name: Registered controller name (built in or an installed plugin's).
        nominal: The controller's model.
        reference: The trajectory to track; default :func:`default_reference`.
        heuristic: Replaces :func:`heuristic_gains` (campaigns pass a cached one).

    Raises:
        UnknownControllerError: ``name`` is not registered (lists the names).
        PluginError: the plugin named failed to import or is not a Controller subclass.
    """
    cls = controller_class(name)
    if cls.gains_type is AFTSMCGains:
        if nominal.catalog_name == PAPER_ARM:
            return AFTSMCGains.paper(), "paper"
        return (heuristic or heuristic_gains)(nominal, reference), "heuristic"
    factory = getattr(cls.gains_type, "default", None)
    return (factory() if callable(factory) else cls.gains_type()), "default"


def gravity_load(robot: RobotModel, posture: Sequence[float] | Array, kappa: float = 0.3) -> float:
    """max_i |G_i(q)| / ((1 − κ) τ̄_i): the share of the faulty effort gravity alone takes.

    Joints without a URDF effort limit do not count. Above 1 no controller can hold the
    posture after a loss of effectiveness κ on every joint (S26).
    """
    q = robot.configuration(np.asarray(posture, dtype=float))
    gravity = pin.computeGeneralizedGravity(robot.model, robot.model.createData(), q)
    limit = robot.effort_limit
    ok = np.isfinite(limit) & (limit > 0)
    if not ok.any() or kappa >= 1:
        return 0.0 if not ok.any() else math.inf
    return float(np.max(np.abs(gravity[ok]) / ((1.0 - kappa) * limit[ok])))


def feasible_home(
    robot: RobotModel, kappa: float = 0.3, start: Sequence[float] | Array | None = None
) -> Array:
    """A posture near ``start`` (default :func:`home_posture`) with a low :func:`gravity_load`.

    Coordinate search: twice over the joints with finite limits, each joint's angle is set to
    the best of 17 values inside its limits (keeping room for the default amplitude and the
    0.05 rad margin), the others fixed. Used by :func:`default_scenario` only when the
    default home is infeasible under the default fault (S26).
    """
    home = home_posture(robot) if start is None else np.array(start, dtype=float)
    lower, upper = angle_limits(robot)
    room = 0.15 + _ANGLE_MARGIN
    best = gravity_load(robot, home, kappa)
    for _ in range(2):
        for j in range(robot.nv):
            lo, hi = lower[j] + room, upper[j] - room
            if not (math.isfinite(lo) and math.isfinite(hi)) or hi <= lo:
                lo, hi = home[j] - math.pi, home[j] + math.pi
            for value in np.linspace(lo, hi, 17):
                trial = home.copy()
                trial[j] = value
                load = gravity_load(robot, trial, kappa)
                if load < best - 1e-12:
                    best, home = load, trial
    return home


def default_scenario(
    robot: str | RobotModel,
    *,
    duration: float = 10.0,
    step: float = 1e-3,
    fault_onset: float | None = None,
    fault_joints: Sequence[int | str] | None = None,
    fault_kappa: float = 0.3,
    fault_rate: float = 1.0,
    nominal_scale: float = 0.95,
    saturation: bool = True,
    home: str | Sequence[float] | Array | None = None,
) -> Scenario:
    """A scenario for any arm: sinusoids about home, a 30 % loss of effectiveness.

    The arm starts on the reference (q(0) = q_d(0), q̇(0) = q̇_d(0)); the nominal model is
    the plant with inertias × ``nominal_scale``; torques saturate at the URDF effort limits.
    Pair it with :func:`heuristic_gains` of ``scenario.nominal``.

    Feasibility (S26): when the arm cannot follow the reference about its home posture
    under the fault (e.g. example-robot-data's talos_left_arm, whose shoulder needs 97 % of
    its effort limit to hold the mid-limit posture against gravity), the reference is
    centred on :func:`feasible_home` instead; if that is still infeasible a
    :class:`PinftcWarning` says which joint falls short and by how much (a run will then
    fail whatever the controller). A ``home`` you give is never moved: it only warns.

    Args:
        robot: A robot name (see ``pinftc robots``) or a loaded model.
        duration: T [s].
        step: h [s] (BS3).
        fault_onset: T_k [s]; default half the duration.
        fault_joints: Joints losing effectiveness; None for all (the paper's choice).
        fault_kappa: κ, fraction of torque lost.
        fault_rate: ι [1/s] (inf: abrupt).
        nominal_scale: Nominal-to-true inertia ratio.
        saturation: Clip torques at the URDF effort limits.
        home: The posture the reference is centred on: None for :func:`home_posture`,
            ``"middle"`` for :func:`middle_posture`, the name of one of the model file's
            :func:`keyframes` (MJCF ``<key name=...>``), or nv joint angles [rad].

    Raises:
        ParameterError: a bad ``duration``/``step``/``robot``/``home`` (an unknown keyframe
            lists the file's keyframes), or a home outside the joint limits.
        ModelError: the joint-space mass matrix is singular at home (massless links, which
            ``validate=False`` let through): names the links and joints.
    """
    from pinftc.feasibility import feasibility  # it builds on scenarios

    for label, value in (("duration", duration), ("step", step)):
        if not (is_real(value) and math.isfinite(value) and value > 0):
            raise ParameterError(label, value, "a finite number > 0 [s]")
    arm = load_robot(robot) if isinstance(robot, str) else robot
    if not isinstance(arm, RobotModel):
        raise ParameterError("robot", robot, "a robot name or a RobotModel")
    centre = _chosen_home(arm, home)
    require_regular_mass_matrix(arm, centre)
    onset = 0.5 * duration if fault_onset is None else fault_onset
    faults = (
        (LossOfEffectiveness(joints=fault_joints, onset=onset, rate=fault_rate, kappa=fault_kappa),)
        if fault_kappa > 0
        else ()
    )

    def build(reference: SinusoidalReference) -> Scenario:
        qd0, vd0, _ = reference(0.0)
        return Scenario(
            robot=arm,
            nominal=arm.scaled(nominal_scale),
            reference=reference,
            q0=qd0,
            v0=vd0,
            duration=duration,
            step=step,
            integrator="bs3",
            faults=faults,
            saturation="urdf" if saturation else None,
            name=f"{arm.name}-default",
        )

    scenario = build(default_reference(arm, home=centre))
    if home is not None and faults:
        check = feasibility(scenario)
        if not check.feasible:
            warnings.warn(
                f"{arm.name}: the default fault ({fault_kappa:g} loss of effectiveness) is "
                f"infeasible about the home posture you chose: {check.summary()} (S26)",
                PinftcWarning,
                stacklevel=2,
            )
        return scenario
    if not faults or feasibility(scenario).feasible:
        return scenario
    kappa = float(np.max(np.asarray(fault_kappa, dtype=float)))
    moved = build(default_reference(arm, home=feasible_home(arm, kappa)))
    check = feasibility(moved)
    if check.feasible:
        return moved
    warnings.warn(
        f"{arm.name}: no home posture found where the default fault ({fault_kappa:g} loss of "
        f"effectiveness) is feasible: {check.summary()} (S26)",
        PinftcWarning,
        stacklevel=2,
    )
    return moved


def _chosen_home(arm: RobotModel, home: str | Sequence[float] | Array | None) -> Array:
    """The posture ``default_scenario(..., home=...)`` centres the reference on [rad]."""
    if home is None:
        return home_posture(arm)
    if isinstance(home, str):
        if home == "middle":
            return middle_posture(arm)
        named = keyframes(arm)
        if home in named:
            return named[home]
        choices = ", ".join(repr(k) for k in sorted(named)) or "none in this model file"
        raise ParameterError(
            "home",
            home,
            f"'middle', a keyframe of {arm.name}'s model file ({choices}) or "
            f"{arm.nv} joint angles [rad]",
        )
    try:
        angles = np.asarray(home, dtype=float)
    except (TypeError, ValueError):
        angles = np.empty(0)
    if angles.shape != (arm.nv,) or not np.all(np.isfinite(angles)):
        raise ParameterError(
            "home", home, f"'middle', a keyframe name or {arm.nv} finite joint angles [rad]"
        )
    return angles


def require_regular_mass_matrix(robot: RobotModel, posture: Sequence[float] | Array) -> None:
    """Refuse an arm whose joint-space mass matrix M(q) (S1) is singular at ``posture``.

    Forward dynamics solve M(q) q̈ = τ − C q̇ − G; a joint whose subtree carries no mass or
    inertia (massless links, let through by ``load_robot(..., validate=False)``) makes M
    singular and every solve fail.

    Raises:
        ModelError: names the joints that move no inertia and the massless links.
    """
    q = robot.configuration(np.asarray(posture, dtype=float))
    mass = pin.crba(robot.model, robot.model.createData(), q)
    mass = np.triu(mass) + np.triu(mass, 1).T
    if not np.all(np.isfinite(mass)):
        raise ModelError(f"{robot.name}: the joint-space mass matrix (S1) is not finite at home")
    eig, vectors = np.linalg.eigh(mass)
    tol = 1e-12 * max(1.0, float(eig[-1]))
    if eig[0] > tol:
        return
    null = np.abs(vectors[:, eig <= tol])  # the motions that move no inertia
    joints = [robot.joint_names[i] for i in np.flatnonzero(np.max(null, axis=1) > 0.1)]
    massless = [
        link
        for j, link in enumerate(robot.link_names, start=1)
        if not float(robot.model.inertias[j].mass) > 0
    ]
    raise ModelError(
        f"{robot.name}: the joint-space mass matrix M(q) (S1) is singular at home "
        f"(smallest eigenvalue {eig[0]:.3g}): joints {', '.join(joints)} move no mass or "
        f"inertia, so the dynamics cannot be solved; massless links: "
        f"{', '.join(massless) or 'none'}. Give them a mass and inertia in the model file "
        "(the physical checks that --no-validate / validate=False skipped refuse them)"
    )
