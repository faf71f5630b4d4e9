"""The surveyed track ahead in the observation (the v2 ids: 50 m; the v3 ids: 100 m): where it is, what it shows,
its errors."""

import gymnasium as gym
import numpy as np
import pytest

import ttb_env  # noqa: F401
from ttb_env.envs import ENV_CONFIGS
from ttb_env.envs.task import Task

EXACT = {"track_preview_noise": 0.0, "track_preview_position_error": 0.0}  # the survey is the ridden profile


def _leading_axles(env):
    """Positions [m] of every car's leading wheelset now, (Nv,) (the solver's axles, car-major)."""
    s, n_a = env._core.solver, env.task.vehicle_model.n_a
    return s.axle_positions(None, np.array([0]))[0, ::n_a]


def _grid(task):
    x0, h, n = task.track_grid
    return x0 + h * np.arange(n)


@pytest.mark.parametrize("name, version, distance", [("Line", "v2", 50.0), ("Viaduct", "v2", 50.0),
                                                     ("TrainTrackBridge", "v2", 50.0), ("Line", "v3", 100.0),
                                                     ("Viaduct", "v3", 100.0)])
def test_v2_and_v3_are_v1_plus_the_track_ahead_of_every_car(name, version, distance):
    t1, t2 = Task(**ENV_CONFIGS[f"ttb_env/{name}-v1"]), Task(**ENV_CONFIGS[f"ttb_env/{name}-{version}"])
    l1, l2 = t1.observation_layout, t2.observation_layout
    K = t2.config["track_preview_points"]
    assert l2.n_obs == l1.n_obs + t2.Nv * K
    assert l2.track.shape == (t2.Nv, K) and l1.track.size == 0
    np.testing.assert_array_equal(l2.track.ravel(), np.arange(l1.n_obs, l2.n_obs))  # (v1 has no full state)
    for f in ("a_z", "pitch", "stroke", "stroke_rate", "u_k", "u_c", "v_bounce", "v_pitch", "line", "k_act", "c_act"):
        np.testing.assert_array_equal(getattr(l2, f), getattr(l1, f), err_msg=f)
    np.testing.assert_allclose(l2.track_x, np.linspace(0.0, distance, K))
    assert {k: v for k, v in t2.config.items() if not k.startswith("track_preview")} == \
        {k: v for k, v in t1.config.items() if not k.startswith("track_preview")}


@pytest.mark.parametrize("env_id, start", [("ttb_env/TrainTrackBridge-v2", 0), ("ttb_env/Line-v3", 0),
                                           ("ttb_env/Line-v3", "end")])
def test_without_errors_the_preview_is_the_profile_the_wheels_ride(env_id, start):
    """At the start of an episode and over its last steps, where 100 m ahead reaches past the line's end."""
    env = gym.make(env_id, irregularity="german-high", speed_range=(70.0, 72.0), **EXACT).unwrapped
    obs, _ = env.reset(seed=3)
    if start == "end":  # (to 60 steps before the episode's last)
        for _ in range(env.task.episode_steps(float(env._core.speed[0])) - 61):
            obs, *_ = env.step(np.zeros(env.action_space.shape))
    lay, t = env.observation_layout, env.task
    p = env._core.episode_profiles[0]
    grid = _grid(t)
    r_grid = p(grid)
    h = t.track_grid[1]
    curv = np.abs(p(grid, 2)).max()
    for step in range(60):
        x_lead = _leading_axles(env)
        pts = x_lead[:, None] + lay.track_x[None, :]
        seen = obs[lay.track] * lay.track_scale
        # the survey's linear interpolation of the profile object, at the right places
        np.testing.assert_allclose(seen, np.interp(pts, grid, r_grid), rtol=0, atol=1e-6 * np.abs(r_grid).max())
        # and at 0 m ahead: what the solver's own irregularity gives the leading wheelsets (to the interpolation's
        # error h^2/8 max|r''|)
        wheel = env._core.solver.irr.evaluate(x_lead[None, :], np.array([0]))[0][0]
        assert np.abs(seen[:, 0] - wheel).max() <= h * h / 8 * curv + 1e-6 * np.abs(r_grid).max()
        obs, *_ = env.step(np.zeros(env.action_space.shape))
    assert np.abs(seen).max() > 1e-3  # (a real profile: millimetres)


