"""Named scenario presets. Each is an :class:`EnvConfig`; keyword overrides replace its fields.

| name | robots | shape | centre | what it tests |
|---|---|---|---|---|
| ``paper`` | 4, ϕ_i = 45° + 90° i | a = b = 3 m, m: 1 → 3, T = 1 s | fixed at origin | the paper's run (SPEC §2, §5) |
| ``asymmetric`` | 5, unevenly spaced ϕ | a = 4 m, b = 2.5 m, m: 1 → 3, T = 1.5 s | fixed at origin | coupling when the formation is not symmetric |
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

from .config import EnvConfig
from .formation import ExponentialApproach, FixedCentre, FormationSpec

__all__ = ["SCENARIOS", "make_config", "register_scenario", "scenario_names"]


def _paper() -> EnvConfig:
    return EnvConfig(
        n_robots=4,
        formation=FormationSpec(
            power=ExponentialApproach(start=1.0, final=3.0, time_constant=1.0),
            a=3.0,
            b=3.0,
            centre=FixedCentre(0.0, 0.0),
            phi=tuple(math.radians(45.0 + 90.0 * i) for i in range(4)),
        ),
        horizon=10.0,
        initial_heading=0.0,
    )


def _asymmetric() -> EnvConfig:
    return EnvConfig(
        n_robots=5,
        formation=FormationSpec(
            power=ExponentialApproach(start=1.0, final=3.0, time_constant=1.5),
            a=4.0,
            b=2.5,
            centre=FixedCentre(0.0, 0.0),
            phi=tuple(math.radians(d) for d in (20.0, 75.0, 150.0, 230.0, 300.0)),
        ),
        horizon=10.0,
        initial_heading=0.0,
    )


SCENARIOS: dict[str, Callable[[], EnvConfig]] = {"paper": _paper, "asymmetric": _asymmetric}


def register_scenario(name: str, factory: Callable[[], EnvConfig]) -> None:
    """Add a named preset (``factory`` returns an :class:`EnvConfig`)."""
    if name in SCENARIOS:
        raise ValueError(f"scenario {name!r} is already registered")
    SCENARIOS[name] = factory


def scenario_names() -> tuple[str, ...]:
    return tuple(SCENARIOS)


def make_config(scenario: str | EnvConfig = "paper", **overrides: Any) -> EnvConfig:
    """The preset ``scenario`` (a name or an :class:`EnvConfig`) with ``overrides`` applied.

    Overriding ``n_robots`` on a preset whose angles follow from N (``phi`` given explicitly)
    re-spaces them evenly.
    """
    if isinstance(scenario, EnvConfig):
        base = scenario
    elif isinstance(scenario, str) and scenario in SCENARIOS:
        base = SCENARIOS[scenario]()
    else:
        raise ValueError(f"unknown scenario {scenario!r}; available: {', '.join(SCENARIOS)}")
    if "n_robots" in overrides and "formation" not in overrides and overrides["n_robots"] != base.n_robots:
        n = overrides["n_robots"]
        if isinstance(n, int) and not isinstance(n, bool) and n >= 3:
            base = dataclasses.replace(base, n_robots=n, formation=dataclasses.replace(base.formation, phi=None))
    return EnvConfig.from_kwargs(base, **overrides)
