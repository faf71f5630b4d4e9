"""Classical baselines (agents/baselines.py): signs, shapes, estimator, and short real episodes."""

import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

import ttb_env  # noqa: E402,F401
from agents import baselines as bl  # noqa: E402
from agents.baselines import ConstantDamping, Groundhook, Hybrid, Layout, Passive, Skyhook, SkyhookADD  # noqa: E402

ENV_ID = "ttb_env/TrainTrackBridge-v0"


@pytest.fixture(scope="module")
def env():
    e = gym.make(ENV_ID, mr=8)  # the tests read the solver's state (env 0 of its one-env batch)
    yield e
    e.close()


def synthetic(env, az=0.0, ap=0.0, rate=0.0, frac=0.5, n_envs=None):
    """An observation of ``env`` with every car's body acc ``az``, pitch acc × L ``ap`` [m/s²] and
    every controlled element's stroke rate ``rate`` [m/s] (scalar or per element)."""
    lay = Layout.from_env(env)
    iz, ip, _, irate, ipos = lay.obs_index()
    obs = np.zeros(env.observation_space.shape, np.float32)
    obs[iz] = az / lay.obs.a_scale
    obs[ip] = ap / lay.obs.a_scale
    obs[irate] = np.broadcast_to(np.asarray(rate, float) / lay.obs.rate_scale, irate.shape)
    obs[ipos] = frac
    return obs if n_envs is None else np.tile(obs, (n_envs, 1))


def u_c(env, act):
    m = env.unwrapped.Nv * env.unwrapped.n_ctrl
    return np.asarray(act)[..., m:]


def u_k(env, act):
    m = env.unwrapped.Nv * env.unwrapped.n_ctrl
    return np.asarray(act)[..., :m]


def moving_state(env, v_z=0.0, v_p=0.0):
    """Estimator state (1 env) with body bounce velocity ``v_z`` and pitch rate × L ``v_p`` [m/s]."""
    st = np.zeros((1, env.unwrapped.Nv, 4))
    st[:, :, 0], st[:, :, 1] = v_z, v_p
    return st


def test_layout_matches_env(env):
    from ttb_env.envs import observation

    lay = Layout.from_env(env)
    # the controllers read the env's scales (ttb_env/envs/observation.py; tests/envs/test_observation.py), not copies
    assert lay.obs.a_scale == observation.A_SCALE and lay.obs.rate_scale == observation.RATE_SCALE
    assert lay.obs.stroke_scale == env.unwrapped.config["stroke_limit"]
    assert lay.obs.n_obs == env.observation_space.shape[0]
    assert lay.Nv == 2 and lay.n_ctrl == 2 and lay.dt == pytest.approx(0.01)
    np.testing.assert_array_equal(lay.arm, [1.0, -1.0])          # front at +L, rear at -L
    assert lay.on_body.all()
    obs, _ = env.reset(seed=0)
    for _ in range(5):
        obs, *_ = env.step(env.action_space.sample())
    rate = env.unwrapped.solver.suspension_state()[1][0]
    _, _, _, irate, ipos = lay.obs_index()
    np.testing.assert_allclose(obs[irate] * lay.obs.rate_scale, rate[:, env.unwrapped.ctrl_idx], rtol=1e-5,
                               atol=1e-8)
    assert 0.0 < obs[ipos] < 1.0


def test_layout_paper_car_and_primary():
    e = gym.make("ttb_env/PaperCar-v0")
    lay = Layout.from_env(e)
    np.testing.assert_array_equal(lay.arm, [1.0, -1.0])          # suspensions at +-lv/2 = +-L_pivot
    e = gym.make(ENV_ID, mr=8, controlled="all")
    lay = Layout.from_env(e)
    np.testing.assert_array_equal(lay.on_body, [True, True, False, False, False, False])
    pi = Skyhook.from_env(e)
    obs, _ = e.reset(seed=0)
    a, _ = pi.predict(obs)
    assert a.shape == e.action_space.shape
    n = lay.Nv * lay.n_ctrl
    assert np.all(a[n:].reshape(lay.Nv, -1)[:, 2:] == 0.0)          # primary elements stay passive