def test_a_flat_track_shows_only_the_survey_error_with_its_rms():
    sigma = 1e-3
    env = gym.make("ttb_env/TrainTrackBridge-v2", track_preview_points=50, track_preview_noise=sigma).unwrapped
    lay = env.observation_layout
    seen = []
    for seed in range(12):
        obs, _ = env.reset(seed=seed, options={"irregularity": "none"})
        for _ in range(5):
            seen.append(obs[lay.track] * lay.track_scale)
            obs, *_ = env.step(np.zeros(env.action_space.shape))
    seen = np.array(seen)
    # white survey errors of r.m.s. sigma at the survey points, linear between them: E[(1-f)^2 + f^2] = 2/3
    assert np.sqrt(np.mean(seen ** 2)) == pytest.approx(sigma * np.sqrt(2.0 / 3.0), rel=0.08)
    assert abs(seen.mean()) < 0.1 * sigma
    env.close()


@pytest.mark.slow
def test_the_position_error_is_one_shift_per_episode_of_the_stated_rms():
    sigma_x = 1.5
    env = gym.make("ttb_env/TrainTrackBridge-v2", track_preview_points=40, track_preview_noise=0.0,
                   track_preview_position_error=sigma_x, irregularity="german-high").unwrapped
    lay, t = env.observation_layout, env.task
    shifts = np.linspace(-8.0, 8.0, 3201)
    found = []
    for seed in range(60):
        obs, _ = env.reset(seed=seed)
        p = env._core.episode_profiles[0]
        pts = _leading_axles(env)[:, None] + lay.track_x[None, :]
        seen = obs[lay.track] * lay.track_scale
        err = [np.abs(p(pts + s) - seen).max() for s in shifts]
        k = int(np.argmin(err))
        assert err[k] < 0.02 * np.abs(seen).max()  # one shift explains every point of every car
        found.append(shifts[k])
    found = np.array(found)
    assert np.std(found) == pytest.approx(sigma_x, rel=0.25)
    assert abs(found.mean()) < 3 * sigma_x / np.sqrt(len(found))
    env.close()


def test_single_env_is_the_vector_sub_env_bit_for_bit_and_seeds_decide():
    venv = gym.make_vec("ttb_env/TrainTrackBridge-v2", num_envs=3, vectorization_mode="vector_entry_point").unwrapped
    ref = gym.make("ttb_env/TrainTrackBridge-v2").unwrapped
    again = gym.make("ttb_env/TrainTrackBridge-v2").unwrapped
    lay = ref.observation_layout
    obs, _ = venv.reset(seed=[5, 6, 7])
    o_ref, _ = ref.reset(seed=6)
    o_again, _ = again.reset(seed=6)
    rng = np.random.default_rng(0)
    for _ in range(40):
        np.testing.assert_array_equal(obs[1], o_ref)
        np.testing.assert_array_equal(o_again, o_ref)
        assert not np.array_equal(obs[0, lay.track], obs[1, lay.track])
        a = rng.uniform(-1, 1, (3, ref.action_space.shape[0]))
        obs, *_ = venv.step(a)
        o_ref, *_ = ref.step(a[1])
        o_again, *_ = again.step(a[1])
    assert np.abs(o_ref[lay.track]).max() > 0


@pytest.mark.parametrize("key, value", [("track_preview_points", -1), ("track_preview_points", 2.5),
                                        ("track_preview_distance", -1.0), ("track_preview_spacing", 0.0),
                                        ("track_preview_noise", float("nan")),
                                        ("track_preview_position_error", -0.1)])
def test_bad_track_preview_keys_are_refused_by_name(key, value):
    with pytest.raises(ValueError, match=f"{key} = .* is invalid: valid range is"):
        Task(**{**ENV_CONFIGS["ttb_env/TrainTrackBridge-v2"], key: value})


@pytest.mark.parametrize("version", ["v2", "v3"])
def test_v2_and_v3_ride_v1s_episodes_bit_for_bit(version):
    """The survey is only observed: with the same seed and commands, v2's and v3's rewards, info and the v1 part of
    their observation are v1's (so the suites' numbers compare)."""
    e1, e2 = (gym.make(f"ttb_env/Line-{v}", speed_range=(85.0, 90.0)) for v in ("v1", version))
    o1, _ = e1.reset(seed=4)
    o2, _ = e2.reset(seed=4)
    n = len(o1)
    assert np.array_equal(o2[:n], o1)
    for a in np.random.default_rng(0).uniform(-1, 1, (150,) + e1.action_space.shape).astype(np.float32):
        o1, r1, t1, _, i1 = e1.step(a)
        o2, r2, t2, _, i2 = e2.step(a)
        assert np.array_equal(o2[:n], o1) and r1 == r2 and t1 == t2 and i1["a_w"] == i2["a_w"]
        assert np.array_equal(i1["suspension_c"], i2["suspension_c"])
