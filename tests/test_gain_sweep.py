"""The gain sweep: resumable JSON lines on validation episodes, ranking under the synchronisation constraint."""

import json

import pytest

from evaluation import gain_sweep as gs

TASK = "paper-torque-5ms-v0"
LAW = "uncoupled-heading_velocity-default"


def _line(task, gains, e, eps, terminated=0.0):
    return {"task": task, "law": LAW, "gains": gains, "rms_position_error": e, "rms_sync_error": eps,
            "final_position_error": 0.0, "terminated": terminated}  # fmt: skip


def test_ranking_keeps_gains_no_worse_in_sync_error_on_every_task():
    tasks = ["a", "b"]
    lines = [_line("a", None, 0.10, 0.04), _line("b", None, 0.20, 0.04),
             _line("a", [1, 2, 3, 4], 0.08, 0.04), _line("b", [1, 2, 3, 4], 0.18, 0.03),  # better on both
             _line("a", [5, 6, 7, 8], 0.05, 0.05), _line("b", [5, 6, 7, 8], 0.10, 0.01),  # higher eps on a
             _line("a", [9, 9, 9, 9], 0.09, 0.01), _line("b", [9, 9, 9, 9], 0.19, 0.01, terminated=0.5),  # ends early
             _line("a", [2, 2, 2, 2], 0.07, 0.01)]  # missing on b  # fmt: skip
    ranked = gs.rank_gains(lines, tasks, LAW)
    assert [r["gains"] for r in ranked] == [[1, 2, 3, 4]]
    assert ranked[0]["ratio"] == pytest.approx((0.8 + 0.9) / 2)
    with pytest.raises(ValueError, match="no result on"):
        gs.rank_gains(lines, ["a", "c"], LAW)


def test_sweep_writes_one_line_per_law_and_resumes(tmp_path):
    out = tmp_path / "sweep.jsonl"
    grid = {"lam": [10.0], "k_r": [160.0], "k_p": [25.0, 50.0], "k_v": [10.0]}
    lines = gs.sweep_gains([TASK], grid, out, progress=False)
    assert len(lines) == 3 and [d["gains"] for d in lines] == [
        None,
        [10.0, 160.0, 25.0, 10.0],
        [10.0, 160.0, 50.0, 10.0],
    ]
    # the grid point equal to the default preset's tracking gains reproduces the named law exactly
    assert lines[1]["rms_position_error"] == pytest.approx(lines[0]["rms_position_error"], rel=1e-12)
    assert lines[2]["rms_position_error"] != lines[0]["rms_position_error"]
    assert out.read_text().count("\n") == 3
    again = gs.sweep_gains([TASK], grid, out, progress=False)  # resumed: nothing is run again
    assert again == [json.loads(x) for x in out.read_text().splitlines()] and len(again) == 3


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"kind": "both"}, "kind must be"),
        ({"realisation": "nope"}, "unknown realisation"),
        ({"preset": "nope"}, "unknown gain preset"),
    ],  # fmt: skip
)
def test_bad_settings_are_refused_before_any_work(tmp_path, kwargs, match):
    grid = {"lam": [1.0], "k_r": [1.0], "k_p": [1.0], "k_v": [1.0]}
    with pytest.raises(ValueError, match=match):
        gs.sweep_gains([TASK], grid, tmp_path / "x.jsonl", progress=False, **kwargs)
    with pytest.raises(ValueError, match="non-empty list of numbers > 0"):
        gs.sweep_gains([TASK], {**grid, "lam": [0.0]}, tmp_path / "x.jsonl", progress=False)
    with pytest.raises(ValueError, match="exactly the keys"):
        gs.sweep_gains([TASK], {"lam": [1.0]}, tmp_path / "x.jsonl", progress=False)
    with pytest.raises(ValueError, match="procedural"):
        gs.sweep_gains(["procedural-vel-50ms-v0"], grid, tmp_path / "x.jsonl", progress=False)
    assert not (tmp_path / "x.jsonl").exists()


def test_cli_names_an_unknown_task(capsys):
    with pytest.raises(SystemExit) as exc:
        gs.main(["--tasks", "nope-v0"])
    assert exc.value.code == 2 and "unknown task" in capsys.readouterr().err