def test_command_map_roundtrip(env):
    lo, hi = env.unwrapped.c_range
    u = np.linspace(-1, 1, 21)
    m = bl.command_to_multiple(u, lo, hi)
    np.testing.assert_allclose(bl.multiple_to_command(m, lo, hi), u, atol=1e-12)
    # same map as the env
    k, c = env.unwrapped.command_to_setting(np.zeros((2, 2)), np.array([[-1.0, -0.5], [0.5, 1.0]]))
    c0 = env.unwrapped.vehicle_model.c0[0]
    np.testing.assert_allclose(c[:, :2].ravel() / c0, bl.command_to_multiple([-1, -0.5, 0.5, 1], lo, hi))


def test_skyhook_onoff_signs(env):
    pi = Skyhook.from_env(env, variant="onoff", u_on=1.0, u_off=-1.0, u_k=0.0)
    # body moving down (v > 0), suspension compressing (rate > 0): damper can oppose -> max damping
    a, _ = pi.predict(synthetic(env, rate=0.05), state=moving_state(env, v_z=0.1), episode_start=[False])
    np.testing.assert_array_equal(u_c(env, a), 1.0)
    np.testing.assert_array_equal(u_k(env, a), 0.0)
    # extending while the body moves down: the damper would push it down -> min damping
    a, _ = pi.predict(synthetic(env, rate=-0.05), state=moving_state(env, v_z=0.1), episode_start=[False])
    np.testing.assert_array_equal(u_c(env, a), -1.0)
    # body moving up and extending: max again
    a, _ = pi.predict(synthetic(env, rate=-0.05), state=moving_state(env, v_z=-0.1), episode_start=[False])
    np.testing.assert_array_equal(u_c(env, a), 1.0)


def test_skyhook_pitch_sign(env):
    """Nose-down pitch rate: front body point moves down, rear up; both elements compressing."""
    pi = Skyhook.from_env(env, variant="onoff", u_on=1.0, u_off=-1.0, u_k=0.0)
    a, _ = pi.predict(synthetic(env, rate=0.05), state=moving_state(env, v_p=0.1), episode_start=[False])
    np.testing.assert_array_equal(u_c(env, a).reshape(2, 2), [[1.0, -1.0], [1.0, -1.0]])


def test_skyhook_velocity_from_integrated_acc(env):
    """The estimated velocity comes from the observed accelerations: a downward acc makes it positive."""
    pi = Skyhook.from_env(env, variant="onoff", u_on=1.0, u_off=-1.0, u_k=0.0)
    a, st = pi.predict(synthetic(env, az=1.0, rate=0.05), episode_start=[True])
    assert np.all(st[..., 0] == 0.0)                              # reset: at rest
    a, st = pi.predict(synthetic(env, az=1.0, rate=0.05), episode_start=[False])
    assert np.all(st[..., 0] == pytest.approx(0.01))              # trapezoid: dt (1 + 1) / 2
    np.testing.assert_array_equal(u_c(env, a), 1.0)
    a, _ = pi.predict(synthetic(env, az=1.0, rate=-0.05), state=st, episode_start=[False])
    np.testing.assert_array_equal(u_c(env, a), -1.0)


def test_skyhook_continuous(env):
    lay = Layout.from_env(env)
    lo, hi = lay.c_range
    c0 = lay.c0[0]
    pi = Skyhook.from_env(env, variant="continuous", c_sky=1e5, f_c=0.0)  # no leak: v stays 0.02
    # c = c_sky v / v_rel = 1e5 * 0.02 / 0.05 = 4e4 = c0 -> u = 0
    a, _ = pi.predict(synthetic(env, rate=0.05), state=moving_state(env, v_z=0.02), episode_start=[False])
    np.testing.assert_allclose(u_c(env, a), bl.multiple_to_command(1e5 * 0.02 / 0.05 / c0, lo, hi), atol=1e-6)
    np.testing.assert_allclose(u_c(env, a), 0.0, atol=1e-6)
    a, _ = pi.predict(synthetic(env, rate=0.001), state=moving_state(env, v_z=0.1), episode_start=[False])
    np.testing.assert_array_equal(u_c(env, a), 1.0)               # clipped at c_max
    a, _ = pi.predict(synthetic(env, rate=-0.05), state=moving_state(env, v_z=0.1), episode_start=[False])
    np.testing.assert_array_equal(u_c(env, a), -1.0)              # wrong sign: c_min


