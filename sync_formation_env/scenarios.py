"""Named scenario presets. Each is an :class:`EnvConfig`; keyword overrides replace its fields.

| name | robots | shape | centre | what it tests |
|---|---|---|---|---|
| ``paper`` | 4, ϕ_i = 45° + 90° i | a = b = 3 m, m: 1 → 3, T = 1 s | fixed at origin | the paper's run (SPEC §2, §5) |
| ``asymmetric`` | 5, unevenly spaced ϕ | a = 4 m, b = 2.5 m, m: 1 → 3, T = 1.5 s | fixed at origin | coupling when the formation is not symmetric |
| ``mismatch`` | as ``paper`` | as ``paper`` | fixed at origin | model mismatch: per-robot mass ×U(0.7, 1.3), body inertia ×U(0.6, 1.4), wheel radius and half axle ×U(0.95, 1.05) drawn at reset; torque limit 30 N·m (instead of 50) |
| ``noisy`` | as ``paper`` | as ``paper`` | fixed at origin | sensing: noise std 1 cm (x, y), 0.01 rad (θ), 0.02 m/s (v), 0.02 rad/s (ω); neighbour messages 4 steps (20 ms) late, 20 % dropped per link |
| ``slippery`` | as ``paper`` | as ``paper`` | fixed at origin | grip μ = 0.3 (robots skid when ‖λ1‖ > 94 N); lateral impulse 20 N·s on robot 0 at 3 s, 60 N step push along x on robot 2 for 5–6 s, periodic 20 N·m yaw torque (1 s period) on robot 1 for 2–6 s |
| ``disturbed`` | as ``paper`` | as ``paper`` | along x at 0.4 m/s | formation keeping under disturbance: 1–3 events per episode drawn from its seed (:data:`FORMATION_EVENTS`: held back, weak wheel, kick, frozen) on random robots from t = 3 s; reset noise 5 cm / 0.05 rad, so seeds differ (the formation tasks' scenario) |
| ``large`` | 32, evenly spaced (:func:`~sync_formation_env.formation.default_phi`) | a = 8 ± 1 m (period 10 s), b = 6 m, m = 1 ± 0.3 (period 8 s) | circle of radius 3 m, period 30 s (0.63 m/s) | scale and trajectory tracking of the whole group, 15 s |
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from .config import EnvConfig
from .disturbances import Disturbance, DisturbanceSpec
from .events import EventFamily, EventSpec
from .formation import (
    CircleCentre,
    ExponentialApproach,
    FixedCentre,
    FormationSpec,
    LineCentre,
    Sinusoid,
    default_phi,
)
from .randomisation import DomainRandomisation
from .sensing import SensingSpec
from .slip import SlipSpec

__all__ = [
    "SCENARIOS", "FORMATION_EVENTS", "FORMATION_GENERALISATION_EVENTS", "FORMATION_CENTRE", "make_config",
    "register_scenario", "scenario_names",
]  # fmt: skip

#: the events of ``disturbed`` (and of the formation tasks' training, validation and test): every kind, weak wheels
FORMATION_EVENTS = EventSpec(
    families=(
        EventFamily("held_back", magnitude=(100.0, 250.0), duration=(1.0, 2.0)),
        EventFamily("wheel_fault", magnitude=(0.1, 0.3), duration=(1.0, 2.0)),
        EventFamily("kick", magnitude=(10.0, 25.0)),
        EventFamily("frozen", duration=(0.5, 1.5)),
    ),
    count=(1, 3),
    window=(3.0, 6.5),
)
#: the formation tasks' generalisation split: stalled wheels (a factor never drawn in training) and harder drags
FORMATION_GENERALISATION_EVENTS = dataclasses.replace(
    FORMATION_EVENTS,
    families=(
        EventFamily("held_back", magnitude=(250.0, 400.0), duration=(1.0, 2.0)),
        EventFamily("wheel_fault", magnitude=(0.0, 0.05), duration=(1.0, 2.0)),
        EventFamily("kick", magnitude=(10.0, 25.0)),
        EventFamily("frozen", duration=(0.5, 1.5)),
    ),
)
#: ``disturbed``'s centre path: the paper's shape drives along x at 0.4 m/s (on a static formation the robots are
#: at rest once the shape has settled, and a drag, a weak wheel or a freeze would change nothing)
FORMATION_CENTRE = LineCentre(start=(0.0, 0.0), velocity=(0.4, 0.0))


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


def _mismatch() -> EnvConfig:
    return dataclasses.replace(
        _paper(),
        randomisation=DomainRandomisation(
            mass=(0.7, 1.3), inertia=(0.6, 1.4), wheel_radius=(0.95, 1.05), half_axle=(0.95, 1.05)
        ),
        torque_limit=30.0,
    )


def _noisy() -> EnvConfig:
    return dataclasses.replace(
        _paper(),
        sensing=SensingSpec(
            position_noise=0.01,
            heading_noise=0.01,
            speed_noise=0.02,
            yaw_rate_noise=0.02,
            message_delay=4,
            message_drop_prob=0.2,
        ),
    )


def _slippery() -> EnvConfig:
    return dataclasses.replace(
        _paper(),
        slip=SlipSpec(friction_coefficient=0.3),
        friction_coefficient=0.3,
        disturbances=DisturbanceSpec(
            pushes=(
                Disturbance(kind="impulse", start=3.0, force=(0.0, 4000.0), robots=(0,)),  # 4000 N · 5 ms = 20 N·s
                Disturbance(kind="step", start=5.0, duration=1.0, force=(60.0, 0.0), robots=(2,)),
                Disturbance(kind="periodic", start=2.0, duration=4.0, period=1.0, torque=20.0, robots=(1,)),
            )
        ),
    )


def _disturbed() -> EnvConfig:
    paper = _paper()
    return dataclasses.replace(
        paper,
        formation=dataclasses.replace(paper.formation, centre=FORMATION_CENTRE),
        events=FORMATION_EVENTS,
        init_position_noise=0.05,
        init_heading_noise=0.05,
    )


def _large() -> EnvConfig:
    return EnvConfig(
        n_robots=32,
        formation=FormationSpec(
            power=Sinusoid(mean=1.0, amplitude=0.3, period=8.0),
            a=Sinusoid(mean=8.0, amplitude=1.0, period=10.0),
            b=6.0,
            centre=CircleCentre(radius=3.0, period=30.0),
            phi=None,
        ),
        horizon=15.0,
        initial_heading=0.0,
    )


SCENARIOS: dict[str, Callable[[], EnvConfig]] = {
    "paper": _paper,
    "asymmetric": _asymmetric,
    "mismatch": _mismatch,
    "noisy": _noisy,
    "slippery": _slippery,
    "disturbed": _disturbed,
    "large": _large,
}


def register_scenario(name: str, factory: Callable[[], EnvConfig]) -> None:
    """Add a named preset (``factory`` returns an :class:`EnvConfig`)."""
    if name in SCENARIOS:
        raise ValueError(f"scenario {name!r} is already registered")
    SCENARIOS[name] = factory


def scenario_names() -> tuple[str, ...]:
    """Names of the registered presets, in registration order."""
    return tuple(SCENARIOS)


def make_config(scenario: str | EnvConfig = "paper", **overrides: Any) -> EnvConfig:
    """The preset ``scenario`` (a name or an :class:`EnvConfig`) with ``overrides`` applied.

    :param scenario: a preset name (:func:`scenario_names`) or an :class:`EnvConfig` to start from.
    :param overrides: any :class:`EnvConfig` field. Overriding ``n_robots`` alone re-spaces the robots
        evenly (:func:`~sync_formation_env.formation.default_phi`) when the preset's angles are the even
        spacing for its own N (``paper``, ``large``, ...); a preset with its own uneven angles
        (``asymmetric``) would lose them, so that raises ``ValueError``: pass ``formation`` (with ``phi``) too.
    :raises ValueError: unknown scenario or setting, an invalid value, or the case above.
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
            phi = base.formation.phi
            if phi is not None and not np.allclose(np.asarray(phi, dtype=float), default_phi(base.n_robots)):
                name = scenario if isinstance(scenario, str) else "this configuration"
                raise ValueError(
                    f"n_robots={n} on {name!r}: its {base.n_robots} robots have their own uneven angles "
                    f"(formation.phi = {tuple(round(float(x), 4) for x in phi)} rad), which do not extend to {n} "
                    "robots; pass formation=FormationSpec(..., phi=<n angles>) too (or phi=None for even spacing)"
                )
            base = dataclasses.replace(base, n_robots=n, formation=dataclasses.replace(base.formation, phi=None))
    return EnvConfig.from_kwargs(base, **overrides)
