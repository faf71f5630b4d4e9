"""Suspensions as built (method.md §10): actuator lags and rate limits, bump stops, and the comfort and
safety metrics of the v1 ids (EN 12299 Wb, wheel unloading)."""

import math

import gymnasium as gym
import numpy as np
import pytest
from scipy.signal import sosfilt

import ttb_env  # noqa: F401
from ttb_env import ride_comfort
from ttb_env.envs.observation import multiple_to_command
from ttb_env.envs.task import Task
from ttb_env.params import G_ACC, VEHICLE_PRESETS
from ttb_env.physics.suspension import bump_force, lag_step

V1 = "ttb_env/TrainTrackBridge-v1"


def _env(env_id=V1, **kw):
    return gym.make(env_id, **kw).unwrapped


def _constant(env, u_k, u_c):
    n = env.action_space.shape[0] // 2
    return np.r_[np.full(n, u_k), np.full(n, u_c)]


# --------------------------------------------------------------------------- the pure functions


def test_bump_force_is_zero_in_the_free_stroke_continuous_and_progressive():
    s0, kb, dp = 0.04, 2.0e6, 0.02
    assert bump_force(0.0399, s0, kb, dp) == 0.0 and bump_force(-0.04, s0, kb, dp) == 0.0
    assert abs(bump_force(s0 + 1e-9, s0, kb, dp)) < 1e-2          # continuous at contact
    d = 0.01
    assert bump_force(s0 + d, s0, kb, dp) == pytest.approx(kb * d * (1 + (d / dp) ** 2), rel=1e-14)
    assert bump_force(-s0 - d, s0, kb, dp) == -bump_force(s0 + d, s0, kb, dp)   # rebound stop: odd
    h = 1e-7  # tangent stiffness: k_b at contact, 4 k_b at delta_p (the cubic term equals the linear one)
    k_at = lambda x: (bump_force(x + h, s0, kb, dp) - bump_force(x - h, s0, kb, dp)) / (2 * h)  # noqa: E731
    assert k_at(s0 + 2 * h) == pytest.approx(kb, rel=1e-4)
    assert k_at(s0 + dp) == pytest.approx(4 * kb, rel=1e-6)


def test_lag_step_rate_limit_and_ideal():
    assert lag_step(1.0, 2.0, 0.01, 0.0, 0.0) == 2.0                  # ideal: the target at once
    assert lag_step(1.0, 2.0, 0.01, 0.1, 0.0) == pytest.approx(2.0 - math.exp(-0.1), rel=1e-15)
    assert lag_step(1.0, 2.0, 0.01, 0.1, 5.0) == pytest.approx(1.05, rel=1e-15)   # limited to rate * dt
    assert lag_step(2.0, 1.0, 0.01, 1e-6, 5.0) == pytest.approx(1.95, rel=1e-15)


# --------------------------------------------------------------------------- actuators in the env


def test_actuator_follows_the_closed_form_step_response_of_the_lag():
    tau_k, tau_c = 0.2, 0.015
    env = _env(suspension_hardware={"rate_k": 0.0, "rate_c": 0.0, "tau_k": tau_k, "tau_c": tau_c},
               irregularity="none")
    _, info = env.reset(seed=1)
    t = env.task
    k0, c0 = t.vehicle_model.k0[t.ctrl_idx], t.vehicle_model.c0[t.ctrl_idx]
    np.testing.assert_array_equal(info["suspension_k"], np.broadcast_to(k0, info["suspension_k"].shape))
    k_star, c_star = k0 * t.k_range[1], c0 * t.c_range[0]   # command +1 on k, -1 on c
    T = env.task.config["control_interval"]
    for j in range(1, 31):
        obs, *_, info = env.step(_constant(env, 1.0, -1.0))
        k_exact = k_star + (k0 - k_star) * math.exp(-j * T / tau_k)
        c_exact = c_star + (c0 - c_star) * math.exp(-j * T / tau_c)
        np.testing.assert_allclose(info["suspension_k"], np.broadcast_to(k_exact, (t.Nv, t.n_ctrl)), rtol=1e-12)
        np.testing.assert_allclose(info["suspension_c"], np.broadcast_to(c_exact, (t.Nv, t.n_ctrl)), rtol=1e-12)
        lay = t.observation_layout      # the actual settings observed as commands
        np.testing.assert_allclose(obs[lay.k_act], multiple_to_command(info["suspension_k"] / k0, *t.k_range),
                                   rtol=1e-6, atol=1e-7)
        np.testing.assert_allclose(obs[lay.c_act], multiple_to_command(info["suspension_c"] / c0, *t.c_range),
                                   rtol=1e-6, atol=1e-7)
        assert np.all(obs[lay.u_k] == 1.0) and np.all(obs[lay.u_c] == -1.0)   # the commands themselves


