"""Many scenarios of one arm at once: :func:`simulate_batch` and :func:`batch_compatible`.

Runs whose every part has a compiled form (see :func:`batch_compatible`) and that share

* the plant model and the controller's nominal model, compared as Pinocchio models
  (``pinocchio.Model.__eq__``: every joint, placement, inertia, limit, frame, name and
  gravity equal; two ``load_robot("panda")`` calls give equal models, a nominal scaled by
  0.98 and one by 0.97 do not), and
* the control law (AFTSMC or computed torque), the integrator and the step h

form a group and advance in lockstep through the compiled engine (:mod:`pinftc.engine`):
one ``rneaInParallel`` and one ``abaInParallel`` call per integrator stage for the whole
group, and the rest as array code over the group. Everything else about a run (gains,
reference, initial state, faults, disturbance, friction, saturation, velocity bound,
duration) is its own parameter row. :func:`pinftc.simulate` runs its compiled path through
the same engine as a batch of one, so each run's Result is the one ``simulate`` gives
(bit for bit, whichever group it lands in). Other runs fall back to ``simulate``.

What depends only on the arm and the reference is computed once per call, not per run:
the default gains of a controller given by name (heuristic gains, sized from the
reference) and the reference's inverse dynamics in the feasibility check (S26).
"""

from __future__ import annotations

import numbers
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

from pinftc._validation import clamp_to_cores
from pinftc.controllers import Controller, Gains
from pinftc.defaults import controller_defaults
from pinftc.engine import StageKernels, run_lockstep
from pinftc.errors import ParameterError, PinftcError
from pinftc.feasibility import ReferenceTorques
from pinftc.reference import SharedPerReference
from pinftc.result import Result
from pinftc.scenario import Scenario
from pinftc.simulator import _PreparedRun, _resolve_controller, simulate

__all__ = [
    "DEFAULT_GROUP_SIZE",
    "BatchCompatibility",
    "batch_compatible",
    "batch_groups",
    "simulate_batch",
]

DEFAULT_GROUP_SIZE = 64
"""Runs advanced together at most. Past ~64 the batch calls gain little per run, while
the group's logs (~16 MB per 10 s panda run at h = 5e-4 s) all exist until it ends."""

ControllerSpec = str | Controller
GainsSpec = Gains | dict[str, Any] | None


@dataclass(frozen=True)
class BatchCompatibility:
    """Whether a run can go through the lockstep engine, and why not.

    Truthy when compatible; unpacks as ``(compatible, reason)``.

    Attributes:
        compatible: True when the run has a compiled form.
        reason: Why not (empty when compatible).
    """

    compatible: bool
    reason: str = ""

    def __bool__(self) -> bool:
        return self.compatible

    def __iter__(self) -> Iterator[Any]:
        return iter((self.compatible, self.reason))


def batch_compatible(
    scenario: Scenario,
    controller: ControllerSpec = "aftsmc",
    *,
    gains: GainsSpec = None,
    plant: Any = "pinocchio",
) -> BatchCompatibility:
    """Whether :func:`simulate_batch` runs this scenario in a lockstep group.

    Incompatible: sampled mode; a joint other than revolute, prismatic or continuous
    (continuous joints, nq != nv, are compatible, but not with a frozen sensor); a
    controller other than the five
    built-in laws (AFTSMC, computed torque, boundary-layer SMC, Ref. [25], Ref. [27]) or a
    subclass of them; a reference other than sinusoidal,
    minimum-jerk or hold (``reference=None``), e.g. a user callable; a user fault
    (:class:`~pinftc.faults.CustomFault`, a callable bias), an intermittent one of more than
    four windows or more than one sensor noise; a disturbance other than none or
    sinusoidal; numba off; a plant other than pinftc's own (``plant="mujoco"``, a
    :class:`~pinftc.plants.PlantChoice` or :class:`~pinftc.plants.Plant` other than the
    Pinocchio one): it steps with its own integrator. Runs on different models are
    compatible but go to different groups.

    Args:
        scenario: The experiment.
        controller: A registered name or a controller built on ``scenario.nominal``.
        gains: Gains for a controller given by name.
        plant: The plant it would run on (as ``simulate``'s ``plant``).

    Raises:
        ParameterError: ``controller``/``gains`` do not fit the scenario (as ``simulate``).
    """
    if not isinstance(scenario, Scenario):
        raise ParameterError("scenario", scenario, "a Scenario")
    run = _PreparedRun.build(scenario, _resolve_controller(scenario, controller, gains))
    kind = getattr(plant, "kind", None) or getattr(plant, "name", None) or plant
    if not (isinstance(kind, str) and kind == "pinocchio"):
        return BatchCompatibility(
            False, f"the {kind} plant steps with its own integrator, not the compiled engine"
        )
    if isinstance(run.compiled, StageKernels):
        return BatchCompatibility(True)
    return BatchCompatibility(False, run.compiled)


def batch_groups(
    runs: Iterable[tuple[Scenario, Controller] | None],
) -> tuple[list[list[int]], list[int]]:
    """How :func:`simulate_batch` would group these runs (the same rule, applied once).

    Args:
        runs: (scenario, controller built on its nominal) pairs, or None for a run that
            could not be built. Consumed once; only one run per group is kept alive, so
            a generator over many runs needs little memory.

    Returns:
        The groups (indices in input order, each group in input order) and the indices
        of the runs that fall back to ``simulate`` (incompatible, None, or a controller
        that does not fit its scenario).
    """

    def prepared() -> Iterator[_PreparedRun | None]:
        for pair in runs:
            try:
                run = None if pair is None else _PreparedRun.build(*pair)
            except PinftcError:  # simulate raises it again for this run alone
                run = None
            yield run

    return _groups(prepared())


