"""sync_formation_env — multi-robot time-varying formation benchmark (PettingZoo parallel API)."""

from .actuators import ActuatorSpec
from .config import EnvConfig, RewardWeights
from .disturbances import Disturbance
from .engine import TERMINATION_REASONS, Engine, StepResult
from .env import SyncFormationEnv, parallel_env
from .formation import (
    CircleCentre,
    Constant,
    ExponentialApproach,
    FixedCentre,
    FormationSpec,
    LemniscateCentre,
    LineCentre,
    Sinusoid,
)
from .info import INFO_KEYS
from .observation import OBS_INDEX, OBS_NAMES
from .params import RobotParams
from .procedural import (
    TEST_FORMATION_SEEDS,
    TRAIN_FORMATION_SEEDS,
    FormationRanges,
    formation_seeds,
    generate_formation,
)
from .randomization import DomainRandomization
from .scenarios import SCENARIOS, make_config, scenario_names
from .sensing import SensingSpec

__version__ = "0.1.0"

__all__ = [
    "ActuatorSpec", "Disturbance", "DomainRandomization", "SCENARIOS", "SensingSpec",
    "CircleCentre", "Constant", "Engine", "EnvConfig", "ExponentialApproach", "FixedCentre", "FormationRanges",
    "FormationSpec", "LemniscateCentre", "LineCentre", "OBS_INDEX", "OBS_NAMES", "RewardWeights", "RobotParams",
    "Sinusoid", "StepResult", "SyncFormationEnv", "TERMINATION_REASONS", "INFO_KEYS", "TEST_FORMATION_SEEDS",
    "TRAIN_FORMATION_SEEDS", "formation_seeds", "generate_formation", "make_config", "parallel_env",
    "scenario_names", "__version__",
]  # fmt: skip
