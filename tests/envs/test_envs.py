"""Gymnasium environments: API conformance, robustness, equivalence with the solver, determinism."""

import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest

import ttb_env  # noqa: F401  (registers the ids)
from ttb_env.envs import ENV_CONFIGS
from ttb_env.solver.passage import simulate

IDS = sorted(ENV_CONFIGS)
SPAN_IDS = [i for i in IDS if ENV_CONFIGS[i].get("line") is None]  # one span (the line ids: test_line_envs.py)
FAST = {"mr": 8, "irregularity_components": 200}


@pytest.mark.parametrize("env_id", IDS)
def test_gymnasium_and_sb3_env_checkers_pass(env_id):
    from gymnasium.utils.env_checker import check_env as gym_check
    from stable_baselines3.common.env_checker import check_env as sb3_check

    env = gym.make(env_id, **FAST)
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        gym_check(env.unwrapped, skip_render_check=False)
        sb3_check(env.unwrapped, warn=True)
    msgs = [str(x.message) for x in w]
    # justified: the observation box is unbounded (accelerations and strokes have no hard bound;
    # the values are scaled to order one), which gymnasium flags as "-infinity/infinity".
    unexpected = [m for m in msgs if "infinity" not in m]
    assert not unexpected, unexpected


def test_make_with_module_prefix_and_plain_id():
    e1 = gym.make("ttb_env:ttb_env/TrainTrackBridge-v0", **FAST)
    e2 = gym.make("ttb_env/TrainTrackBridge-v0", **FAST)
    assert e1.observation_space == e2.observation_space


def _finite_info(info):
    for k, v in info.items():
        if isinstance(v, (float, int, np.floating)):
            assert np.isfinite(v), (k, v)


@pytest.mark.slow
def test_random_episodes_have_no_nan_anywhere():
    rng = np.random.default_rng(1)
    n_ep = 0
    for env_id in SPAN_IDS:
        env = gym.make(env_id, **FAST)
        for _ in range(70):
            opts = {}
            if rng.random() < 0.5:
                opts["speed"] = float(rng.uniform(10, 150))
            if rng.random() < 0.5:
                opts["irregularity"] = str(rng.choice(["none", "german-low", "german-high", "fra-1", "fra-4",
                                                       "fra-6"]))
            if rng.random() < 0.5:
                opts["irregularity_seed"] = int(rng.integers(1000))
            obs, info = env.reset(seed=int(rng.integers(10**6)), options=opts)
            assert np.all(np.isfinite(obs))
            done = False
            while not done:
                a = rng.uniform(-1.3, 1.3, env.action_space.shape)  # some out of range: clipped
                obs, r, term, trunc, info = env.step(a)
                assert np.all(np.isfinite(obs)) and np.isfinite(r)
                assert isinstance(r, float) and isinstance(term, bool) and isinstance(trunc, bool)
                _finite_info(info)
                done = term or trunc
            assert info["n_clipped"] > 0 and "sperling_wz" in info
            n_ep += 1
    assert n_ep == 70 * len(SPAN_IDS)  # 210 episodes


@pytest.mark.parametrize("env_id", SPAN_IDS)
def test_passive_env_equals_the_exact_solver(env_id):
    """A passive episode of the env (its one physics: tabulated shapes, compiled) against the exact solver's
    passage of the same scenario and track (``simulate(physics="exact")``: ``CMSSolver``, analytic shapes): the
    car bodies' accelerations at every solver step (the env's records) to the round-off of the shape tables."""
    env = gym.make(env_id, **FAST).unwrapped
    env.reset(seed=3)
    done = False
    while not done:
        _, _, done, _, info = env.step(np.zeros(env.action_space.shape))
    assert info["bump_stop_force_peak"] == 0.0  # (no stop reached: the passage has none)
    steps = int(env.solver.step_index[0])
    res = simulate(env.scenario, env.profile, duration=steps * env.solver.dt, static=False,
                   track_model=env.track_model, irregularity_ramp=env.config["irregularity_ramp"], physics="exact")
    assert res.physics == "exact"
    ref = res.vehicle("a")[:, :, env.task.body_z]
    _, got = env.recorded_body_acceleration()
    assert got.shape == ref.shape
    assert np.abs(got - ref).max() <= 1e-8 * np.abs(ref).max()


