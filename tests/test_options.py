"""The robustness options as engine plug-ins: a new option needs no engine change; specs validate; the
deprecated spellings and config forms warn and behave exactly like the new ones."""

from __future__ import annotations

import inspect
import math
import re
from dataclasses import dataclass, field

import numpy as np
import pytest

from sync_formation_env import Engine, EnvConfig, make_config
from sync_formation_env.actuators import ActuatorSpec
from sync_formation_env.config import NORMALISED, RewardWeights, is_normalised
from sync_formation_env.disturbances import Disturbance, DisturbanceSpec
from sync_formation_env.dynamics import V
from sync_formation_env.observation import OBS_INDEX, OBS_NAMES, OBS_SLICES, obs_slice
from sync_formation_env.options import EngineOption, PhysicsStep, build_options
from sync_formation_env.randomisation import DomainRandomisation
from sync_formation_env.sensing import SensingSpec
from sync_formation_env.slip import SlipSpec
from sync_formation_env.vector import BatchedEnv


# --- a toy option, defined here: a constant forward push expressed as wheel torques ------------------
class _Tailwind(EngineOption):
    def __init__(self, torque: float, batch_size: int, n_robots: int) -> None:
        super().__init__(batch_size, n_robots)
        self.extra = torque
        self.resets: list[list[int]] = []

    def reset(self, ids: np.ndarray) -> None:
        self.resets.append(ids.tolist())

    def forces(self, step: PhysicsStep) -> None:
        step.add_wheel_torque(np.full_like(step.total, self.extra))


@dataclass(frozen=True)
class TailwindSpec:
    torque: float = 0.0  # extra torque on each wheel [N·m]

    def check_config(self, config: EnvConfig) -> None:
        if self.torque > config.torque_limit:
            raise ValueError("tailwind.torque must not exceed torque_limit")

    def make_option(self, config: EnvConfig, batch_size: int) -> _Tailwind | None:
        return _Tailwind(self.torque, batch_size, config.n_robots) if self.torque else None


@dataclass(frozen=True)
class WindyConfig(EnvConfig):
    """EnvConfig plus one field: all that a new option needs."""

    tailwind: TailwindSpec = field(default_factory=TailwindSpec)


def _run(cfg: EnvConfig, steps: int = 30, action: float = 0.0) -> tuple[Engine, list]:
    eng = Engine(cfg, 2)
    eng.reset([np.random.default_rng(0), np.random.default_rng(1)])
    return eng, [eng.step(np.full((2, cfg.n_robots, 2), action)) for _ in range(steps)]


def test_a_new_option_plugs_in_with_one_config_field_and_no_engine_change():
    base = dict(action_mode="physical", max_position_error=math.inf)
    plain, _ = _run(WindyConfig(**base))
    assert plain.options == ()
    windy, _ = _run(WindyConfig(**base, tailwind=TailwindSpec(torque=5.0)))
    assert len(windy.options) == 1 and windy.options[0].resets == [[0, 1]]
    pushed, _ = _run(WindyConfig(**base), action=5.0)  # the same torque commanded instead of pushed
    np.testing.assert_array_equal(windy.robot_state, pushed.robot_state)
    assert np.all(windy.robot_state[..., V] > 0) and np.all(plain.robot_state[..., V] == 0)
    with pytest.raises(ValueError, match="tailwind.torque"):
        WindyConfig(torque_limit=1.0, tailwind=TailwindSpec(torque=5.0))


def test_the_engine_step_names_no_option():
    # (``slipping``, like ``lateral_velocity``, is the engine's lateral channel that an option may drive)
    words = ("actuator", "disturb", r"slip\b", "friction", "sensing", "measure", "message", "delay", r"lag\b", "push")
    for fn in (Engine.step, Engine._integrate_with_options):
        src = inspect.getsource(fn).lower()
        src = src.split('"""', 2)[-1]  # the code, not the docstring
        assert not [w for w in words if re.search(rf"\b{w}", src)], fn.__name__


def test_options_run_in_config_field_order_and_only_when_enabled():
    assert build_options(make_config("paper"), 1) == ()
    cfg = make_config("noisy", actuators=ActuatorSpec(control_delay=2), slip=SlipSpec(0.5))
    names = [type(o).__name__ for o in build_options(cfg, 3)]
    assert names == ["ActuatorOption", "SensingOption", "SlipOption"]


def test_a_spec_whose_make_option_returns_something_else_is_named():
    @dataclass(frozen=True)
    class Broken:
        def check_config(self, config: EnvConfig) -> None: ...

        def make_option(self, config: EnvConfig, batch_size: int) -> object:
            return 42

    @dataclass(frozen=True)
    class BrokenConfig(EnvConfig):
        broken: Broken = field(default_factory=Broken)

    with pytest.raises(TypeError, match="broken.make_option must return an EngineOption"):
        Engine(BrokenConfig(), 1)


