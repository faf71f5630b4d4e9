"""Learning curves over seeds (agents.curves): the t interval, the common steps, the time to skyhook's level."""

import json

import numpy as np
import pytest
from scipy import stats

from agents import curves
from agents.checkpoints import append_eval_row


def _run(folder, steps, a_w, wall=None, sky=0.03):
    folder.mkdir(parents=True)
    for i, (s, a) in enumerate(zip(steps, a_w)):
        row = {"mean_return": -a * 1e4, "a_w": a}
        if wall is not None:
            row["wall_s"] = wall[i]
        append_eval_row(folder / "eval_log.csv", s, row)
    (folder / "validation_baselines.json").write_text(json.dumps(
        {"passive": {"a_w": 0.06, "mean_return": -1}, "skyhook": {"a_w": sky, "mean_return": -1}}))
    return folder


def test_mean_ci_is_the_student_t_interval():
    v = np.array([0.031, 0.027, 0.029, 0.034])
    m, lo, hi = curves.mean_ci(v)
    ref = stats.t.interval(0.95, len(v) - 1, loc=v.mean(), scale=stats.sem(v))
    assert m == pytest.approx(v.mean()) and (lo, hi) == pytest.approx(ref, rel=1e-12)
    assert curves.mean_ci([0.02]) == (0.02, 0.02, 0.02)


def test_curve_time_to_skyhook_and_table(tmp_path):
    a = curves.load_run(_run(tmp_path / "a", [10, 20, 30], [0.04, 0.029, 0.031], wall=[5.0, 9.0, 14.0]))
    b = curves.load_run(_run(tmp_path / "b", [10, 20, 30, 40], [0.05, 0.035, 0.032, 0.03], wall=[4, 8, 12, 16]))
    c = curves.curve([a, b])
    assert c["timesteps"].tolist() == [10, 20, 30]          # the steps both runs have
    assert c["mean"][1] == pytest.approx(0.032) and c["low"][1] < 0.032 < c["high"][1]
    assert curves.time_to_level(a, 0.03) == (20, 9.0)        # first evaluation at or below skyhook
    assert curves.time_to_level(b, 0.03) == (40, 16.0)
    assert curves.time_to_level(b, 0.029) is None
    table = curves.summary_table({"x": [a, b]})
    assert "20 (9 s); 40 (16 s)" in table and "| x | 2 |" in table
    # final a_w vs skyhook: a 0.031 -> -3.3 %, b 0.030 -> 0 %
    assert "-1.7 %" in table
    assert "| — | — |" in table                               # no evaluation.json: no test columns
    # issue 32's target, 90 % of skyhook's gain over passive (0.06 -> 0.03): a_w <= 0.033
    assert curves.target_level(a.refs) == pytest.approx(0.033)
    assert "| 20 (9 s); 30 (12 s) |" in table
    assert curves.share_of_skyhook(a, 0.031) == pytest.approx(29 / 30)
    assert "| 98 % [" in table
    test = {"skyhook": [{"seed": 1000, "a_w": 0.02}, {"seed": 1001, "a_w": 0.04}],
            "ppo (trained)": [{"seed": 1001, "a_w": 0.03}, {"seed": 1000, "a_w": 0.021}]}
    (tmp_path / "a" / "evaluation.json").write_text(json.dumps(test))
    assert curves.test_vs(curves.load_run(tmp_path / "a")) == pytest.approx((25.0 - 5.0) / 2)   # paired by seed
    assert curves.test_vs(curves.load_run(tmp_path / "a"), model="best") is None          # no best-model row
    curves.plot({"x": [a, b]}, tmp_path / "c.png")
    assert (tmp_path / "c.png").stat().st_size > 0


def test_old_logs_without_wall_time_and_appended_rows_keep_their_columns(tmp_path):
    """A log begun without ``wall_s`` keeps its columns when a newer version appends (a resumed run)."""
    f = _run(tmp_path / "old", [10], [0.04])
    append_eval_row(f / "eval_log.csv", 20, {"mean_return": -1.0, "a_w": 0.03, "wall_s": 3.0})
    r = curves.load_run(f)
    assert r.a_w.tolist() == [0.04, 0.03] and np.isnan(r.wall_s).all()
    assert "20 |" in curves.summary_table({"old": [r]})      # reached skyhook (0.03) at step 20, no wall time
    with pytest.raises(ValueError, match="eval_log.csv"):
        curves.load_run(tmp_path)