def test_rate_limited_actuator_ramps_at_its_rate():
    rate = 2.0  # passive values per second
    env = _env(suspension_hardware={"rate_k": rate, "tau_k": 1e-6}, irregularity="none")
    env.reset(seed=1)
    t = env.task
    k0 = t.vehicle_model.k0[t.ctrl_idx]
    k_star = k0 * t.k_range[1]
    T = t.config["control_interval"]
    for j in range(1, 40):
        *_, info = env.step(_constant(env, 1.0, 0.0))
        ramp = np.minimum(k0 + rate * k0 * j * T, k_star)
        np.testing.assert_allclose(info["suspension_k"], np.broadcast_to(ramp, (t.Nv, t.n_ctrl)), rtol=1e-9)
    assert np.allclose(info["suspension_k"], k_star)  # reached (0.5 k0 at 2 k0/s: 0.25 s)


def test_ideal_actuator_is_the_command():
    env = _env("ttb_env/TrainTrackBridge-v0")
    env.reset(seed=2)
    *_, info = env.step(_constant(env, 0.5, -0.5))
    k, c = env.task.command_to_setting(np.full((env.task.Nv, env.task.n_ctrl), 0.5),
                                       np.full((env.task.Nv, env.task.n_ctrl), -0.5))
    np.testing.assert_allclose(info["suspension_k"], k[:, env.task.ctrl_idx], rtol=1e-15)
    np.testing.assert_allclose(info["suspension_c"], c[:, env.task.ctrl_idx], rtol=1e-15)


# --------------------------------------------------------------------------- bump stops


#: a ride into the secondary bump stops within the 1-2 s of the single span: softest suspension, doubled German
#: high-interference track in the body's band (10-120 m), stops at 8 mm (18 mm of stroke without them)
HARD = dict(irregularity="german-high", irregularity_scale=2.0, irregularity_band=(10.0, 120.0),
            speed_range=(80.0, 80.0), safety_stroke_factor=100.0, mr=16,
            suspension_hardware={"free_stroke_secondary": 0.008})


def _hard_ride(dt, **kw):
    """The ``HARD`` ride at time step ``dt`` [s]: the body accelerations at the control instants and the last info."""
    env = _env(dt=dt, **{**HARD, **kw})
    env.reset(seed=5)
    out, info = [], {}
    for _ in range(120):
        *_, term, _, info = env.step(_constant(env, -1.0, -1.0))
        _, a = env.recorded_body_acceleration()
        out.append(a[-1])
        if term:
            break
    return np.array(out), info


@pytest.fixture(scope="module")
def hard_rides():
    return {dt: _hard_ride(dt) for dt in (2e-3, 1e-3, 5e-4)}


