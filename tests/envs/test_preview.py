"""The preview observation: what the first car's front bogie measured where each other bogie will be."""

import gymnasium as gym
import numpy as np
import pytest

import ttb_env  # noqa: F401


def test_preview_is_the_first_bogie_record_where_a_rear_bogie_will_be():
    env = gym.make("ttb_env/TrainTrackBridge-v1", preview=3, preview_horizon=10.0, approach_length=300.0,
                   speed_range=(60.0, 60.0), irregularity="german-high").unwrapped
    obs, _ = env.reset(seed=3)
    lay, t = env.observation_layout, env.task
    assert lay.preview.shape == (2 * t.Nv - 1, 3)
    np.testing.assert_allclose(t.preview_D, [17.375, 24.775, 24.775 + 17.375])
    dof_rear_front = t.track_model.nB + t.vehicle_model.n_i + 2  # second car's front bogie
    dof_first_rear = t.track_model.nB + 4                         # first car's rear bogie
    seen, now, seen_r, now_r = [], [], [], []
    for _ in range(400):
        obs, *_, term, _, _ = env.step(np.zeros(env.action_space.shape))
        qdd = env.solver.qdd[0]
        seen.append(obs[lay.preview[1, 0]] * lay.preview_scale)   # preview 0 m ahead of the 2nd car's front bogie
        now.append(qdd[dof_rear_front])
        seen_r.append(obs[lay.preview[0, 0]] * lay.preview_scale)  # ... of the first car's own rear bogie
        now_r.append(qdd[dof_first_rear])
        if term:
            break
    seen, now, seen_r, now_r = (np.array(x)[60:] for x in (seen, now, seen_r, now_r))  # (after the first delay)
    for a, b in ((seen, now), (seen_r, now_r)):
        assert np.corrcoef(a, b)[0, 1] > 0.9
        assert np.std(a) == pytest.approx(np.std(b), rel=0.15)


def test_preview_is_refused_where_it_cannot_be():
    with pytest.raises(ValueError, match="preview_horizon"):
        gym.make("ttb_env/TrainTrackBridge-v1", preview=2, preview_horizon=30.0)
    with pytest.raises(ValueError, match="preview"):
        gym.make("ttb_env/PaperCar-v0", preview=2)
    with pytest.raises(ValueError, match="preview"):
        gym.make("ttb_env/TrainTrackBridge-v1", preview=-1)


def test_preview_record_survives_a_slower_reset_of_another_sub_env():
    venv = gym.make_vec("ttb_env/TrainTrackBridge-v1", num_envs=2, vectorization_mode="vector_entry_point",
                        preview=2).unwrapped
    ref = gym.make("ttb_env/TrainTrackBridge-v1", preview=2).unwrapped
    o_ref, _ = ref.reset(seed=5)
    venv.reset(seed=[5, 6])
    a = np.zeros((2, venv.single_action_space.shape[0]))
    for _ in range(30):
        obs, *_ = venv.step(a)
        o_ref, *_ = ref.step(a[0])
    venv.reset(seed=[5, 7], options={"speed": 20.0, "reset_mask": np.array([False, True])})  # longer ring needed
    for _ in range(30):
        obs, *_ = venv.step(a)
        o_ref, *_ = ref.step(a[0])
    np.testing.assert_allclose(obs[0], o_ref, rtol=1e-12, atol=1e-12)
