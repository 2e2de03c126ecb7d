"""The info contract: numbers and numeric arrays only, the same keys at reset and at every step, for every
agent, every preset, in the PettingZoo environment and in ``BatchedEnv`` (tensor-based MARL libraries build
their info specification from the reset info and stack every entry into a tensor)."""

import inspect

import numpy as np
import pytest

import sync_formation_env
from sync_formation_env import INFO_KEYS, TERMINATION_REASONS, make_config, parallel_env, scenario_names
from sync_formation_env.info import PER_ENV_KEYS
from sync_formation_env.vector import BatchedEnv


def _numeric(v) -> bool:
    if isinstance(v, (bool, int, float, np.bool_, np.integer, np.floating)):
        return True
    return isinstance(v, np.ndarray) and v.dtype.kind in "biuf"


def _check_agent_infos(infos, agents):
    assert list(infos) == list(agents)
    for a, info in infos.items():
        assert set(info) == set(INFO_KEYS), (a, set(info) ^ set(INFO_KEYS))
        for k, v in info.items():
            assert _numeric(v), (a, k, type(v))
            assert np.shape(v) == INFO_KEYS[k][0], (a, k, np.shape(v))
            assert np.all(np.isfinite(v)), (a, k, v)


@pytest.mark.parametrize("scenario", scenario_names())
def test_pettingzoo_infos_are_numeric_with_the_same_keys_at_reset_and_every_step(scenario):
    env = parallel_env(scenario=scenario, horizon=0.05, max_position_error=0.02)  # ends early: a termination too
    _, infos = env.reset(seed=0)
    _check_agent_infos(infos, env.possible_agents)
    rng = np.random.default_rng(0)
    codes = set()
    while env.agents:
        _, _, _, _, infos = env.step({a: rng.uniform(-1, 1, 2) for a in env.agents})
        _check_agent_infos(infos, env.possible_agents)
        codes |= {info["termination_reason"] for info in infos.values()}
    assert codes <= set(range(len(TERMINATION_REASONS)))


@pytest.mark.parametrize("scenario", scenario_names())
def test_batched_infos_have_the_same_keys_batched(scenario):
    env = BatchedEnv(2, scenario, horizon=0.02)
    _, infos = env.reset(seed=0)
    n = env.n_robots
    for when in range(6):  # the horizon is 4 steps: an auto-reset happens on the way
        per_step = {k: v for k, v in infos.items() if k not in ("reset_mask", "final_observation", "episode")}
        assert set(per_step) == set(INFO_KEYS), when
        for k, v in per_step.items():
            lead = (2,) if k in PER_ENV_KEYS else (2, n)
            assert isinstance(v, np.ndarray) and v.dtype.kind in "biuf" and v.shape == lead + INFO_KEYS[k][0], k
        _, _, _, _, infos = env.step(np.zeros((2, n, 2)))


def test_pettingzoo_info_rows_equal_the_batched_entries():
    cfg = make_config("mismatch")
    env, batched = parallel_env(scenario=cfg), BatchedEnv(1, cfg)
    _, infos = env.reset(seed=3)
    _, b_infos = batched.reset(seed=3)
    for _ in range(3):
        for i, a in enumerate(env.possible_agents):
            for k in INFO_KEYS:
                expected = b_infos[k][0] if k in PER_ENV_KEYS else b_infos[k][0, i]
                np.testing.assert_array_equal(infos[a][k], expected, err_msg=k)
        _, _, _, _, infos = env.step({a: np.full(2, 0.3) for a in env.agents})
        _, _, _, _, b_infos = batched.step(np.full((1, 4, 2), 0.3))


def test_termination_reasons_are_exported_at_package_level():
    assert sync_formation_env.TERMINATION_REASONS == (
        "",
        "position_error_bound",
        "non_finite_state",
        "observation_overflow",
    )
    assert "TERMINATION_REASONS" in sync_formation_env.__all__ and "INFO_KEYS" in sync_formation_env.__all__


