"""sync_formation_env — multi-robot time-varying formation benchmark (PettingZoo parallel API)."""

from typing import Any

from ._deprecation import deprecated_alias
from .actuators import ActuatorSpec
from .config import EnvConfig, RewardWeights
from .disturbances import Disturbance, DisturbanceSpec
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
from .randomisation import DomainRandomisation
from .scenarios import SCENARIOS, make_config, scenario_names
from .sensing import SensingSpec
from .slip import SlipSpec

__version__ = "0.2.0"

#: deprecated American spellings -> the names they stand for (same objects)
_DEPRECATED = {"DomainRandomization": "DomainRandomisation"}


def __getattr__(name: str) -> Any:
    return deprecated_alias(__name__, name, _DEPRECATED, globals())


__all__ = [
    "ActuatorSpec", "Disturbance", "DisturbanceSpec", "DomainRandomisation", "SCENARIOS", "SensingSpec", "SlipSpec",
    "CircleCentre", "Constant", "Engine", "EnvConfig", "ExponentialApproach", "FixedCentre", "FormationRanges",
    "FormationSpec", "LemniscateCentre", "LineCentre", "OBS_INDEX", "OBS_NAMES", "RewardWeights", "RobotParams",
    "Sinusoid", "StepResult", "SyncFormationEnv", "TERMINATION_REASONS", "INFO_KEYS", "TEST_FORMATION_SEEDS",
    "TRAIN_FORMATION_SEEDS", "formation_seeds", "generate_formation", "make_config", "parallel_env",
    "scenario_names", "__version__",
]  # fmt: skip