def test_bump_stops_are_reached_and_the_response_converges_under_step_halving(hard_rides):
    (a1, i1), (a2, i2), (a3, i3) = (hard_rides[dt] for dt in (2e-3, 1e-3, 5e-4))
    assert i1["bump_stop_impacts"] > 0 and i3["bump_stop_impacts"] > 0
    assert i1["bump_stop_force_peak"] > 1e3
    n = min(len(a1), len(a2), len(a3))
    e12 = np.abs(a1[:n] - a2[:n]).max()
    e23 = np.abs(a2[:n] - a3[:n]).max()
    assert e23 < 0.6 * e12, (e12, e23)        # converging (no chattering)
    assert e23 < 0.05 * np.abs(a3[:n]).max()


def test_bump_stop_force_in_info_is_the_stop_law_at_the_extrapolated_stroke():
    env = _env(**HARD)
    env.reset(seed=5)
    hw, t = env.task.hardware, env.task
    s0 = HARD["suspension_hardware"]["free_stroke_secondary"]
    dt = t.base_scenario.solver.dt
    engaged = 0
    for _ in range(120):
        *_, term, _, info = env.step(_constant(env, -1.0, -1.0))
        stroke, rate = (x[0] for x in env.solver.suspension_state())  # (Nv, n_e) after the interval's last step
        s_next = (stroke + dt * rate)[:, t.ctrl_idx]
        expect = np.vectorize(bump_force)(s_next, s0, hw.k_bump_secondary, hw.delta_p_secondary)
        np.testing.assert_allclose(info["bump_stop_force"], expect, rtol=1e-9, atol=1e-6)
        engaged += int(np.any(expect != 0.0))
        if term:
            break
    assert engaged > 0 and info["bump_stop_impacts"] > 0
    assert np.abs(info["bump_stop_force"]).max() <= info["bump_stop_force_peak"]


def test_bump_stops_limit_the_stroke():
    _, free = _hard_ride(2e-3, bump_stops=False)
    _, stopped = _hard_ride(2e-3)
    s0 = HARD["suspension_hardware"]["free_stroke_secondary"]
    assert free["max_stroke"] > s0 + 0.005            # the ride goes beyond the free stroke without stops
    assert stopped["max_stroke"] < free["max_stroke"]  # and the stops take up the excess


def test_bump_stops_agree_with_the_exact_solver():
    """Ideal actuators, whose blocks are re-formed at a command change (the stops' loads must stay in them), against
    the exact solver fed the same settings and the same stop law after every step."""
    from test_vector import EXACT_RTOL, _exact_replay

    env = _env(**dict(HARD, actuator="ideal"))
    acts = np.clip(np.random.default_rng(3).normal(-0.7, 0.5, (60,) + env.action_space.shape), -1, 1)
    rec, ref, (q, q_ref), info = _exact_replay(env, 5, acts)
    assert info["bump_stop_impacts"] > 0 and info["bump_stop_force_peak"] > 1e3
    assert np.abs(rec - ref).max() <= EXACT_RTOL * np.abs(ref).max()
    assert np.abs(q - q_ref).max() <= EXACT_RTOL * np.abs(q_ref).max()


# --------------------------------------------------------------------------- metrics


def test_static_wheel_loads_carry_the_car():
    t = Task()
    veh, _ = VEHICLE_PRESETS["ice3"]
    weight = (veh.body_mass + 2 * veh.bogie_mass + 4 * veh.axle_mass) * G_ACC
    np.testing.assert_allclose(t.q0, weight / 4, rtol=1e-12)  # symmetric car: a quarter on each axle


def test_wheel_unloading_is_the_smallest_contact_force_over_the_static_load():
    env = _env()
    env.reset(seed=4)
    for _ in range(40):
        *_, info = env.step(_constant(env, 0.0, 0.0))
    q0 = env.task.q0[0]
    assert info["wheel_unloading"] == pytest.approx(1.0 - info["min_contact_force"] / q0, rel=1e-12, abs=1e-12)
    assert 0.0 < info["wheel_unloading"] < 1.0


