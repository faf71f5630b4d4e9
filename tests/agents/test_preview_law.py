"""The preview law ``preview-sh`` (agents/preview.py): skyhook plus a feed-forward of the surveyed track input."""

import gymnasium as gym
import numpy as np
import pytest

import ttb_env  # noqa: F401
from agents.baselines import Skyhook
from agents.evaluation import load_policy
from agents.preview import PreviewSkyhook
from ttb_env.io import InputError

EXACT = {"track_preview_noise": 0.0, "track_preview_position_error": 0.0}


def test_the_law_reads_the_input_under_every_bogie_from_the_survey():
    env = gym.make("ttb_env/TrainTrackBridge-v2", irregularity="german-high", **EXACT).unwrapped
    pol = PreviewSkyhook.from_env(env, t_lead=0.0)
    obs, _ = env.reset(seed=4, options={"speed": 50.0})
    p = env._core.episode_profiles[0]
    n_a = env.task.vehicle_model.n_a
    for step in range(150):
        action, _ = pol.predict(obs)
        w = pol._mem["w"][0]  # (Nv, n_ctrl): the input [m] the law took under every element's bogie
        x = env._core.solver.axle_positions(None, np.array([0]))[0].reshape(env.Nv, n_a)
        centres = np.sort(0.5 * (x[:, 0::2] + x[:, 1::2]), axis=1)  # (Nv, 2): every car's bogie centres
        where = np.sort(x[:, :1] - pol.bogie_offsets[None, :], axis=1)
        np.testing.assert_allclose(where, centres, atol=1e-9)
        if step > 45:  # (the rear bogie's centre has passed where the survey began)
            h = env.speed * env.task.config["control_interval"]  # the law's record: one point a step
            hs = env.task.track_grid[1]  # (and the survey's own interpolation: linear twice, h^2/8 max|r''| each)
            tol = (h * h + hs * hs) / 8 * np.abs(p(np.linspace(x.min() - 5, x.max(), 2000), 2)).max() + 1e-7
            order = np.argsort(x[:, :1] - pol.bogie_offsets[None, :], axis=1)
            np.testing.assert_allclose(np.take_along_axis(w, order, 1), p(centres), atol=tol)
        obs, _, term, _, _ = env.step(action)
        if term:
            break
    assert step > 80  # (the rear bogies' inputs were checked for 35 steps at least)


def test_without_feed_forward_it_is_skyhook_and_with_it_it_is_not():
    env = gym.make("ttb_env/TrainTrackBridge-v2")
    sky, zero = Skyhook.from_env(env), PreviewSkyhook.from_env(env, g_ff=0.0)
    ff = PreviewSkyhook.from_env(env, g_ff=1.0)
    obs, _ = env.reset(seed=2)
    differ = False
    for _ in range(80):
        a, _ = sky.predict(obs)
        np.testing.assert_array_equal(zero.predict(obs)[0], a)
        differ |= not np.array_equal(ff.predict(obs)[0], a)
        obs, *_ = env.step(a)
    assert differ


def test_it_loads_by_name_on_v2_and_is_refused_without_the_track_preview():
    env = gym.make("ttb_env/TrainTrackBridge-v2")
    assert isinstance(load_policy("preview-sh", env), PreviewSkyhook)
    with pytest.raises(InputError, match="preview-sh needs the surveyed track in the observation"):
        load_policy("preview-sh", gym.make("ttb_env/TrainTrackBridge-v1"))
    with pytest.raises(ValueError, match="f_hp = -1.0 is invalid"):
        PreviewSkyhook.from_env(env, f_hp=-1.0)