# --- each spec validates --------------------------------------------------------------------------
@pytest.mark.parametrize(
    "make,match",
    [
        (lambda: SlipSpec(friction_coefficient=0.0), "friction_coefficient must be None"),
        (lambda: SlipSpec(friction_coefficient=True), "friction_coefficient must be None"),
        (lambda: SlipSpec(friction_coefficient=math.nan), "friction_coefficient"),
        (lambda: DisturbanceSpec(pushes=Disturbance()), "disturbances.pushes must be a tuple"),
        (lambda: DisturbanceSpec(pushes=(Disturbance(), "x")), r"disturbances.pushes\[1\] must be a Disturbance"),
        (lambda: ActuatorSpec(control_delay=True), "actuators.control_delay"),
        (lambda: ActuatorSpec(motor_time_constant=-1.0), "actuators.motor_time_constant"),
        (lambda: SensingSpec(message_drop_prob=True), "sensing.message_drop_prob"),
        (lambda: SensingSpec(position_noise=False), "sensing.position_noise"),
        (lambda: Disturbance(start=True), "Disturbance.start"),
        (lambda: Disturbance(torque=True), "Disturbance.torque"),
        (lambda: Disturbance(duration=True), "Disturbance.duration"),
        (lambda: Disturbance(force=(True, 0.0)), "Disturbance.force"),
        (lambda: make_config("paper", disturbances=DisturbanceSpec((Disturbance(robots=(7,)),))), "index 7"),
        (lambda: make_config("paper", slip=0.3), "slip must be a SlipSpec"),
    ],
)
def test_every_spec_rejects_bad_values_with_a_message_naming_them(make, match):
    with pytest.raises(ValueError, match=match):
        make()


@pytest.mark.parametrize(
    "name,value",
    [("dt", True), ("horizon", True), ("max_position_error", True), ("init_position_noise", True),
     ("initial_heading", False), ("torque_limit", True), ("n_robots", True), ("frame_skip", True)],
)  # fmt: skip
def test_bools_are_not_numbers(name, value):
    with pytest.raises(ValueError, match=name):
        EnvConfig(**{name: value})


def test_bools_are_not_reward_weights():
    with pytest.raises(ValueError, match="reward.position"):
        RewardWeights(position=True)


# --- deprecated forms and spellings ---------------------------------------------------------------
_PUSHES = (Disturbance(kind="step", start=0.05, force=(40.0, 300.0), robots=(1,)),)


def _same_run(a: EnvConfig, b: EnvConfig) -> None:
    ea, ra = _run(a, 40, 0.3)
    eb, rb = _run(b, 40, 0.3)
    for x, y in zip(ra, rb, strict=True):
        np.testing.assert_array_equal(x.obs, y.obs)
        np.testing.assert_array_equal(x.lagrange, y.lagrange)
    np.testing.assert_array_equal(ea.lateral_velocity, eb.lateral_velocity)


def test_friction_coefficient_is_converted_into_slip():
    with pytest.warns(DeprecationWarning, match="friction_coefficient"):
        old = make_config("paper", friction_coefficient=0.05, disturbances=DisturbanceSpec(_PUSHES))
    new = make_config("paper", slip=SlipSpec(friction_coefficient=0.05), disturbances=DisturbanceSpec(_PUSHES))
    assert old == new and old.slip.enabled and old.friction_coefficient == 0.05
    _same_run(old, new)
    with pytest.warns(DeprecationWarning):
        assert EnvConfig(friction_coefficient=0.2).slip == SlipSpec(0.2)
    # overriding a preset through either field replaces its slip
    with pytest.warns(DeprecationWarning):
        assert not make_config("slippery", friction_coefficient=None).slip.enabled
    off = make_config("slippery", slip=SlipSpec())
    assert off.friction_coefficient is None and Engine(off, 1).options[-1].__class__.__name__ == "DisturbanceOption"
    with pytest.raises(ValueError, match="disagree"):
        EnvConfig(slip=SlipSpec(0.3), friction_coefficient=0.5)


def test_a_bare_tuple_of_pushes_is_converted_into_a_spec():
    with pytest.warns(DeprecationWarning, match="DisturbanceSpec"):
        old = make_config("paper", disturbances=_PUSHES)
    new = make_config("paper", disturbances=DisturbanceSpec(pushes=_PUSHES))
    assert old == new and isinstance(old.disturbances, DisturbanceSpec)
    assert list(old.disturbances) == list(_PUSHES) and len(old.disturbances) == 1 and old.disturbances[0] == _PUSHES[0]
    assert not make_config("paper").disturbances  # no pushes: falsy, like the empty tuple
    _same_run(old, new)


