"""Versioned entry point (PettingZoo convention): ``parallel_env``, ``env`` (AEC) and ``raw_env``."""

from pettingzoo.utils.conversions import parallel_to_aec

from .env import SyncFormationEnv, parallel_env

raw_env = SyncFormationEnv


def env(**kwargs):
    """The AEC version of the environment, via ``parallel_to_aec``."""
    return parallel_to_aec(parallel_env(**kwargs))


__all__ = ["env", "parallel_env", "raw_env"]