def test_same_seed_same_trajectory_and_options_override():
    def run(seed, opts=None):
        env = gym.make("ttb_env/TrainTrackBridge-v0", **FAST)
        obs, _ = env.reset(seed=seed, options=opts)
        rng = np.random.default_rng(0)
        out, done = [obs], False
        while not done:
            obs, r, term, trunc, info = env.step(rng.uniform(-1, 1, env.action_space.shape))
            out.append(np.append(obs, r))
            done = term or trunc
        return np.concatenate(out), env.unwrapped

    a, ea = run(7)
    b, eb = run(7)
    assert np.array_equal(a, b)
    c, ec = run(8)
    assert not np.array_equal(a[: len(c)], c[: len(a)])
    d, ed = run(7, {"speed": 55.0, "irregularity": "fra-3", "irregularity_seed": 12})
    assert ed.speed == 55.0 and ed.episode_irregularity == "fra-3" and ed.episode_irregularity_seed == 12
    assert ea.speed != 55.0


def test_actions_map_to_bounds_and_bad_input_is_rejected():
    # the command map, read from the suspension settings the solver steps with after an action
    # (stiffness commands first, then damping; +-1: the bounds, 0: the passive values)
    env = gym.make("ttb_env/TrainTrackBridge-v0", **FAST).unwrapped
    env.reset(seed=0)
    n = env.Nv * env.n_ctrl
    i = env.ctrl_idx
    k0, c0 = np.tile(env.vehicle_model.k0, (env.Nv, 1)), np.tile(env.vehicle_model.c0, (env.Nv, 1))
    env.step(np.concatenate([np.ones(n), -np.ones(n)]))
    k, c = np.reshape(env.solver.k, k0.shape), np.reshape(env.solver.c, c0.shape)
    assert np.allclose(k[:, i], env.vehicle_model.k0[i] * env.k_range[1])
    assert np.allclose(c[:, i], env.vehicle_model.c0[i] * env.c_range[0])
    rest = np.setdiff1d(np.arange(k0.shape[1]), i)
    assert np.array_equal(k[:, rest], k0[:, rest]) and np.array_equal(c[:, rest], c0[:, rest])
    env.step(np.zeros(2 * n))
    k, c = np.reshape(env.solver.k, k0.shape), np.reshape(env.solver.c, c0.shape)
    assert np.array_equal(k, k0) and np.array_equal(c, c0)
    a = np.zeros(2 * n)
    a[0] = np.nan
    with pytest.raises(ValueError, match="finite"):
        env.step(a)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(3))
    for kw, pat in [({"speed_range": (-1, 10)}, "speed_range"), ({"k_range": (1.2, 2.0)}, "k_range"),
                    ({"control_interval": 0.003}, "control_interval"), ({"vehicle": "tgv"}, "vehicle"),
                    ({"irregularity": "bumpy"}, "irregularity"), ({"approach_length": 10.0}, "approach_length"),
                    ({"mb": 0}, "SolverParams.mb"), ({"kf": -1.0}, "TrackParams.kf"), ({"colour": 1}, "unknown")]:
        with pytest.raises(ValueError, match=pat):
            gym.make("ttb_env/TrainTrackBridge-v0", **kw)
    with pytest.raises(ValueError, match="speed"):
        env.reset(options={"speed": -3.0})


def test_pickle_render_and_subproc():
    env = gym.make("ttb_env/PaperCar-v0", render_mode="rgb_array", **FAST)
    env.reset(seed=1)
    env.step(env.action_space.sample())
    img = env.render()
    assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3 and img.std() > 5
    clone = pickle.loads(pickle.dumps(env.unwrapped))
    o1, _ = clone.reset(seed=5)
    o2, _ = env.unwrapped.reset(seed=5)
    assert np.array_equal(o1, o2)
    assert env.metadata["render_fps"] > 0


