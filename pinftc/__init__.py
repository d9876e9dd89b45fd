"""pinftc: adaptive fault-tolerant sliding-mode control of robot arms on Pinocchio.

Data flow: robot model (:func:`load_robot`) → scenario (:class:`Scenario`, reference,
faults, disturbance) → controller (:class:`AFTSMC`, ...) → :func:`simulate` →
:class:`Result` (arrays + :meth:`Result.metrics`); :func:`simulate_batch` runs many
scenarios of one arm in lockstep; :class:`Campaign` sweeps them; :func:`tune` searches a
controller's gains under a budget.

The top level holds the verbs and the few types a first script needs; everything else
lives in a namespace: :mod:`pinftc.faults`, :mod:`pinftc.references`,
:mod:`pinftc.disturbances`, :mod:`pinftc.controllers`, :mod:`pinftc.detection`,
:mod:`pinftc.analysis`, :mod:`pinftc.plants`, :mod:`pinftc.integrators`,
:mod:`pinftc.errors`, :mod:`pinftc.campaign`, :mod:`pinftc.tuning`, :mod:`pinftc.plotting`,
:mod:`pinftc.viewer`. Campaigns, tuning, plots, the viewer and the MuJoCo plant load on
first use, so ``import pinftc`` imports none of optuna, distributed, pandas, pyarrow,
matplotlib, mujoco or scipy.
"""

from __future__ import annotations

import importlib
import warnings
from typing import TYPE_CHECKING, Any

from pinftc.batch import batch_compatible, simulate_batch
from pinftc.controllers import AFTSMC, CONTROLLERS, AFTSMCGains, Controller, make_controller
from pinftc.defaults import default_scenario, heuristic_gains
from pinftc.errors import PinftcError, PinftcWarning
from pinftc.feasibility import Feasibility, feasibility
from pinftc.loop import DigitalController
from pinftc.metrics import Metrics
from pinftc.outcome import Criteria
from pinftc.paper import paper_scenario
from pinftc.result import Result
from pinftc.robot import RobotModel, load_robot, robot_names
from pinftc.scenario import SampledMode, Scenario
from pinftc.scenario_file import ScenarioFile, load_scenario_file
from pinftc.simulator import simulate

if TYPE_CHECKING:
    from pinftc.campaign import Campaign, CampaignResult
    from pinftc.tuning import Budget, TuneResult, tune

__version__ = "0.1.0"

__all__ = [
    "AFTSMC",
    "CONTROLLERS",
    "AFTSMCGains",
    "Budget",
    "Campaign",
    "CampaignResult",
    "Controller",
    "Criteria",
    "DigitalController",
    "Feasibility",
    "Metrics",
    "PinftcError",
    "PinftcWarning",
    "Result",
    "RobotModel",
    "SampledMode",
    "Scenario",
    "ScenarioFile",
    "TuneResult",
    "__version__",
    "batch_compatible",
    "default_scenario",
    "feasibility",
    "heuristic_gains",
    "load_robot",
    "load_scenario_file",
    "make_controller",
    "paper_scenario",
    "robot_names",
    "simulate",
    "simulate_batch",
    "tune",
]

# Public names loaded on first use: the campaign and tuning stacks are heavy.
_LAZY = {
    "Campaign": "pinftc.campaign",
    "CampaignResult": "pinftc.campaign",
    "Budget": "pinftc.tuning",
    "TuneResult": "pinftc.tuning",
    "tune": "pinftc.tuning",
}

# Namespaces reachable as attributes without an import of their own.
_NAMESPACES = frozenset(
    {
        "analysis",
        "batch",
        "campaign",
        "controllers",
        "detection",
        "disturbances",
        "errors",
        "faults",
        "integrators",
        "plants",
        "plotting",
        "references",
        "tuning",
        "viewer",
    }
)

# Names that left the top level: they still work for one release, with a
# DeprecationWarning naming their home.
_MOVED = {
    **dict.fromkeys(
        (
            "BoundaryLayerSMC",
            "BoundaryLayerSMCGains",
            "ComputedTorque",
            "ComputedTorqueGains",
            "FixedTimeSuperTwisting",
            "FixedTimeSuperTwistingGains",
            "Gains",
            "NFTSMFixedTime",
            "NFTSMFixedTimeGains",
            "OpenLoop",
            "SearchRange",
            "ZeroTorque",
        ),
        "pinftc.controllers",
    ),
    **dict.fromkeys(
        (
            "CallableDisturbance",
            "Disturbance",
            "Friction",
            "NoDisturbance",
            "SinusoidalDisturbance",
        ),
        "pinftc.disturbances",
    ),
    **dict.fromkeys(
        (
            "ClusterLostError",
            "DivergenceError",
            "GainError",
            "InvalidInertiaError",
            "MeshNotFoundError",
            "ModelError",
            "ModelStructureError",
            "OutputError",
            "ParameterError",
            "ResultFileError",
            "ScenarioError",
            "URDFParseError",
            "UnknownControllerError",
            "UnknownJointError",
            "UnknownNameError",
            "UnknownRobotError",
            "UserFunctionError",
        ),
        "pinftc.errors",
    ),
    **dict.fromkeys(
        (
            "Bias",
            "CustomFault",
            "Drift",
            "Fault",
            "FaultModel",
            "Float",
            "FrozenSensor",
            "HardOver",
            "Intermittent",
            "LockInPlace",
            "LossOfEffectiveness",
            "SensorBias",
            "SensorNoise",
            "fault_evolution",
            "fault_from_dict",
        ),
        "pinftc.faults",
    ),
    **dict.fromkeys(("MomentumObserver", "ResidualObserver"), "pinftc.detection"),
    **dict.fromkeys(
        ("METRIC_DEFINITIONS", "MetricsConfig", "OUTCOMES", "Outcome", "compute_metrics"),
        "pinftc.analysis",
    ),
    **dict.fromkeys(("INTEGRATORS", "ButcherTableau"), "pinftc.integrators"),
    **dict.fromkeys(("PinocchioPlant", "Plant"), "pinftc.plants"),
    **dict.fromkeys(
        (
            "CallableReference",
            "HoldReference",
            "MinimumJerkReference",
            "Reference",
            "SinusoidalReference",
        ),
        "pinftc.references",
    ),
    "BatchCompatibility": "pinftc.batch",
}


def __getattr__(name: str) -> Any:
    """Load lazy names and namespaces; warn for names that moved off the top level."""
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
    elif name in _NAMESPACES:
        value = importlib.import_module(f"pinftc.{name}")
    elif name in _MOVED:
        home = _MOVED[name]
        warnings.warn(
            f"pinftc.{name} moved off the top level: use {home}.{name} "
            "(the old name goes in the next release)",
            DeprecationWarning,
            stacklevel=2,
        )
        return getattr(importlib.import_module(home), name)
    else:
        raise AttributeError(f"module 'pinftc' has no attribute {name!r}")
    globals()[name] = value  # later lookups skip this function
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__) | _NAMESPACES)
