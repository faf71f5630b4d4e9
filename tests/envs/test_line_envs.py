"""The environments over a line (ttb_env/Line-v0, ttb_env/Viaduct-v0 and the ``line`` key): the two physics,
the solver, the line observation, episodes, determinism."""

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


def _env(backend="auto", **kw):
    return TrainTrackBridgeEnv(backend=backend, **dict(ENV_CONFIGS["ttb_env/Line-v0"], line=_short_line(), **FAST,
                                                       **kw))


def _episode(env, seed, actions):
    obs, info = env.reset(seed=seed)
    out = [np.append(obs, [0.0, info["a_w"]])]
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        out.append(np.append(obs, [r, info["a_w"]]))
        if term or trunc:
            break
    return np.array(out), info


def test_compiled_and_exact_physics_agree_over_a_line_with_spans_entering_and_leaving():
    fast, exact = _env(), _env("exact")
    acts = np.random.default_rng(0).uniform(-1, 1, (2000,) + fast.action_space.shape)
    a, ia = _episode(fast, 4, acts)
    b, ib = _episode(exact, 4, acts)
    assert a.shape == b.shape and len(a) > 300          # the whole line (terminated at its end)
    scale = np.abs(b).max(axis=0) + 1e-12
    assert np.abs(a - b).max(axis=0).max() <= 1e-6 * scale.max()
    assert np.all(np.abs(a - b).max(axis=0) <= 1e-6 * np.maximum(scale, 1.0))
    assert exact._core.exact.switches >= 6 and fast._core.solver.switches[0] == exact._core.exact.switches
    for k in ("bridge_disp_peak", "bridge_acc_peak", "sperling_wz", "bridge_acc_peak_en1990"):
        assert ia[k] == pytest.approx(ib[k], rel=1e-6, abs=1e-12), k
    assert ib["bridge_disp_peak"] > 1e-4                 # the spans are loaded (mid-span deflection [m])


def test_passive_exact_env_equals_simulate_line():
    env = _env("exact")
    env.reset(seed=3)
    acc, done = [], False
    while not done:
        _, _, done, _, _ = env.step(np.zeros(env.action_space.shape))
        acc.append(env.solver.vehicle_state()[2][:, env.task.body_z].copy())
    s = env.solver
    res = simulate_line(env.scenario, env.profile, duration=s.step_index * s.dt, model=env.track_model,
                        irregularity_ramp=env.config["irregularity_ramp"], switch_every=env.n_sub)
    ref = res.va[env.n_sub::env.n_sub, :, env.task.body_z]
    got = np.array(acc)
    assert got.shape == ref.shape and res.switches == s.switches >= 6
    assert np.abs(got - ref).max() <= 1e-12 * np.abs(ref).max()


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


@pytest.mark.parametrize("backend", ["compiled", "exact"])
def test_line_vector_env_equals_single_envs_across_autoresets(backend):
    """The natively batched env over a line (every sub-env in its own configuration of spans) against
    SyncVectorEnv of single envs, through episode ends and NEXT_STEP autoresets: bit for bit with compiled
    singles, to the exact physics' tolerance with exact ones."""
    from test_vector import _compare_to_sync

    n_done = _compare_to_sync("ttb_env/Line-v0", 2, 900, seed=11, backend=backend, line=_short_line(),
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