def test_env_renders_its_own_run():
    """With render_mode, the frames are drawn from an exact solver handed the compiled step's state
    (EnvCore.exact_view), so rendering leaves the run as it is, the view holds the state and configuration
    of the line, and its axle state is the compiled step's."""
    kw = dict(FAST, speed_range=(90.0, 90.0))
    runs = {name: gym.make("ttb_env/Viaduct-v1", **k, **kw) for name, k in
            (("drawn", dict(render_mode="rgb_array")), ("plain", {}))}
    rng = np.random.default_rng(3)
    obs = {name: env.reset(seed=1)[0] for name, env in runs.items()}
    fast = runs["drawn"].unwrapped.solver
    span = runs["drawn"].unwrapped.task.line.bridges[0]
    frames = []
    while fast.axle_positions()[0].max() < span.x_end + 10.0:  # until the first axle is on span 2
        a = rng.uniform(-1, 1, runs["drawn"].action_space.shape)
        obs = {name: env.step(a)[0] for name, env in runs.items()}
        if len(frames) < 2 or fast.axle_positions()[0].max() >= span.x_end:
            frames.append(runs["drawn"].render())
    assert np.array_equal(obs["drawn"], obs["plain"])  # drawing changed nothing of the run
    core = runs["drawn"].unwrapped._core
    view = core.exact_view(0)
    assert view.tb.key == fast.keys[fast.cfg[0]] and np.array_equal(view.q, fast.q[0])
    va, vad = view.axle_state()
    fa, fad = fast.axle_state(0)
    assert np.abs(va - fa.ravel()).max() <= 1e-8 * np.abs(fa).max()
    assert np.abs(vad - fad.ravel()).max() <= 1e-8 * np.abs(fad).max()
    img = frames[-1]
    assert img.dtype == np.uint8 and img.ndim == 3 and img.std() > 5 and not np.array_equal(img, frames[0])
    assert core.exact_view(0) is view  # built once per episode


def test_render_line():
    """A line env renders a window of the line around the train: deterministic, and a frame on the viaduct shows
    decks (tab:blue) where a frame at the start, on plain track, shows none."""
    from ttb_env.envs.render import line_caption, line_window

    env = gym.make("ttb_env/Viaduct-v0", render_mode="rgb_array", **FAST)
    env.reset(seed=1, options={"speed": 90.0})
    u = env.unwrapped
    line, s = u.task.line, u.solver
    plain = env.render()
    assert plain.dtype == np.uint8 and plain.ndim == 3 and plain.shape[2] == 3 and plain.std() > 5
    assert np.array_equal(plain, env.render())
    span = line.bridges[0]
    while s.axle_positions().max() < span.x_end + 10.0:  # the first axle on span 2
        env.step(np.zeros(env.action_space.shape))
    on_span = env.render()
    assert on_span.shape == plain.shape and np.array_equal(on_span, env.render())

    def deck_pixels(img):  # tab:blue, the colour of the decks in the model
        return int((np.abs(img.astype(int) - (31, 119, 180)).sum(-1) < 30).sum())

    assert deck_pixels(plain) < 50 and deck_pixels(on_span) > 1000, (deck_pixels(plain), deck_pixels(on_span))
    assert line_caption(line, span.x_end + 10.0).startswith("on span 2/10")
    assert line_caption(line, 50.0).startswith("next span 1/10 in 150.0 m")
    assert line_window(650.0, 100.0, 60.0) == (20.0, 160.0)        # 40 m behind, 60 m ahead
    assert line_window(650.0, 50.0, 10.0) == (0.0, 140.0)          # kept on the line
    assert line_window(650.0, 640.0, 600.0) == (510.0, 650.0)
    assert line_window(100.0, 50.0, 10.0) == (0.0, 100.0)          # a line shorter than the window
    assert line_window(650.0, 100.0, 60.0, period=90.0) == (40.0, 130.0)  # at most one ring circumference