def test_groundhook_signs(env):
    pi = Groundhook.from_env(env, variant="onoff", u_on=1.0, u_off=-1.0, u_k=0.0)
    # body at rest, compressing: the bogie moves up (v_w = -rate < 0); the damper pushes it down -> on
    a, _ = pi.predict(synthetic(env, rate=0.05), state=moving_state(env), episode_start=[False])
    np.testing.assert_array_equal(u_c(env, a), 1.0)
    # body moving down faster than the compression: the bogie moves down too -> off
    a, _ = pi.predict(synthetic(env, rate=0.05), state=moving_state(env, v_z=0.1), episode_start=[False])
    np.testing.assert_array_equal(u_c(env, a), -1.0)


def test_shapes_single_and_batch(env):
    n = env.action_space.shape[0]
    for cls in (Passive, Skyhook, Groundhook, Hybrid, SkyhookADD, ConstantDamping):
        pi = cls.from_env(env)
        a, s = pi.predict(synthetic(env))
        assert a.shape == (n,) and a.dtype == np.float32
        a, s = pi.predict(synthetic(env, n_envs=3), episode_start=np.ones(3, bool))
        assert a.shape == (3, n)
        assert np.all(np.abs(a) <= 1.0)
    with pytest.raises(ValueError):
        Skyhook.from_env(env).predict(np.zeros(5))


def test_passive_zeros(env):
    pi = Passive.from_env(env)
    a, _ = pi.predict(synthetic(env, az=3.0, rate=0.2))
    np.testing.assert_array_equal(a, 0.0)
    a, _ = pi.predict(synthetic(env, n_envs=4))
    np.testing.assert_array_equal(a, np.zeros((4, env.action_space.shape[0])))


def test_estimator_resets_per_env(env):
    pi = Skyhook.from_env(env)
    obs = synthetic(env, az=1.0, n_envs=2)
    _, st = pi.predict(obs, episode_start=[True, True])
    for _ in range(3):
        _, st = pi.predict(obs, state=st, episode_start=[False, False])
    assert np.all(st[:, :, 0] > 0.02)
    _, st2 = pi.predict(obs, state=st, episode_start=[False, True])
    assert np.all(st2[1, :, 0] == 0.0) and np.all(st2[0, :, 0] > st[0, :, 0])
    # internal copy when state is None; reset() forgets it
    _, st3 = pi.predict(obs, episode_start=[False, False])
    assert np.all(st3[1, :, 0] > 0)
    # auto reset at the first observation of an episode (position fraction 0)
    _, st4 = pi.predict(synthetic(env, az=1.0, frac=0.0, n_envs=2), state=st3, episode_start=[False, False])
    assert np.all(st4[:, :, 0] == 0.0)
    pi.reset()
    _, st5 = pi.predict(obs)
    assert np.all(st5[:, :, 0] == 0.0)


def test_estimator_tracks_true_velocity(env):
    """Pure integration (f_c = 0) reproduces the solver's body-point velocity; the leak stays close."""
    u = env.unwrapped
    ib, ip, _ = u.vehicle_model.bodies[0]
    for f_c, tol in ((0.0, 0.02), (bl.Skyhook(None, None, Layout.from_env(env)).f_c, 0.2)):
        pi = Skyhook.from_env(env, f_c=f_c)
        obs, _ = env.reset(seed=3)
        st, err, ref = None, [], []
        for i in range(80):
            _, st = pi.predict(obs, state=st, episode_start=[i == 0])
            vel = u.solver.vehicle_state()[1][0]
            v_true = vel[:, [ib]] + pi.layout.arm * u.L_pivot * vel[:, [ip]]
            err.append(st[:, 0:1] + pi.layout.arm * st[:, 1:2] - v_true)
            ref.append(v_true)
            obs, *_ = env.step(np.zeros(env.action_space.shape))
        rel = np.sqrt(np.mean(np.square(err))) / np.sqrt(np.mean(np.square(ref)))
        assert rel < tol, (f_c, rel)


def _random_batch(env, seed, accelerations=False):
    """16 synthetic observations with random stroke rates (and body accelerations) and random estimator states."""
    rng = np.random.default_rng(seed)
    obs = synthetic(env, n_envs=16)
    lay = Layout.from_env(env)
    iz, ip, _, irate, _ = lay.obs_index()
    obs[:, irate.ravel()] = rng.normal(0, 0.5, (16, irate.size))
    if accelerations:
        obs[:, iz] = rng.normal(0, 1.0, (16, iz.size))
    return obs, rng.normal(0, 0.05, (16, lay.Nv, 4))


