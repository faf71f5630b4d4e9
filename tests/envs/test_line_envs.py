"""The environments over a line (ttb_env/Line-v0, ttb_env/Viaduct-v0 and the ``line`` key): the env's physics
against the exact solver, the line observation, episodes, determinism."""

import numpy as np
import pytest

import ttb_env  # noqa: F401
from ttb_env.envs import ENV_CONFIGS
from ttb_env.envs.ttb import TrainTrackBridgeEnv
from ttb_env.line import Line, Track, typical_span
from ttb_env.solver.line import simulate_line

FAST = {"mr": 15, "irregularity_components": 200}


def _short_line():
    """330 m: a 15 m span, then three 24 m spans (1 m joints), between plain track."""
    return Line((Track(80.0), typical_span(15.0), Track(40.0), *(typical_span(24.0, gap=1.0),) * 3, Track(120.0)))


def _env(**kw):
    return TrainTrackBridgeEnv(**dict(ENV_CONFIGS["ttb_env/Line-v0"], line=_short_line(), **FAST, **kw))


def _episode(env, seed, actions):
    obs, info = env.reset(seed=seed)
    out = [np.append(obs, [0.0, info["a_w"]])]
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        out.append(np.append(obs, [r, info["a_w"]]))
        if term or trunc:
            break
    return np.array(out), info


@pytest.mark.parametrize("env_id", ["ttb_env/Line-v0", "ttb_env/Line-v1"])
def test_passive_env_equals_the_exact_line_solver(env_id):
    """A passive episode of the env over the whole line (spans entering and leaving the model) against the exact
    solver's passage of the same scenario and track (``simulate_line``: ``LineSolver``, analytic shapes): the car
    bodies' accelerations at every solver step (the env's records) to the round-off of the shape tables."""
    env = TrainTrackBridgeEnv(**dict(ENV_CONFIGS[env_id], line=_short_line(), **FAST))
    env.reset(seed=3)
    done = False
    while not done:
        _, _, done, _, info = env.step(np.zeros(env.action_space.shape))
    assert info["bump_stop_force_peak"] == 0.0 and info["bridge_disp_peak"] > 1e-4  # (the spans are loaded)
    s = env.solver
    res = simulate_line(env.scenario, env.profile, duration=int(s.step_index[0]) * s.dt, model=env.track_model,
                        irregularity_ramp=env.config["irregularity_ramp"], switch_every=env.n_sub)
    ref = res.va[:, :, env.task.body_z]
    _, got = env.recorded_body_acceleration()
    assert got.shape == ref.shape and res.switches == s.switches[0] >= 6
    assert np.abs(got - ref).max() <= 1e-8 * np.abs(ref).max()


def test_line_observation_is_the_geometry_ahead_of_the_first_axle():
    env = _env()
    lay = env.task.observation_layout
    assert lay.line.size == 4 and lay.n_obs == env.observation_space.shape[0]
    obs, _ = env.reset(seed=1)
    spans = env.task.line.bridges
    x = env.task.x0  # first axle at the start
    d0, d1, on, lb = obs[lay.line] * np.array([lay.line_scale, lay.line_scale, 1.0, lay.line_scale])
    assert d0 == pytest.approx(spans[0].x_start - x, abs=1e-3) and d1 == pytest.approx(spans[0].x_end - x, abs=1e-3)
    assert on == 0.0 and lb == pytest.approx(spans[0].segment.lb, abs=1e-4)
    zero = np.zeros(env.action_space.shape)
    seen_on = False
    while True:
        obs, _, term, trunc, info = env.step(zero)
        x = env.task.x0 + info["speed"] * info["t"]
        d0, d1, on, lb = obs[lay.line] * np.array([lay.line_scale, lay.line_scale, 1.0, lay.line_scale])
        nxt = next((p for p in spans if p.x_end >= x), None)
        if nxt is None:
            assert d0 == d1 == 1000.0 and on == 0.0 and lb == 0.0
        else:
            assert d0 == pytest.approx(nxt.x_start - x, abs=1e-3) and d1 == pytest.approx(nxt.x_end - x, abs=1e-3)
            assert on == float(nxt.x_start <= x <= nxt.x_end)
            seen_on |= on == 1.0
        if term or trunc:
            break
    assert seen_on and not term or info["safety_violation"] == 0.0


