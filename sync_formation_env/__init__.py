"""sync_formation_env — multi-robot time-varying formation benchmark (PettingZoo parallel API)."""

from .config import EnvConfig, RewardWeights
from .engine import Engine, StepResult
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
from .observation import OBS_INDEX, OBS_NAMES
from .params import RobotParams
from .scenarios import make_config, scenario_names

__version__ = "0.1.0"

__all__ = [
    "CircleCentre", "Constant", "Engine", "EnvConfig", "ExponentialApproach", "FixedCentre", "FormationSpec",
    "LemniscateCentre", "LineCentre", "OBS_INDEX", "OBS_NAMES", "RewardWeights", "RobotParams", "Sinusoid",
    "StepResult", "SyncFormationEnv", "make_config", "parallel_env", "scenario_names", "__version__",
]  # fmt: skip