def test_wb_reward_is_the_wb_weighted_mean_square():
    env = _env(reward_weighting="Wb", w_pitch=0.0, w_stroke=0.0, n_vehicles=1)
    env.reset(seed=6)
    rewards = []
    for _ in range(25):
        _, r, *_, info = env.step(_constant(env, 0.2, 0.3))
        rewards.append(info["reward_acc"])
    _, a = env.recorded_body_acceleration()
    n_sub, a_ref = env.task.n_sub, env.task.config["a_ref"]
    y = sosfilt(ride_comfort.ride_weighting_sos(env.task.fs, "Wb"), a[:, 0])
    expect = [np.sum(y[1 + j * n_sub:1 + (j + 1) * n_sub] ** 2) / n_sub / a_ref ** 2 for j in range(25)]
    np.testing.assert_allclose(rewards, expect, rtol=1e-9)
    assert not np.allclose(y, sosfilt(env._core.sos, a[:, 0]), rtol=1e-3)  # (not the Wk-weighted signal)


def test_line_episode_reports_en12299_comfort():
    env = _env("ttb_env/Line-v1")
    env.reset(seed=0, options={"speed": 90.0})
    term, info = False, {}
    while not term:
        *_, term, _, info = env.step(_constant(env, 0.0, 0.0))
    _, a = env.recorded_body_acceleration()
    assert a.shape[0] / env.task.fs >= 6 * ride_comfort.EN12299_BLOCK
    assert info["nmv_z"] == pytest.approx(max(ride_comfort.n_mv_vertical(a, env.task.fs)), rel=1e-12)
    assert info["cc_z_max"] == pytest.approx(np.max(ride_comfort.cc(a, env.task.fs, "Wb")), rel=1e-12)
    assert 0.0 < info["nmv_z"] < 6.0 and info["cc_z_max"] > 0.0


def test_bad_suspension_settings_are_refused_by_name():
    from ttb_env.params import SuspensionHardware

    for kw, name in ((dict(tau_c=-0.1), "tau_c"), (dict(free_stroke_secondary=0.0), "free_stroke_secondary"),
                     (dict(k_bump_secondary=math.inf), "k_bump_secondary"), (dict(rate_k=True), "rate_k")):
        with pytest.raises(ValueError, match=name):
            SuspensionHardware(**kw)
    for kw, name in ((dict(actuator="fast"), "actuator"), (dict(bump_stops="yes"), "bump_stops"),
                     (dict(suspension_hardware={"tau": 1.0}), "unknown field"),
                     (dict(suspension_hardware=3), "suspension_hardware"), (dict(reward_weighting="Wz"), "reward_weighting")):
        with pytest.raises(ValueError, match=name):
            Task(**kw)


def test_settings_info_is_the_actual_settings_of_the_controlled_elements():
    """The settings in ``info`` (the transition's report ``sinfo``) are the actual ``k, c`` and bump-stop forces
    of the controlled elements, as the physics holds them after the step (with actuator lags, mid-way to the
    commands), for one env and as row ``i`` of all; and after a reset those of the reset."""
    env = _env(actuator="lag", bump_stops=True)
    rng = np.random.default_rng(2)
    core, idx = env._core, np.asarray(env.task.ctrl_idx)
    _, info = env.reset(seed=2)
    for n in range(5):
        if n:
            _, _, _, _, info = env.step(rng.uniform(-1, 1, env.action_space.shape))
        one, all_ = core.settings_info(0), core.settings_info()
        for key, a in zip(("suspension_k", "suspension_c", "bump_stop_force"), (core.P.k, core.P.c, core.P.f_el)):
            assert one[key].shape == (env.task.Nv, env.task.n_ctrl)
            np.testing.assert_array_equal(info[key], a[0][:, idx])
            np.testing.assert_array_equal(one[key], a[0][:, idx])
            np.testing.assert_array_equal(all_[key][0], a[0][:, idx])
    assert len({float(x) for x in one["suspension_k"].ravel()}) > 1  # the cars' and elements' settings differ
    assert not np.array_equal(one["suspension_k"], np.tile(env.vehicle_model.k0[idx], (env.task.Nv, 1)))


