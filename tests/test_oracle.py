"""The open-loop oracle of evaluation.oracle: its premise (robots independent) and its result (never worse)."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("scipy", reason="the oracle needs scipy (the 'ray' extra)")

from evaluation.oracle import _rollout, main, oracle_episode  # noqa: E402
from sync_formation_env.tasks import make_task  # noqa: E402


@pytest.mark.parametrize("task_id", ["mismatch-torque-5ms-v0", "slippery-torque-5ms-v0"])
def test_a_robots_errors_do_not_depend_on_the_other_robots_torques(task_id):
    """The premise that lets one finite-difference perturbation serve every robot."""
    cfg, seed = make_task(task_id).episodes("validation", reference=True)[0]
    rng = np.random.default_rng(0)
    a = rng.uniform(-1, 1, (1, 60, cfg.n_robots, 2))
    b = a.copy()
    b[:, :, 1:] = rng.uniform(-1, 1, b[:, :, 1:].shape)  # every robot but robot 0 gets other torques
    ea, eb = _rollout(cfg, seed, np.concatenate([a, b]))
    np.testing.assert_array_equal(ea[:, 0], eb[:, 0])
    assert not np.array_equal(ea[:, 1], eb[:, 1])


def test_the_oracle_starts_from_the_law_and_never_ends_worse():
    cfg, seed = make_task("paper-torque-5ms-v0").episodes("validation", reference=True)[0]
    r = oracle_episode(cfg, seed, "uncoupled", horizon_s=0.2, piece_s=0.05, max_iter=3)
    assert 0 < r["oracle_rms"] <= r["law_rms"] * (1 + 1e-9) and r["ratio"] <= 1 + 1e-9
    assert r["oracle_rms_horizon"] <= r["law_rms_horizon"] * (1 + 1e-9)
    assert 0 < r["law_sq_share_in_horizon"] <= 1


def test_bad_settings_are_refused():
    task = make_task("paper-vel-50ms-v0")
    cfg, seed = task.episodes("validation")[0]
    with pytest.raises(ValueError, match="normalised torque actions"):
        oracle_episode(cfg, seed, "uncoupled")
    ref, seed = task.episodes("validation", reference=True)[0]
    with pytest.raises(ValueError, match="multiple of dt"):
        oracle_episode(ref, seed, "uncoupled", piece_s=0.0072)


@pytest.mark.parametrize(("argv", "msg"), [(["--episodes", "0"], "--episodes must be >= 1"),
                                           (["--law", "nope"], "nope"), (["--task", "nope-v0"], "nope-v0")])  # fmt: skip
def test_cli_errors_are_one_line(argv, msg, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2 and msg in capsys.readouterr().err
