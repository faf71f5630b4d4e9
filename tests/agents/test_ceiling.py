"""The clairvoyant ceiling (agents.ceiling): its candidates ride exactly the real env's future, its preview limit
hides the track beyond it, skyhook is always among its plans, and it loads by name."""

import math

import gymnasium as gym
import numpy as np
import pytest

import ttb_env  # noqa: F401
from agents.baselines import Skyhook
from agents.ceiling import CeilingConfig, CeilingPlanner
from agents.evaluation import load_policy
from ttb_env.rollout import rollout

ID = "ttb_env/Viaduct-v1"
OPTS = dict(speed=88.0, irregularity="german-low", irregularity_seed=3)


@pytest.fixture(scope="module")
def env():
    return gym.make(ID)


def _start(planner, steps=30):
    """The planner's env ``steps`` steps into the episode under skyhook: (state, obs, skyhook's estimator)."""
    env = planner.env
    obs, _ = env.reset(seed=0, options=OPTS)
    sky, st = Skyhook.from_env(env), np.zeros((env.Nv, 4))
    for _ in range(steps):
        a, st = sky.predict(obs, state=st, episode_start=False)
        obs, *_ = env.step(a)
    return env.get_state(records=False), obs, st


def _execute(planner, obs, st, plan, n):
    env, b = planner.env, planner.steps["block"]
    for k in range(n):
        a, st = planner.sky.predict(obs, state=st, episode_start=False)
        obs, _, _, _, info = env.step(np.clip(a + plan[k // b], -1, 1).astype(np.float32))
    return info


@pytest.mark.parametrize("preview", [math.inf, 1e4])
def test_the_predicted_cost_is_what_the_real_env_then_rides(env, preview):
    """With the whole track known (or more of it than the horizon reaches), a sequence's predicted cost is the
    real env's a_w after it ran that sequence, bit for bit: the candidates are the real continuation."""
    cfg = CeilingConfig(horizon=0.3, tail=0.0, block=0.1, replan=0.3, n_samples=3, n_iters=1, n_elite=1,
                        preview=preview)
    planner = CeilingPlanner(env, cfg)
    state, obs, st = _start(planner)
    offs = np.random.default_rng(0).normal(0.0, 0.3, (3, planner.n_blocks, planner.n_act))
    offs[1] = 0.0  # skyhook
    cost = planner._rollouts(state, obs, st, offs, planner._track(state, 0, OPTS, 1))
    for k in range(3):
        env.unwrapped.set_state(state)
        assert _execute(planner, obs, st, offs[k], planner.steps["horizon"])["a_w"] == cost[k]
    assert len(set(cost)) == 3


def test_without_preview_the_planner_rides_another_future(env):
    cfg = CeilingConfig(horizon=0.3, tail=0.0, block=0.1, replan=0.3, n_samples=2, n_iters=1, n_elite=1, preview=0.0)
    planner = CeilingPlanner(env, cfg)
    state, obs, st = _start(planner)
    offs = np.zeros((2, planner.n_blocks, planner.n_act))
    cost = planner._rollouts(state, obs, st, offs, planner._track(state, 0, OPTS, 1))
    env.unwrapped.set_state(state)
    real = _execute(planner, obs, st, offs[0], planner.steps["horizon"])["a_w"]
    assert real != cost[0] and abs(real / cost[0] - 1) < 0.5  # (another track of the same spectrum)
    assert np.array_equal(planner.vec.core.E.irrC[0], env.unwrapped._core.E.irrC[0])  # (the truth restored)


def test_zero_spread_is_skyhook_bit_for_bit(env):
    """With every sample at the mean (no spread) and that mean zero, the planner rides skyhook's episode."""
    cfg = CeilingConfig(horizon=0.2, tail=0.1, block=0.1, replan=0.2, n_samples=2, n_iters=1, n_elite=1, sigma=1e-300,
                        sigma_min=0.0)
    planner = CeilingPlanner(env, cfg)
    ep = planner.episode(0, OPTS)
    ref = rollout(env, Skyhook.from_env(env), 0, OPTS)
    assert ep.info["a_w"] == ref.info["a_w"] and ep.ret == ref.ret and ep.steps == ref.steps
    assert planner.last_cost["env_steps"] == ref.steps
    assert planner.last_cost["planner_steps"] == pytest.approx(2 * 30 * math.ceil(ref.steps / 20), rel=0.05)


def test_by_name_and_bad_settings(env):
    pol = load_policy("ceiling-nopreview", env)
    assert pol.config.preview == 0.0 and math.isinf(load_policy("ceiling", env).config.preview)
    with pytest.raises(ValueError, match="n_elite"):
        CeilingConfig(n_samples=4, n_elite=5)
    with pytest.raises(ValueError, match="block = 0.015 is invalid"):
        CeilingPlanner(env, CeilingConfig(block=0.015))


def test_damping_only_plans_leave_the_stiffness_to_skyhook(env):
    cfg = CeilingConfig(horizon=0.2, tail=0.0, block=0.1, replan=0.2, n_samples=4, n_iters=2, n_elite=2,
                        commands="damping")
    planner = CeilingPlanner(env, cfg)
    state, obs, st = _start(planner)
    tried, rollouts = [], planner._rollouts
    planner._rollouts = lambda s, o, k, offs, t: (tried.append(offs.copy()), rollouts(s, o, k, offs, t))[1]
    plan, _ = planner.plan(state, obs, st, np.full((planner.n_blocks, planner.n_act), 0.1))
    half = planner.n_act // 2
    tried = np.concatenate(tried)
    assert np.all(tried[..., :half] == 0.0) and np.all(plan[:, :half] == 0.0)
    assert len(np.unique(tried[..., half:].reshape(len(tried), -1), axis=0)) > 4  # (the damping explored)
    with pytest.raises(ValueError, match="commands = 'springs' is invalid"):
        CeilingConfig(commands="springs")


def test_stored_ceiling_and_the_gap_closed_estimate_of_a_table(tmp_path):
    """agents.ceiling.store_benchmark / stored_ceiling: skyhook's and the ceiling's a_w per scenario from a
    benchmark run, the paired ratio's mean; agents.evaluation.stored_ceiling_lines: a trained agent's gap closed
    estimated as its improvement over skyhook divided by the stored ceiling's."""
    import json

    from agents.ceiling import STORED, store_benchmark, stored_ceiling
    from agents.evaluation import stored_ceiling_lines

    sky = {"a": 0.03, "b": 0.05, "c": 0.04}
    cei = {"a": 0.028, "b": 0.045, "c": 0.039}
    eps = ([{"policy": "skyhook", "scenario": k, "a_w": v} for k, v in sky.items()]
           + [{"policy": "ceiling", "scenario": k, "a_w": v} for k, v in cei.items()]
           + [{"policy": "passive", "scenario": k, "a_w": 2 * v} for k, v in sky.items()])
    (tmp_path / "episodes.json").write_text(json.dumps({"suite": "x", "episodes": eps}))
    st = stored_ceiling(store_benchmark(tmp_path, tmp_path / "stored.json"))
    want = np.mean([100 * (1 - cei[k] / sky[k]) for k in sky])
    m, lo, hi = st["below_skyhook_pct"]
    assert m == pytest.approx(want, rel=1e-12) and lo <= m <= hi and len(st["episodes"]) == 3
    with pytest.raises(ValueError, match="no skyhook and ceiling rows"):
        (tmp_path / "p").mkdir()
        (tmp_path / "p" / "episodes.json").write_text(json.dumps({"suite": "x", "episodes": eps[6:]}))
        store_benchmark(tmp_path / "p", tmp_path / "p.json")
    # a table: an agent 0.5 x the ceiling's improvement below skyhook on every episode closes half the gap
    res = {"skyhook": [{"seed": s, "a_w": 0.03 + 0.001 * s} for s in range(5)]}
    res["agent"] = [{"seed": e["seed"], "a_w": e["a_w"] * (1 - 0.005 * m)} for e in res["skyhook"]]
    table = "| policy | a_w [m/s²] | a_w vs skyhook [95 % CI] | Wz |\n|---|---|---|---|"
    lines = stored_ceiling_lines(table, res, ["agent"], st)
    assert lines[0].startswith("| ceiling (stored: `x`, 3 other episodes")
    cells = [c.strip() for c in lines[0].strip().strip("|").split("|")]
    assert len(cells) == 4 and cells[1] == cells[3] == "—" and cells[2] == f"+{m:.1f} % [{lo:.1f}, {hi:.1f}]"
    assert "agent: +0.50 [+0.50, +0.50]" in lines[-1]
    # the repository's stored result (standard-v2): the ceiling below skyhook on every scenario's mean
    repo = stored_ceiling(STORED)
    assert repo["suite"] == "standard-v2" and len(repo["episodes"]) == 17 and repo["below_skyhook_pct"][1] > 0


def test_the_planner_does_not_read_the_observed_preview():
    """The ceiling acts on the env's state: on the v2 and v3 ids (50 m and 100 m of the survey observed, the same
    rides) its candidate costs are the same bit for bit, so that standard-v2's stored ceiling stands for
    standard-v3's (``Suite.same_rides``)."""
    cfg = CeilingConfig(horizon=0.2, tail=0.1, block=0.1, replan=0.2, n_samples=3, n_iters=1, n_elite=1)
    costs = []
    for version in ("v2", "v3"):
        planner = CeilingPlanner(gym.make(f"ttb_env/Viaduct-{version}"), cfg)
        state, obs, st = _start(planner)
        offs = np.random.default_rng(0).normal(0.0, 0.3, (3, planner.n_blocks, planner.n_act))
        costs.append(planner._rollouts(state, obs, st, offs, planner._track(state, 0, OPTS, 1)))
    assert np.array_equal(costs[0], costs[1]) and len(set(costs[0])) == 3