def simulate_batch(
    scenarios: Sequence[Scenario],
    controllers: ControllerSpec | Sequence[ControllerSpec] = "aftsmc",
    *,
    gains: GainsSpec | Sequence[GainsSpec] = None,
    threads: int = 1,
    group_size: int = DEFAULT_GROUP_SIZE,
    progress: Callable[[float], None] | None = None,
) -> list[Result]:
    """Simulate many scenarios, those of one arm in lockstep (continuous mode).

    Each Result is the one ``simulate(scenario, controller, raise_on_divergence=False)``
    gives: a diverging run is stopped at its divergence with its partial result
    (``status == "diverged"``) and does not stop or perturb the others; runs of different
    durations end at their own.

    Args:
        scenarios: The experiments.
        controllers: One registered name or controller for all, or one per scenario.
        gains: Gains for controllers given by name: one for all, or one per scenario.
        threads: Threads of Pinocchio's parallel calls and of the compiled law (numba's
            threads, at most its pool size) in each group; the numbers do not depend on
            it. The default 1 suits one process per core (campaign workers); more use
            OpenMP threads in-process (on a busy machine set ``OMP_WAIT_POLICY=PASSIVE``
            before starting Python, or spinning threads slow everything down). At most the
            cores this process may use: more are clamped to them with a PinftcWarning
            (thousands would abort OpenMP).
        group_size: Most runs advanced together.
        progress: Called with the completed fraction of runs.

    Returns:
        One Result per scenario, in order.

    Raises:
        ParameterError: bad ``threads``/``group_size``, a sequence of controllers or gains
            of another length than ``scenarios``, or a controller that does not fit its
            scenario.
    """
    for name, value in (("threads", threads), ("group_size", group_size)):
        if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 1:
            raise ParameterError(name, value, "an integer >= 1")
    threads = clamp_to_cores("threads", int(threads))  # OpenMP dies at thousands
    if isinstance(scenarios, (Scenario, str, bytes)) or not isinstance(scenarios, Iterable):
        raise ParameterError("scenarios", scenarios, "a sequence of Scenarios")
    scenarios = list(scenarios)
    for i, scenario in enumerate(scenarios):
        if not isinstance(scenario, Scenario):
            raise ParameterError(f"scenarios[{i}]", scenario, "a Scenario")
    ctrls = _per_scenario("controllers", controllers, len(scenarios), (str, Controller))
    gain_list = _per_scenario("gains", gains, len(scenarios), (Gains, dict, type(None)))
    defaults = _DefaultGains()
    runs = [
        _PreparedRun.build(s, _resolve_controller(s, c, g, defaults))
        for s, c, g in zip(scenarios, ctrls, gain_list, strict=True)
    ]
    reference_torques = ReferenceTorques()  # the feasibility checks' shared part
    results: list[Result | None] = [None] * len(runs)
    done = 0

    def report(count: int) -> None:
        nonlocal done
        done += count
        if progress is not None:
            progress(done / len(runs))

    groups, fallback = _groups(runs)
    for members in groups:
        for start in range(0, len(members), int(group_size)):
            chunk = members[start : start + int(group_size)]
            first = runs[chunk[0]]
            outcomes = run_lockstep(
                [runs[i].compiled_run() for i in chunk],
                first.loop.model,
                first.controller.nominal.model,
                first.tableau,
                first.h,
                first.controller.internal_names,
                threads=int(threads),
            )
            for i, outcome in zip(chunk, outcomes, strict=True):
                results[i] = runs[i].result(
                    outcome.fields, outcome.failure, False, reference_torques
                )
            report(len(chunk))
    for i in fallback:
        results[i] = simulate(scenarios[i], runs[i].controller, raise_on_divergence=False)
        report(1)
    return [r for r in results if r is not None]


class _DefaultGains:
    """The gains of controllers given by name, computed once per arm and reference.

    :func:`~pinftc.defaults.controller_defaults` depends on the nominal model, the name it
    was loaded by (the paper's arm, home postures) and the reference (heuristic gains):
    shared with :class:`~pinftc.reference.SharedPerReference`.
    """

    def __init__(self) -> None:
        self._shared = SharedPerReference()

    def __call__(self, name: str, scenario: Scenario) -> Gains:
        nominal, reference = scenario.nominal, scenario.reference
        gains: Gains = self._shared.get(
            reference,
            nominal.model,
            (name, nominal.catalog_name),
            lambda: controller_defaults(name, nominal, reference)[0],
        )
        return gains


def _per_scenario(name: str, value: Any, count: int, single: tuple[type, ...]) -> list[Any]:
    """``value`` repeated ``count`` times, or the sequence of ``count`` values given."""
    if isinstance(value, single):
        return [value] * count
    if not isinstance(value, (list, tuple)) or len(value) != count:
        raise ParameterError(name, value, f"one value for all or a list of {count}")
    return list(value)


def _groups(runs: Iterable[_PreparedRun | None]) -> tuple[list[list[int]], list[int]]:
    """Indices of runs that can advance together (in input order), and the fallbacks."""
    groups: list[tuple[tuple[Any, ...], Any, Any, list[int]]] = []
    fallback: list[int] = []
    for i, run in enumerate(runs):
        if run is None or not isinstance(run.compiled, StageKernels):
            fallback.append(i)
            continue
        key = (
            run.compiled.law,
            run.controller.n_states,
            run.controller.internal_names,
            run.loop.scenario.integrator,
            run.h,
        )
        plant, nominal = run.loop.model, run.controller.nominal.model
        for group_key, group_plant, group_nominal, members in groups:
            if group_key == key and group_plant == plant and group_nominal == nominal:
                members.append(i)
                break
        else:
            groups.append((key, plant, nominal, [i]))
    return [members for *_, members in groups], fallback