def test_normalized_action_mode_is_an_alias_of_normalised():
    with pytest.warns(DeprecationWarning, match='"normalised"'):
        old = make_config("paper", action_mode="normalized")
    new = make_config("paper", action_mode="normalised")
    assert old == new == make_config("paper")
    assert EnvConfig(action_mode="normalized") == EnvConfig(action_mode=NORMALISED) == EnvConfig()
    assert is_normalised(new.action_mode) and is_normalised("normalized") and not is_normalised("physical")
    assert new.action_mode == old.action_mode == "normalised"  # either spelling is stored the new way
    assert type(new.action_mode) is str  # pickles as a plain string (files written now load everywhere)
    np.testing.assert_array_equal(Engine(old, 1).action_scale, Engine(new, 1).action_scale)
    _same_run(old, new)
    with pytest.raises(ValueError, match="action_mode must be one of"):
        EnvConfig(action_mode="normalise")


def test_old_spellings_of_names_warn_and_are_the_same_objects():
    import importlib

    import sync_formation_env
    import sync_formation_env.randomisation as randomisation

    with pytest.warns(DeprecationWarning, match="DomainRandomisation"):
        assert sync_formation_env.DomainRandomization is DomainRandomisation
    with pytest.warns(DeprecationWarning, match="RANDOMISED_FIELDS"):
        assert randomisation.RANDOMIZED_FIELDS is randomisation.RANDOMISED_FIELDS
    with pytest.warns(DeprecationWarning, match="module sync_formation_env.randomization is deprecated"):
        old_module = importlib.reload(importlib.import_module("sync_formation_env.randomization"))
    with pytest.warns(DeprecationWarning, match="randomisation.DomainRandomisation"):
        assert old_module.DomainRandomization is DomainRandomisation
    with pytest.warns(DeprecationWarning, match="randomisation.sample_scales"):
        assert old_module.sample_scales is randomisation.sample_scales
    with pytest.raises(AttributeError, match="no attribute 'Nope'"):
        randomisation.Nope  # noqa: B018
    with pytest.raises(AttributeError, match="no attribute 'Nope'"):
        old_module.Nope  # noqa: B018


def test_the_randomization_setting_is_an_alias_of_randomisation():
    spec = DomainRandomisation(mass=(0.8, 1.2))
    new = make_config("paper", randomisation=spec)
    with pytest.warns(DeprecationWarning, match="use randomisation"):
        old = make_config("paper", randomization=spec)
    with pytest.warns(DeprecationWarning, match="use randomisation"):
        direct = EnvConfig(randomization=spec)
    assert old == new and direct.randomisation == spec and old.randomization is old.randomisation
    with pytest.raises(ValueError, match="give only randomisation"):
        EnvConfig(randomization=spec, randomisation=spec)
    with pytest.raises(ValueError, match="give only randomisation"):
        make_config("paper", randomization=spec, randomisation=spec)
    _same_run(old, new)
    e_old, e_new = Engine(old, 2), Engine(new, 2)
    for e in (e_old, e_new):
        e.reset([np.random.default_rng(3), np.random.default_rng(4)])
    np.testing.assert_array_equal(e_old.param_factors["mass"], e_new.param_factors["mass"])
    assert np.ptp(e_new.param_factors["mass"]) > 0


def test_the_batched_env_reports_the_lateral_channel_like_the_parallel_env():
    env = BatchedEnv(2, "paper", slip=SlipSpec(0.05), disturbances=DisturbanceSpec(_PUSHES))
    env.reset(seed=0)
    for _ in range(30):
        *_, info = env.step(np.zeros((2, 4, 2)))
    assert info["slipping"].shape == (2, 4) and info["lateral_velocity"].shape == (2, 4)
    assert np.any(info["lateral_velocity"] != 0)


# --- observation columns ---------------------------------------------------------------------------
def test_observation_slices_come_from_the_column_names():
    assert OBS_SLICES["sync"] == slice(OBS_INDEX["sync_x"], OBS_INDEX["sync_prev_dot_y"] + 1)
    assert [OBS_NAMES[i] for i in range(29)[OBS_SLICES["e"]]] == ["e_fwd", "e_lat"]
    with pytest.raises(ValueError, match="unknown observation column"):
        obs_slice("e_fwd", "nope")
    with pytest.raises(ValueError, match="comes before"):
        obs_slice("e_lat", "e_fwd")