def test_hybrid_limits(env):
    obs, st = _random_batch(env, 0)
    for variant in ("onoff", "continuous"):
        g = dict(variant=variant, c_sky=8e4, c_gnd=3e4, u_on=0.5, u_off=-0.8, f_c=0.1, u_k=-0.5)
        sky, _ = Skyhook.from_env(env, **{k: v for k, v in g.items() if k != "c_gnd"}).predict(
            obs, state=st, episode_start=np.zeros(16, bool))
        gnd, _ = Groundhook.from_env(env, **{k: v for k, v in g.items() if k != "c_sky"}).predict(
            obs, state=st, episode_start=np.zeros(16, bool))
        h1, _ = Hybrid.from_env(env, alpha=1.0, **g).predict(obs, state=st, episode_start=np.zeros(16, bool))
        h0, _ = Hybrid.from_env(env, alpha=0.0, **g).predict(obs, state=st, episode_start=np.zeros(16, bool))
        np.testing.assert_allclose(h1, sky, atol=1e-6)
        np.testing.assert_allclose(h0, gnd, atol=1e-6)
        assert not np.allclose(sky, gnd)


def at_rest_after(env, az, ap=0.0, v_z=0.0, v_p=0.0):
    """Estimator state (1 env) whose next update with observed accelerations ``az``, ``ap`` [m/s²] (and
    ``f_c = 0``) gives the velocities ``v_z``, ``v_p`` [m/s]: the previous accelerations equal the observed ones."""
    dt = Layout.from_env(env).dt
    st = moving_state(env, v_z - dt * az, v_p - dt * ap)
    st[:, :, 2], st[:, :, 3] = az, ap
    return st


def read_back(env, a):
    """An acceleration [m/s²] as the controllers read it from the float32 observation."""
    sc = Layout.from_env(env).obs.a_scale
    return float(np.float32(a / sc)) * sc


def test_sh_add_onoff_switching(env):
    """Savaresi & Spelta's one-sensor law: skyhook's sign test below the crossover (a_b² <= alpha² v_b²), the
    ADD's (a_b v_rel > 0) above it; alpha = 2 pi f_cross."""
    f = 1.0
    alpha = 2 * np.pi * f
    pi = SkyhookADD.from_env(env, variant="onoff", f_cross=f, u_on=1.0, u_off=-1.0, f_c=0.0, u_k=0.0)

    def u(az, rate, v_z, ap=0.0, v_p=0.0):
        a, _ = pi.predict(synthetic(env, az=az, ap=ap, rate=rate), state=at_rest_after(env, az, ap, v_z, v_p),
                          episode_start=[False])
        return u_c(env, a)

    v = 0.1
    # SH regime (|a_b| = 0.9 alpha |v_b|): the velocity's sign decides, whatever the acceleration's
    for az in (0.9 * alpha * v, -0.9 * alpha * v):
        np.testing.assert_array_equal(u(az, 0.05, v), 1.0)       # body down, compressing: on
        np.testing.assert_array_equal(u(az, -0.05, v), -1.0)     # body down, extending: off
        np.testing.assert_array_equal(u(az, -0.05, -v), 1.0)     # body up, extending: on
    # ADD regime (|a_b| = 1.1 alpha |v_b|): the acceleration's sign decides, against the velocity's
    np.testing.assert_array_equal(u(-1.1 * alpha * v, 0.05, v), -1.0)   # skyhook would be on
    np.testing.assert_array_equal(u(-1.1 * alpha * v, -0.05, v), 1.0)   # skyhook would be off
    np.testing.assert_array_equal(u(1.1 * alpha * v, 0.05, v), 1.0)
    # body at rest: any acceleration is above the crossover
    np.testing.assert_array_equal(u(0.3, 0.05, 0.0), 1.0)
    np.testing.assert_array_equal(u(0.3, -0.05, 0.0), -1.0)
    # the body-point acceleration a_z + arm L theta'': nose-down pitch acceleration, body at rest, every element
    # compressing: the front point accelerates down (on), the rear one up (off)
    np.testing.assert_array_equal(u(0.0, 0.05, 0.0, ap=0.5).reshape(2, 2), [[1.0, -1.0], [1.0, -1.0]])
    # the crossover itself belongs to skyhook: a_b² - alpha² v_b² <= 0
    assert pi.regime(np.array(alpha), np.array(1.0)) and pi.regime(np.array(-alpha), np.array(1.0))
    assert not pi.regime(np.array(np.nextafter(alpha, 10.0)), np.array(1.0))
    assert pi.regime(np.array(0.0), np.array(0.0))