def test_parallel_env_is_a_documented_function_with_its_own_signature():
    assert (
        parallel_env.__name__ == "parallel_env" and parallel_env.__doc__ and ":param scenario:" in parallel_env.__doc__
    )
    params = list(inspect.signature(parallel_env).parameters)
    assert params[:3] == ["scenario", "render_mode", "render_size"] and "self" not in params


def test_unknown_keyword_lists_the_environments_own_arguments_too():
    with pytest.raises(ValueError, match="unknown setting") as exc:
        parallel_env(render_mod="rgb_array")
    allowed = str(exc.value).split("allowed:")[1]
    for name in ("scenario", "render_mode", "render_size", "torque_limit"):
        assert name in allowed
    assert "did you mean 'render_mode'" in str(exc.value)
    with pytest.raises(ValueError, match="render_env"):
        BatchedEnv(2, render_envs=1)


def test_overriding_n_robots_of_a_preset_with_uneven_angles_is_an_error_not_a_silent_respacing():
    with pytest.raises(ValueError, match="pass formation=FormationSpec"):
        make_config("asymmetric", n_robots=3)
    assert make_config("paper", n_robots=6).n_robots == 6  # even spacing stays even spacing
    spec = make_config("asymmetric").formation
    import dataclasses

    cfg = make_config("asymmetric", n_robots=3, formation=dataclasses.replace(spec, phi=(0.3, 2.0, 4.0)))
    assert cfg.formation.phi == (0.3, 2.0, 4.0)


def test_render_warns_when_nothing_can_be_drawn(monkeypatch):
    with pytest.warns(UserWarning, match="without a render mode"):
        assert parallel_env().render() is None
    pytest.importorskip("matplotlib")
    import matplotlib

    matplotlib.use("Agg")  # what matplotlib falls back to without a display
    env = parallel_env(render_mode="human", horizon=0.05)
    with pytest.warns(UserWarning, match="cannot open a window"):
        env.reset(seed=0)
    env.close()


@pytest.mark.parametrize("scenario", ["paper", "mismatch", "disturbed"])
def test_the_agent_info_builder_gives_what_agent_infos_gives(scenario):
    """The PettingZoo environment's one-buffer info dicts (``info.AgentInfoBuilder``) equal the general
    ``agent_infos(batched_infos(...))``: keys in order, types, dtypes, flags, values bit for bit; every array a
    writable view of a buffer of its own step."""
    from sync_formation_env.info import AgentInfoBuilder, agent_infos, batched_infos

    assert list(AgentInfoBuilder.COLUMNS) == [k for k, v in INFO_KEYS.items() if v[0] and k not in PER_ENV_KEYS]
    for k, (a, b) in AgentInfoBuilder.COLUMNS.items():
        assert b - a == np.prod(INFO_KEYS[k][0]), k
    env = parallel_env(scenario=scenario, horizon=0.1)
    infos, previous = env.reset(seed=1)[1], None
    rng = np.random.default_rng(1)
    while True:
        e = env.engine
        batched = batched_infos(e, e.last, e.robot_state, env._robot_params, env._param_factors, events=env._events)
        expected = agent_infos(batched, env.possible_agents, {a: i for i, a in enumerate(env.possible_agents)})
        assert list(infos) == list(expected)
        for a in expected:
            assert type(infos[a]) is dict and list(infos[a]) == list(expected[a]), a
            for k, want in expected[a].items():
                got = infos[a][k]
                assert type(got) is type(want), (a, k)
                if isinstance(want, np.ndarray):
                    assert (got.dtype, got.shape, got.flags.writeable, got.flags.c_contiguous) == (
                        want.dtype, want.shape, True, want.flags.c_contiguous), (a, k)  # fmt: skip
                    assert got.tobytes() == want.tobytes(), (a, k)
                    if previous is not None:
                        assert not np.shares_memory(got, previous[a][k]), (a, k)
                else:
                    assert got == want, (a, k)
        if not env.agents:
            break
        previous = infos
        infos = env.step({a: rng.uniform(-1, 1, 2) for a in env.agents})[4]
