"""pinftc: adaptive fault-tolerant sliding-mode control of robot arms on Pinocchio.

Data flow: robot model (:func:`load_robot`) → scenario (:class:`Scenario`, reference,
faults, disturbance) → controller (:class:`AFTSMC`, ...) → :func:`simulate` →
:class:`Result` (arrays + :meth:`Result.metrics`); :func:`simulate_batch` runs many
scenarios of one arm in lockstep; :func:`tune` searches a controller's gains under a
budget (Optuna, imported lazily). The viewer, plots and CLI are imported
lazily from their own modules.
"""

from pinftc.batch import BatchCompatibility, batch_compatible, simulate_batch
from pinftc.campaign import Campaign, CampaignResult
from pinftc.controllers import (
    AFTSMC,
    CONTROLLERS,
    AFTSMCGains,
    BoundaryLayerSMC,
    BoundaryLayerSMCGains,
    ComputedTorque,
    ComputedTorqueGains,
    Controller,
    FixedTimeSuperTwisting,
    FixedTimeSuperTwistingGains,
    Gains,
    NFTSMFixedTime,
    NFTSMFixedTimeGains,
    OpenLoop,
    SearchRange,
    ZeroTorque,
    make_controller,
)
from pinftc.defaults import default_scenario, heuristic_gains
from pinftc.disturbance import (
    CallableDisturbance,
    Disturbance,
    Friction,
    NoDisturbance,
    SinusoidalDisturbance,
)
from pinftc.errors import (
    ClusterLostError,
    DivergenceError,
    GainError,
    InvalidInertiaError,
    MeshNotFoundError,
    ModelError,
    ModelStructureError,
    OutputError,
    ParameterError,
    PinftcError,
    PinftcWarning,
    ResultFileError,
    ScenarioError,
    UnknownControllerError,
    UnknownJointError,
    UnknownNameError,
    UnknownRobotError,
    URDFParseError,
    UserFunctionError,
)
from pinftc.faults import (
    Bias,
    CustomFault,
    Drift,
    Fault,
    FaultModel,
    Float,
    FrozenSensor,
    HardOver,
    Intermittent,
    LockInPlace,
    LossOfEffectiveness,
    SensorBias,
    SensorNoise,
    fault_evolution,
    fault_from_dict,
)
from pinftc.fdi import MomentumObserver, ResidualObserver
from pinftc.feasibility import Feasibility, feasibility
from pinftc.integrators import INTEGRATORS, ButcherTableau
from pinftc.loop import DigitalController
from pinftc.metrics import METRIC_DEFINITIONS, Metrics, MetricsConfig, compute_metrics
from pinftc.outcome import OUTCOMES, Criteria, Outcome
from pinftc.paper import paper_scenario
from pinftc.plants import PinocchioPlant, Plant
from pinftc.reference import (
    CallableReference,
    HoldReference,
    MinimumJerkReference,
    Reference,
    SinusoidalReference,
    TableReference,
)
from pinftc.result import Result
from pinftc.robot import RobotModel, load_robot, robot_names
from pinftc.scenario import SampledMode, Scenario
from pinftc.scenario_file import ScenarioFile, load_scenario_file
from pinftc.simulator import simulate
from pinftc.tuning import Budget, TuneResult, tune

__version__ = "0.1.0"

__all__ = [
    "AFTSMC",
    "CONTROLLERS",
    "INTEGRATORS",
    "METRIC_DEFINITIONS",
    "OUTCOMES",
    "AFTSMCGains",
    "BatchCompatibility",
    "Bias",
    "BoundaryLayerSMC",
    "BoundaryLayerSMCGains",
    "Budget",
    "ButcherTableau",
    "CallableDisturbance",
    "CallableReference",
    "Campaign",
    "CampaignResult",
    "ClusterLostError",
    "ComputedTorque",
    "ComputedTorqueGains",
    "Controller",
    "Criteria",
    "CustomFault",
    "DigitalController",
    "Disturbance",
    "DivergenceError",
    "Drift",
    "Fault",
    "FaultModel",
    "Feasibility",
    "FixedTimeSuperTwisting",
    "FixedTimeSuperTwistingGains",
    "Float",
    "Friction",
    "FrozenSensor",
    "GainError",
    "Gains",
    "HardOver",
    "HoldReference",
    "Intermittent",
    "InvalidInertiaError",
    "LockInPlace",
    "LossOfEffectiveness",
    "MeshNotFoundError",
    "Metrics",
    "MetricsConfig",
    "MinimumJerkReference",
    "ModelError",
    "ModelStructureError",
    "MomentumObserver",
    "NFTSMFixedTime",
    "NFTSMFixedTimeGains",
    "NoDisturbance",
    "OpenLoop",
    "Outcome",
    "OutputError",
    "ParameterError",
    "PinftcError",
    "PinftcWarning",
    "PinocchioPlant",
    "Plant",
    "Reference",
    "ResidualObserver",
    "Result",
    "ResultFileError",
    "RobotModel",
    "SampledMode",
    "Scenario",
    "ScenarioError",
    "ScenarioFile",
    "SearchRange",
    "SensorBias",
    "SensorNoise",
    "SinusoidalDisturbance",
    "SinusoidalReference",
    "TableReference",
    "TuneResult",
    "URDFParseError",
    "UnknownControllerError",
    "UnknownJointError",
    "UnknownNameError",
    "UnknownRobotError",
    "UserFunctionError",
    "ZeroTorque",
    "__version__",
    "batch_compatible",
    "compute_metrics",
    "default_scenario",
    "fault_evolution",
    "fault_from_dict",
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