def test_line_ids_episodes_last_the_whole_line_and_are_deterministic():
    for env_id, least in (("ttb_env/Line-v0", 30.0), ("ttb_env/Viaduct-v0", 6.0)):
        task = TrainTrackBridgeEnv(**ENV_CONFIGS[env_id]).task
        v_max = task.speed_range[1]
        duration = task.episode_steps(v_max) * task.n_sub * task.base_scenario.solver.dt
        assert duration >= least and task.distance >= task.line.length - 2 * task.l0_min - 1.0
    acts = np.random.default_rng(2).uniform(-1, 1, (400,) + _env().action_space.shape)
    a, _ = _episode(_env(), 9, acts)
    b, _ = _episode(_env(), 9, acts)
    c, _ = _episode(_env(), 10, acts)
    assert np.array_equal(a, b) and not np.array_equal(a[:50], c[:50])


def test_random_line_episodes_have_no_nan():
    env = _env()
    rng = np.random.default_rng(5)
    for _ in range(6):
        opts = {"speed": float(rng.uniform(30, 120)),
                "irregularity": str(rng.choice(["none", "german-low", "german-high", "fra-6"]))}
        obs, info = env.reset(seed=int(rng.integers(10**6)), options=opts)
        done = False
        while not done:
            obs, r, term, trunc, info = env.step(rng.uniform(-1.3, 1.3, env.action_space.shape))
            assert np.all(np.isfinite(obs)) and np.isfinite(r) and isinstance(r, float)
            done = term or trunc
        assert all(np.isfinite(v) for v in info.values() if isinstance(v, float))


def test_bad_line_key_is_refused():
    with pytest.raises(ValueError, match=r"line = 'nowhere' is invalid: valid range is None, a Line"):
        TrainTrackBridgeEnv(line="nowhere")
    short = Line((Track(30.0), typical_span(15.0), Track(30.0)))
    with pytest.raises(ValueError, match=r"segments\[0\].length = 30.0 is invalid"):
        TrainTrackBridgeEnv(line=short)


def test_line_vector_env_equals_single_envs_across_autoresets():
    """The natively batched env over a line (every sub-env in its own configuration of spans) against
    SyncVectorEnv of single envs, through episode ends and NEXT_STEP autoresets: bit for bit."""
    from test_vector import _compare_to_sync

    n_done = _compare_to_sync("ttb_env/Line-v0", 2, 900, seed=11, line=_short_line(),
                              speed_range=(80.0, 90.0), **FAST)
    assert n_done >= 3


def test_line_env_errors_name_the_env_keys():
    with pytest.raises(ValueError, match=r"line_lead = 1.0 is invalid"):
        TrainTrackBridgeEnv(line="default", line_lead=1.0)
    with pytest.raises(ValueError, match=r"line_ring_length = 100.0 is invalid"):
        TrainTrackBridgeEnv(line="default", line_ring_length=100.0)


def test_line_env_pickles_to_an_equal_env():
    import pickle

    env = _env()
    clone = pickle.loads(pickle.dumps(env))
    acts = np.random.default_rng(3).uniform(-1, 1, (300,) + env.action_space.shape)
    a, _ = _episode(env, 21, acts)
    b, _ = _episode(clone, 21, acts)
    assert np.array_equal(a, b) and clone.task.line == env.task.line


@pytest.mark.parametrize("env_id,kwargs", [
    ("ttb_env/Line-v1", {"speed_range": (30.0, 30.0)}),
    ("ttb_env/Line-v1", {"dt": 0.0005, "control_interval": 0.01}),
    ("ttb_env/Viaduct-v1", {"speed_range": (25.0, 25.0)}),
])
def test_low_speed_and_short_time_step_line_configurations_reset_and_step(env_id, kwargs):
    """Issue 34, point 2: at a low v_max or a short dt, the exact solver's look-ahead chunk ended before the
    last axle's end of the episode, and the irregularity's table did not cover what the batch needs (an
    internal error at reset).  The table now covers the positions the axles visit, 10 m to spare."""
    import gymnasium as gym

    env = gym.make(env_id, **kwargs)
    task = env.unwrapped.task
    lo, hi = task.irr_range(task.speed_range[0])
    v_lo, v_hi = task.visit_range(task.speed_range[0])
    assert lo <= v_lo - 10.0 and hi >= v_hi + 10.0
    for seed in (0, 1):  # a second reset through gymnasium's wrappers too
        obs, _ = env.reset(seed=seed)
        for _ in range(3):
            obs, r, *_ = env.step(env.action_space.sample())
        assert np.isfinite(obs).all() and np.isfinite(r)