def test_sh_add_continuous(env):
    """Continuous variant: skyhook's c_sky v_b / v_rel below the crossover, (c_sky / alpha) a_b / v_rel above it,
    clipped to [c_min, c_max]; c_min where the target force has the wrong sign."""
    lay = Layout.from_env(env)
    lo, hi = lay.c_range
    c0 = lay.c0[0]
    f, c_sky = 1.0, 1e5
    alpha = 2 * np.pi * f
    pi = SkyhookADD.from_env(env, variant="continuous", f_cross=f, c_sky=c_sky, f_c=0.0, u_k=0.0)

    def u(az, rate, v_z):
        a, _ = pi.predict(synthetic(env, az=az, rate=rate), state=at_rest_after(env, az, v_z=v_z),
                          episode_start=[False])
        return u_c(env, a)

    # SH regime: c = c_sky v_b / v_rel = 1e5 * 0.02 / 0.05 = c0 -> u = 0
    np.testing.assert_allclose(u(0.05, 0.05, 0.02), 0.0, atol=1e-6)
    # ADD regime: c = (c_sky / alpha) a_b / v_rel
    az, rate, v_z = 0.4 * alpha * 0.05 * c0 / c_sky, 0.05, 0.001
    a_b = read_back(env, az)
    assert a_b ** 2 > (alpha * v_z) ** 2
    np.testing.assert_allclose(u(az, rate, v_z), bl.multiple_to_command(c_sky / alpha * a_b / rate / c0, lo, hi),
                               atol=1e-6)
    np.testing.assert_array_equal(u(az, -rate, v_z), -1.0)         # wrong sign: c_min
    np.testing.assert_array_equal(u(50 * az, rate, v_z), 1.0)      # clipped at c_max


def test_sh_add_limits(env):
    """Far above every observed frequency (f_cross -> inf) the law is skyhook, on/off and continuous alike."""
    obs, st = _random_batch(env, 1, accelerations=True)
    start = np.zeros(16, bool)
    for g in (dict(variant="onoff", u_on=0.5, u_off=-0.8), dict(variant="continuous", c_sky=8e4)):
        sky, _ = Skyhook.from_env(env, **g).predict(obs, state=st, episode_start=start)
        mixed, _ = SkyhookADD.from_env(env, f_cross=1e9, **g).predict(obs, state=st, episode_start=start)
        np.testing.assert_array_equal(mixed, sky)
        low, _ = SkyhookADD.from_env(env, f_cross=0.5, **g).predict(obs, state=st, episode_start=start)
        assert not np.array_equal(low, sky)
    with pytest.raises(ValueError, match=r"f_cross = 0\.0 is invalid: valid range is \(0, inf\)"):
        SkyhookADD.from_env(env, f_cross=0.0)
    with pytest.raises(ValueError, match="u_on = 2"):
        SkyhookADD.from_env(env, variant="onoff", u_on=2)


@pytest.mark.parametrize("variant", ["onoff", "continuous"])
def test_sh_add_batch_matches_single(env, variant):
    """A batch of observations gives each row's single-observation action and estimator state."""
    rng = np.random.default_rng(2)
    lay = Layout.from_env(env)
    iz, ip, _, irate, _ = lay.obs_index()
    obs = synthetic(env, n_envs=5)
    obs[:, irate.ravel()] = rng.normal(0, 0.5, (5, irate.size))
    obs[:, iz], obs[:, ip] = rng.normal(0, 1.0, (5, iz.size)), rng.normal(0, 1.0, (5, ip.size))
    st = rng.normal(0, 0.05, (5, lay.Nv, 4))
    pi = SkyhookADD.from_env(env, variant=variant, f_cross=1.0)
    batch, st_b = pi.predict(obs, state=st, episode_start=np.zeros(5, bool))
    for i in range(5):
        one, st_1 = pi.predict(obs[i], state=st[i], episode_start=[False])
        np.testing.assert_array_equal(one, batch[i])
        np.testing.assert_array_equal(st_1, st_b[i])
    assert len({tuple(r) for r in batch}) > 1


def test_baselines_by_name(env):
    """Every name of the one table loads, any case, wherever the baselines load (load_policy, the residual's
    bases); sh-add is the tuned mixed skyhook-ADD."""
    from agents.evaluation import load_policy
    from agents.residual import BASES, check_base

    assert set(BASES) == set(bl.NAMES) == set(bl.BASELINES)
    n = env.action_space.shape[0]
    for name in bl.NAMES:
        pi = load_policy(name.upper(), env)
        a, _ = pi.predict(synthetic(env))
        assert a.shape == (n,), name
        assert check_base(name.upper()) == name
    pi = load_policy("sh-add", env)
    assert type(pi) is SkyhookADD and pi.params() == SkyhookADD.from_env(env).params()
    with pytest.raises(KeyError):
        bl.from_name("sh_add", env)


@pytest.mark.parametrize("cls", [Passive, Skyhook, Groundhook, Hybrid, SkyhookADD])
def test_real_episode(env, cls):
    pi = cls.from_env(env)
    obs, _ = env.reset(seed=7)
    st, done, start, n = None, False, True, 0
    while not done:
        a, st = pi.predict(obs, state=st, episode_start=[start])
        start = False
        assert a.shape == env.action_space.shape and np.all(np.isfinite(a)) and np.all(np.abs(a) <= 1.0)
        obs, r, done, trunc, info = env.step(a)
        assert np.isfinite(r)
        n += 1
    assert n > 50 and info["n_clipped"] == 0 and not info["safety_violation"]


def test_evaluate_policy_vecenv():
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.evaluation import evaluate_policy

    venv = make_vec_env(ENV_ID, n_envs=2, seed=5, env_kwargs={"mr": 8})
    pi = Skyhook(venv.observation_space, venv.action_space, Layout.from_env(venv.envs[0]))
    mean, std = evaluate_policy(pi, venv, n_eval_episodes=2, deterministic=True)
    assert np.isfinite(mean) and mean < 0
    venv.close()


@pytest.mark.slow
def test_tuned_skyhook_beats_passive():
    """On two training seeds (never held-out ones) the tuned skyhook gives a higher return and lower a_w."""
    scen = [(0, None), (1, None)]
    p = bl.evaluate(Passive, ENV_ID, scenarios=scen)
    s = bl.evaluate(Skyhook, ENV_ID, scenarios=scen)
    assert all(rs > rp for rs, rp in zip(s.returns, p.returns))
    assert all(a_s < a_p for a_s, a_p in zip(s.a_w, p.a_w))
    # not only the soft spring (u_k = -1): the damping law beats the constant soft suspension ...
    c = bl.evaluate(ConstantDamping, ENV_ID, scenarios=scen, u_c=-1.0, u_k=-1.0)
    assert all(rs > rc for rs, rc in zip(s.returns, c.returns))
    # ... and with the nominal spring (u_k = 0) skyhook damping alone beats passive
    s0 = bl.evaluate(Skyhook, ENV_ID, scenarios=scen, u_k=0.0, c_sky=1e5)
    assert all(rs > rp for rs, rp in zip(s0.returns, p.returns))
    assert all(a_s < a_p for a_s, a_p in zip(s0.a_w, p.a_w))


def test_train_scenarios_exclude_heldout():
    assert all(s < 900 for s, _ in bl.train_scenarios())
    with pytest.raises(ValueError, match="held-out"):
        bl.train_scenarios(seeds=[1000])
    with pytest.raises(ValueError, match="validation"):
        bl.train_scenarios(speed_seeds=[905])


def test_batched_rollout_runs_the_single_env_episodes():
    """rollout_batch over a vector env gives each seed's single-env episode (a stateful baseline on v1)."""
    import gymnasium as gym

    from agents.baselines import Skyhook
    from ttb_env.rollout import rollout, rollout_batch

    env_id, opts, seeds = "ttb_env/Viaduct-v1", {"speed": 80.0}, (1000, 1001, 1002)
    env = gym.make(env_id)
    single = [rollout(env, Skyhook.from_env(env), s, opts) for s in seeds]
    venv = gym.make_vec(env_id, num_envs=len(seeds), vectorization_mode="vector_entry_point")
    batch = rollout_batch(venv, Skyhook.from_env(env), seeds, opts)
    for a, b in zip(single, batch):
        assert a.steps == b.steps and a.terminated == b.terminated
        assert b.ret == pytest.approx(a.ret, rel=1e-12)
        for k in ("a_w", "max_stroke", "nmv_z", "wheel_unloading"):
            assert float(b.info[k]) == pytest.approx(float(a.info[k]), rel=1e-12), k
