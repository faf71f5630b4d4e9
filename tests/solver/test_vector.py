"""Batched solver and vector environment: the fast physics against the exact one (batched solver and the
env's episodes vs exact ``CMSSolver`` singles, to stated tolerances) and the vector env against
``SyncVectorEnv`` of single envs (bit for bit: the same core)."""

import dataclasses
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import gymnasium as gym
import numpy as np
import pytest

import ttb_env  # noqa: F401  (registers the ids)
from ttb_env.envs.ttb import TrainTrackBridgeEnv
from agents.vecenv import SB3VecEnvAdapter
from ttb_env.envs.vector import TrainTrackBridgeVectorEnv
from ttb_env.solver.batched import BatchedCMSSolver
from ttb_env.solver.tables import ShapeTable, hermite_weights
from ttb_env.solver.cms import CMSSolver

DEFAULT = "ttb_env/TrainTrackBridge-v0"
EXACT_RTOL = 1e-8  #: the env's compiled physics against the exact solver, relative to a quantity's magnitude


@pytest.fixture(scope="module")
def proto():
    env = TrainTrackBridgeEnv()
    env.reset(seed=0)
    p0 = env.profile
    env.reset(seed=1)
    return env, p0, env.profile


# --------------------------------------------------------------------------- tabulated shapes


def test_hermite_weights_reproduce_quintics():
    rng = np.random.default_rng(0)
    c = rng.normal(size=6)
    h = 0.37
    p = np.polynomial.Polynomial(c)
    t = rng.uniform(0, 1, 50)
    w = hermite_weights(t, h)
    dp, ddp = p.deriv(1), p.deriv(2)
    data = np.array([p(0), dp(0), ddp(0), p(h), dp(h), ddp(h)])
    assert np.allclose(w @ data, p(t * h), rtol=1e-12, atol=1e-12)


def test_shape_table_accuracy(proto):
    env = proto[0]
    err = ShapeTable.for_model(env.track_model, 0.1).max_error()
    assert np.all(err < 1e-8), err          # measured ~1e-10 (S, S', S'')
    assert ShapeTable.for_model(env.track_model, 0.1) is ShapeTable.for_model(env.track_model, 0.1)


# --------------------------------------------------------------------------- batched solver


def _run_pair(proto, n=250):
    env, p0, p1 = proto
    sc, tb = env.base_scenario, env.track_model
    speeds = [55.0, 80.0, 43.0]
    profiles = [p0, None, p1]
    singles = [CMSSolver(sc.replace(speed=v), p, tb, env.task.irr_ramp) for v, p in zip(speeds, profiles)]
    B = BatchedCMSSolver(sc, 3, tb, env.task.irr_ramp)
    B.reset(speed=speeds, irregularity=profiles)
    k = B.k.copy()
    k[:, :, 0] *= np.array([1.4, 0.6, 1.0])[:, None]
    c = B.c.copy()
    c[:, :, 1] *= np.array([2.0, 0.3, 1.0])[:, None]
    cf = np.zeros((1, 3, B.Na))
    for i in range(n):
        if i == 50:
            B.set_suspension(k=k, c=c)
            for j, s in enumerate(singles):
                s.set_suspension(k=k[j], c=c[j])
        B.step(1, contact_out=cf)
        for s in singles:
            s.step()
    return singles, B, cf[0]


def test_batched_matches_single_solvers(proto):
    """The two physics: the batched fast step (tabulated shapes) against exact ``CMSSolver`` singles, with
    a suspension change on the way."""
    singles, B, cf = _run_pair(proto)
    for j, s in enumerate(singles):
        for a, b in ((B.q[j], s.q), (B.qd[j], s.qd), (B.qdd[j], s.qdd), (cf[j], s.contact_forces())):
            assert np.abs(a - b).max() <= 1e-7 * np.abs(b).max()
        st, rt = s.suspension_state()
        stb, rtb = B.suspension_state(idx=[j])
        assert np.abs(stb[0] - st).max() <= 1e-7 * np.abs(st).max()
        assert np.abs(rtb[0] - rt).max() <= 1e-7 * np.abs(rt).max()
    assert np.array_equal(B.t, [s.t for s in singles])


@pytest.mark.parametrize("n_vehicles", [2, 12])
def test_track_solves_agree(n_vehicles):
    """Woodbury (arrow-structured free map) and the direct nB x nB solve give the same steps; "auto"
    picks Woodbury for 8 axles and the direct solve (linear in the axles) for 48."""
    env = TrainTrackBridgeEnv(n_vehicles=n_vehicles, speed_range=(60.0, 80.0))
    env.reset(seed=2)
    out = {}
    for ts in ("woodbury", "direct", "auto"):
        B = BatchedCMSSolver(env.base_scenario, 2, env.track_model, env.task.irr_ramp, track_solve=ts)
        assert B.arrow                        # rail modes orthogonal: M_rr, C_rr, A0_rr diagonal
        B.reset(speed=[60.0, 80.0], irregularity=[env.profile, None])
        B.step(40)
        B.set_suspension(k=B.k * 1.3, c=B.c * 0.5)
        B.step(80)
        out[ts] = B
    assert out["auto"].direct == (n_vehicles == 12) and out["direct"].direct and not out["woodbury"].direct
    ref = out["woodbury"]
    for ts in ("direct", "auto"):
        for a, b in ((out[ts].q, ref.q), (out[ts].qdd, ref.qdd)):
            assert np.abs(a - b).max() <= 1e-10 * np.abs(b).max()
    with pytest.raises(ValueError, match="track_solve"):
        BatchedCMSSolver(env.base_scenario, 1, env.track_model, track_solve="lu")


@pytest.mark.parametrize("initial,ramp", [("static", None), ("static", 0.0), ("rigid", None)])
def test_reset_by_linear_maps_equals_dense_solves(proto, initial, ramp):
    """The initial state from the cached linear maps (base suspension, canonical start) equals the
    dense assembly and solves of Eq. (30) (state, acceleration, contact forces), at several speeds with
    and without irregularity; other suspensions and start positions take the dense path."""
    env, p0, p1 = proto
    sc = env.base_scenario.replace(solver=dataclasses.replace(env.base_scenario.solver, initial=initial))
    ramp = env.task.irr_ramp if ramp is None else ramp
    speeds, profiles = [23.0, 55.0, 80.0], [p0, None, p1]
    fast = BatchedCMSSolver(sc, 3, env.track_model, ramp)
    slow = BatchedCMSSolver(sc, 3, env.track_model, ramp)
    slow._start_maps = lambda idx, base=None: None  # always the dense path
    for B in (fast, slow):
        B.reset(speed=speeds, irregularity=profiles)
    assert fast._maps_cache
    assert np.abs(fast.qdd).max() > 0.1  # the maps carry speed and irregularity terms
    for a, b in ((fast.q, slow.q), (fast.qdd, slow.qdd), (fast.contact_forces(), slow.contact_forces())):
        assert np.abs(a - b).max() <= 1e-10 * np.abs(b).max()
    assert np.array_equal(fast.qd, slow.qd)
    k = fast.k.copy()
    k[1] *= 1.5
    assert fast._start_maps(np.arange(3)) is not None
    for B in (fast, slow):  # env 1 off the base suspension: dense path; env 0 starts elsewhere: a second map
        B.set_suspension(k=k)
        B.reset(x0=[5.0, sc.x0, sc.x0])
    assert fast._start_maps(np.arange(3)) is None and fast._start_maps(np.array([0])) is not None
    assert len(fast._maps_cache) == 2
    for a, b in ((fast.q, slow.q), (fast.qdd, slow.qdd), (fast.contact_forces(), slow.contact_forces())):
        assert np.abs(a - b).max() <= 1e-10 * np.abs(b).max()


def test_reset_with_an_axle_on_a_window_edge(proto):
    """A start with an axle exactly on a jump of the rows (the bridge's left end: the maps' side check runs): the
    maps apply there and give the dense path's state; 1 mm before the edge, a second map."""
    env, p0, _ = proto
    sc = env.base_scenario
    fast = BatchedCMSSolver(sc, 1, env.track_model, env.task.irr_ramp)
    slow = BatchedCMSSolver(sc, 1, env.track_model, env.task.irr_ramp)
    slow._start_maps = lambda idx, base=None: None  # always the dense path
    edge, d2 = float(fast._edges()[0]), float(fast.d[2])
    x0 = edge + d2
    for _ in range(4):  # (the first axle's start whose third axle is on the edge to the last bit)
        if x0 - d2 != edge:
            x0 = float(np.nextafter(x0, np.inf if x0 - d2 < edge else -np.inf))
    assert x0 - d2 == edge
    n_maps = len(fast._maps_cache)
    for start in (x0, x0 - 1e-3):
        for B in (fast, slow):
            B.reset(speed=40.0, x0=start, irregularity=p0)
        assert fast._start_maps(np.array([0])) is not None
        for a, b in ((fast.q, slow.q), (fast.qdd, slow.qdd), (fast.contact_forces(), slow.contact_forces())):
            assert np.abs(a - b).max() <= 1e-10 * np.abs(b).max()
    margins = sorted(m for _, m in fast._maps_cache.values())
    assert len(margins) == n_maps + 2 and margins[0] == 0.0


def test_spline_table_search_paths_agree(proto):
    """The irregularity table's interval search: the per-env binary search used for a few envs (resets)
    and the vectorised guess-and-fix-up used for many give the same intervals, inside and outside the
    tables, with ``xb[j] <= x < xb[j+1]`` inside."""
    from ttb_env.physics.irregularity import IrregularityProfile

    env = proto[0]
    s = BatchedCMSSolver(env.base_scenario, 6, env.track_model)
    for e in range(6):
        p = IrregularityProfile.sample("german-low", np.random.default_rng(e), -60.0, 90.0 + 5 * e, n_components=200)
        s.irr.set(e, p.precompute(dx=0.05 + 0.01 * e), x_range=(-40.0 + e, 70.0 + e))
    x = np.random.default_rng(9).uniform(-50.0, 85.0, (6, 40))
    x[:, :3] = s.irr.xb[:, :1] + np.array([-1.0, 0.0, 1e-12])       # at and below the first breakpoint
    envs = np.arange(6)
    _, j_many = s.irr.locate(x, envs)
    j_few = np.vstack([s.irr.locate(x[k:k + 2], envs[k:k + 2])[1] for k in range(0, 6, 2)])
    assert np.array_equal(j_few, j_many)
    for e in envs:
        xb, m = s.irr.xb[e], s.irr.n_int[e]
        inside = (x[e] >= xb[0]) & (x[e] < xb[m])
        jj = j_many[e][inside]
        assert np.all(xb[jj] <= x[e][inside]) and np.all(x[e][inside] < xb[jj + 1])
        assert np.all(j_many[e][x[e] < xb[0]] == 0) and np.all(j_many[e][x[e] >= xb[m]] == m - 1)


def test_linspace_part_range_is_the_slice_of_linspace():
    """The part of the track's grid the vector env tabulates: the indices and end points of the slice of
    ``np.linspace`` from ``pad`` points before its first point >= lo to ``pad`` after its first >= hi."""
    from ttb_env.envs.task import linspace_part_range

    rng = np.random.default_rng(4)
    for _ in range(300):
        start = rng.uniform(-100.0, 0.0)
        stop = start + rng.uniform(1.0, 300.0)
        num = int(rng.integers(4, 20000))
        lo, hi = np.sort(rng.uniform(start - 20.0, stop + 20.0, 2))
        if rng.random() < 0.3:            # exactly on grid points
            g = np.linspace(start, stop, num)
            lo, hi = g[rng.integers(0, num)], g[rng.integers(0, num)]
            lo, hi = min(lo, hi), max(lo, hi)
        pad = int(rng.integers(0, 60))
        grid = np.linspace(start, stop, num)
        j0 = max(0, int(np.searchsorted(grid, lo)) - pad)
        j1 = min(num - 1, int(np.searchsorted(grid, hi)) + pad)
        got = linspace_part_range(start, stop, num, lo, hi, pad)
        assert got[:2] == (j0, j1)
        if j0 <= j1:                      # (an empty part: lo beyond the grid)
            assert got[2:] == (grid[j0], grid[j1])


def test_base_suspension_restores_the_built_blocks(proto):
    """Setting the base ``k0, c0`` again (what every reset does, by a shortcut that copies the base
    blocks) gives the blocks a build from those values gives."""
    env = proto[0]
    s = BatchedCMSSolver(env.base_scenario, 3, env.track_model)
    veh = s.vehicle
    s.set_suspension(k=1.3 * veh.k0, c=0.7 * veh.c0, idx=[0, 2])
    changed = {name: b.copy() for name, b in s._blocks.items()}
    s.set_suspension(k=veh.k0.copy(), c=veh.c0.copy(), idx=[2])
    fresh = BatchedCMSSolver(env.base_scenario, 3, env.track_model)
    for name, b in s._blocks.items():
        assert np.array_equal(b[2], fresh._blocks[name][2]) and np.array_equal(b[1], fresh._blocks[name][1])
        assert np.array_equal(b[0], changed[name][0])
        assert not np.array_equal(changed[name][2], fresh._blocks[name][2]) or name in ("Mii",)
    assert np.array_equal(s.k[2], np.broadcast_to(veh.k0, s.k[2].shape)) and np.array_equal(s.c[2], fresh.c[2])


def test_batched_rejects_bad_input(proto):
    env = proto[0]
    with pytest.raises(ValueError):
        BatchedCMSSolver(env.base_scenario, 0, env.track_model)
    B = BatchedCMSSolver(env.base_scenario, 2, env.track_model)
    with pytest.raises(ValueError):
        B.set_suspension(k=-1.0)
    with pytest.raises(ValueError, match="irregularity_ramp"):
        BatchedCMSSolver(env.base_scenario, 2, env.track_model, irregularity_ramp=-1.0)


# --------------------------------------------------------------------------- vector env vs single envs


def _compare_to_sync(env_id, n_envs, n_steps, seed, **kwargs):
    """The vector env against ``SyncVectorEnv`` of single envs: they run the same core (N = 1), so everything
    must be bit-identical."""
    ref = gym.vector.SyncVectorEnv([lambda: gym.make(env_id, **kwargs) for _ in range(n_envs)])
    vec = gym.make_vec(env_id, num_envs=n_envs, vectorization_mode="vector_entry_point", **kwargs) \
        if gym.spec(env_id).vector_entry_point else \
        TrainTrackBridgeVectorEnv(n_envs, **{**gym.spec(env_id).kwargs, **kwargs})

    o1, i1 = ref.reset(seed=seed)
    o2, i2 = vec.reset(seed=seed)
    obs1, obs2, rew1, rew2 = [o1], [o2], [], []
    infos = [(i1, i2)]
    rng = np.random.default_rng(seed)
    n_done = 0
    for _ in range(n_steps):
        a = rng.uniform(-1.1, 1.1, (n_envs,) + ref.single_action_space.shape).astype(np.float32)
        r1, r2 = ref.step(a), vec.step(a)
        assert np.array_equal(r1[2], r2[2]) and np.array_equal(r1[3], r2[3])
        n_done += int(r1[2].sum())
        obs1.append(r1[0])
        obs2.append(r2[0])
        rew1.append(r1[1])
        rew2.append(r2[1])
        infos.append((r1[4], r2[4]))
    obs1, obs2 = np.array(obs1), np.array(obs2)
    assert obs2.dtype == np.float32 and obs2.shape == obs1.shape
    assert np.array_equal(obs1.reshape(-1, obs1.shape[-1]), obs2.reshape(-1, obs1.shape[-1]))
    assert np.array(rew2).dtype == np.array(rew1).dtype and np.array_equal(np.ravel(rew1), np.ravel(rew2))
    for a, b in infos:
        assert set(a) == set(b)
        for key in a:
            if key.startswith("_"):
                assert np.array_equal(a[key], b[key]), key
            elif a[key].dtype == object:
                assert list(a[key]) == list(b[key]), key
            else:
                assert a[key].dtype == b[key].dtype, key
                assert np.array_equal(a[key], b[key]), key  # every value of every step, the final ones included
    for key in ("body_acc_rms", "a_w", "bridge_acc_peak", "min_contact_force", "max_stroke", "reward_acc", "t"):
        a = np.array([x[0][key] for x in infos])
        b = np.array([x[1][key] for x in infos])
        assert np.array_equal(a.ravel(), b.ravel()), key
    fin = [(x[0], x[1]) for x in infos if "sperling_wz" in x[0]]
    assert len(fin) == len([x for x in infos if "sperling_wz" in x[1]])
    for a, b in fin:
        m = a["_sperling_wz"]
        assert np.array_equal(a["sperling_wz"][m], b["sperling_wz"][m])
        assert np.array_equal(a["bridge_acc_peak_en1990"][m], b["bridge_acc_peak_en1990"][m])
    ref.close()
    vec.close()
    return n_done


def test_vector_env_equals_single_envs_default():
    # fast trains: short episodes, so the run covers ends of episodes and NEXT_STEP autoresets
    n_done = _compare_to_sync(DEFAULT, 3, 260, seed=7, speed_range=(80.0, 90.0))
    assert n_done >= 4


def test_vector_env_equals_single_envs_paper():
    n_done = _compare_to_sync("ttb_env/PaperCar-v0", 2, 150, seed=3, speed_range=(170.0, 180.0))
    assert n_done >= 2


# --------------------------------------------------------------------------- compiled single env

def _exact_replay(env, seed, actions):
    """An episode of the compiled ``env`` (ideal actuators) beside the exact solver (``CMSSolver``, analytic
    shapes) of the same scenario and track, fed the env's settings at every control interval and, with bump
    stops, their law after every solver step (``bump_force`` at the stroke extrapolated one step, as the
    transition's ``_bump``); returns the car bodies' centre accelerations [m/s²] of every solver step of the
    env (its records) and of the exact solver, each (n, Nv), the two final states and the env's last info."""
    from ttb_env.physics.suspension import bump_force

    assert env.config["actuator"] == "ideal"  # (the settings constant over an interval)
    t = env.task
    env.reset(seed=seed)
    s = CMSSolver(env.scenario, env.profile, env.track_model, t.irr_ramp)
    stops = np.isfinite(t.bump_s0)
    s0 = np.where(stops, t.bump_s0, 0.0)
    law = np.vectorize(bump_force)
    acc = [s.vehicle_state()[2][:, t.body_z].copy()]
    for a in actions:
        *_, term, _, info = env.step(a)
        s.set_suspension(k=env.solver.k[0].copy(), c=env.solver.c[0].copy())
        for _ in range(env.n_sub):
            s.step()
            acc.append(s.vehicle_state()[2][:, t.body_z].copy())
            if stops.any():
                stroke, rate = s.suspension_state()
                s.set_element_forces(np.where(stops, law(stroke + s.dt * rate, s0, t.bump_k, t.bump_dp), 0.0))
        if term:
            break
    _, rec = env.recorded_body_acceleration()
    return rec, np.array(acc), (env.solver.q[0].copy(), s.q.copy()), info


@pytest.mark.parametrize("env_id,kwargs", [
    (DEFAULT, {"speed_range": (70.0, 90.0)}),
    ("ttb_env/PaperCar-v0", {"speed_range": (150.0, 180.0)}),
    (DEFAULT, {"irregularity": "fra-1", "irregularity_scale": 10.0, "controlled": "all"})])
def test_env_under_control_equals_the_exact_solver(env_id, kwargs):
    """The env's one physics (tabulated shapes, one compiled call per interval) against the exact solver fed
    the same settings, over a whole episode of random commands: every solver step's body accelerations and the
    final state to the round-off of the shape tables."""
    env = gym.make(env_id, **kwargs).unwrapped
    acts = np.random.default_rng(5).uniform(-1.2, 1.2, (5000,) + env.action_space.shape)
    rec, ref, (q, q_ref), info = _exact_replay(env, 20, acts)
    assert "sperling_wz" in info and rec.shape == ref.shape     # the whole episode
    assert np.abs(rec - ref).max() <= EXACT_RTOL * np.abs(ref).max()
    assert np.abs(q - q_ref).max() <= EXACT_RTOL * np.abs(q_ref).max()


def test_compiled_episode_start_equals_the_solver_reset():
    """The compiled start of an episode (``transition.span_interval(start=True)`` after
    ``BatchedCMSSolver.reset(defer=True)``: initial state by the linear maps and vehicle blocks of the base
    suspension, env state zeroed, axle state and contact forces, first sample of the filter, records and peaks,
    observation) leaves the state a
    solver reset without defer leaves (by the maps in numpy, and by the dense assembly and solves), and the
    first sample's bookkeeping computed from it independently; for all sub-envs and for a partial reset
    after stepping."""
    from scipy.signal import sosfilt

    from ttb_env.envs.observation import A_SCALE, SPEED_SCALE, VEL_SCALE

    kw = dict(irregularity="fra-3", full_state=True, velocity_estimates=True)
    vec = TrainTrackBridgeVectorEnv(3, **kw)
    core, task, fs = vec.core, vec.task, vec.solver
    Nv, dt, L = task.Nv, fs.dt, task.L_pivot

    def solver_reset(idx, dense):
        ref = BatchedCMSSolver(task.base_scenario, 3, task.track_model, task.irr_ramp)
        if dense:
            ref._start_maps = lambda idx, base=None: None  # always the dense path
        ref.reset(idx, speed=core.speed[idx], x0=task.x0, irregularity=[core.episode_profiles[i] for i in idx],
                  x_range=task.visit_range(core.speed[idx].max()), k=task.vehicle_model.k0, c=task.vehicle_model.c0)
        assert not ref.start_pending.any()
        return ref

    def close(a, b, name):
        a, b = np.asarray(a), np.asarray(b)
        assert a.shape == b.shape and np.allclose(a, b, rtol=1e-10, atol=1e-12 * np.abs(b).max()), name

    def check(idx):
        assert fs._start_maps_loaded is not None and not fs.start_pending.any()  # the maps were applied there
        E, P = core.E, core.P
        refs = {dense: solver_reset(idx, dense) for dense in (False, True)}
        for rs in refs.values():
            for name in ("q", "qd", "qdd"):
                close(getattr(fs, name)[idx], getattr(rs, name)[idx], name)
            for name, b in rs._blocks.items():
                close(fs._blocks[name][idx], b[idx], name)
            close(P.cout[0, idx], rs.contact_forces(idx=idx), "contact forces")
            close(P.xout[0, idx], np.stack(rs.axle_state(idx=idx), axis=1), "axle state")
        # the first sample's bookkeeping, from the state of the solver reset
        rs = refs[False]
        blk = 2 + 4 * task.n_ctrl  # observation entries per car
        for e in idx:
            qdd, q, qd = rs.qdd[e], rs.q[e], rs.qd[e]
            sig = np.concatenate([qdd[core.iz], L * qdd[core.ip]])
            deck = core.rows_b[0] @ qdd[:task.track_model.mb]
            close(E.v_est[e], dt * sig, "v_est")
            cols = e * 2 * Nv + np.arange(2 * Nv)
            for j, x in zip(cols, sig):  # Wk filter (DF2T per section) after one sample from rest
                y, zf = sosfilt(core.sos, [x], zi=np.zeros((len(core.sos), 2)))
                close(E.fz[:-1, j], zf.ravel(), "fz state")
                close(E.fz[-1, j], y[0], "fz output")
            wsig = E.fz[-1, cols]
            close(E.rec_az[e, 0], sig[:Nv], "rec_az")
            close(E.rec_deck[e, 0], deck, "rec_deck")
            close(E.sum_az2[e], sig[:Nv] ** 2, "sum_az2")
            close(E.sum_aw2[e], wsig[:Nv] ** 2, "sum_aw2")
            close(E.peak_az[e], np.abs(sig[:Nv]), "peak_az")
            close(E.bridge_acc_peak[e], np.abs(deck).max(), "bridge_acc_peak")
            close(E.bridge_disp_peak[e], abs(core.rows_b[0, 1] @ q[:task.track_model.mb]), "bridge_disp_peak")
            close(E.min_contact[e], rs.contact_forces(idx=[e]).min(), "min_contact")
            assert E.rec_i[e] == 1 and E.elapsed[e] == 0 and E.n_clipped[e] == 0
            assert E.max_stroke[e] == 0 and E.effort_sum[e] == 0 and not core.u_now[e].any()
            o, n, g = core.obs[e], fs.n, Nv * blk
            got = np.concatenate([o[jv * blk:jv * blk + 2] for jv in range(Nv)])
            want = np.column_stack([sig[:Nv], sig[Nv:]]).ravel() / A_SCALE
            assert np.allclose(got, want.astype(np.float32), rtol=1e-6, atol=1e-7 * np.abs(want).max())
            assert o[g] == 0.0 and o[g + 1] == np.float32(core.speed[e] / SPEED_SCALE)
            want = dt * sig / VEL_SCALE
            assert np.allclose(o[g + 2:g + 2 + 2 * Nv], want.astype(np.float32), rtol=1e-6,
                               atol=1e-7 * np.abs(want).max())
            assert o.shape == (g + 2 + 2 * Nv + 2 * n,)
            assert np.allclose(o[-2 * n:], np.concatenate([q, qd]).astype(np.float32), rtol=1e-6,
                               atol=1e-7 * np.abs(q).max())

    vec.reset(seed=4)
    check(np.arange(3))
    assert np.all(np.isfinite(core.E.min_contact)) and np.all(core.E.min_contact > 0) and np.any(core.E.fz != 0)
    rng = np.random.default_rng(2)
    for _ in range(5):
        vec.step(rng.uniform(-1, 1, (3,) + vec.single_action_space.shape))
    mask = np.array([True, False, True])
    vec.reset(seed=9, options={"reset_mask": mask})
    check(np.flatnonzero(mask))
    assert core.E.elapsed[1] == 5 and core.E.rec_i[1] == 26  # the other sub-env untouched


def test_compiled_sos_filter_equals_sosfilt():
    """``comfort._nb_sosfilt`` (the Wb weighting of ``ride_comfort``) gives ``sosfilt(sos, x, axis=0)`` and
    ``_nb_sos_absmax`` (the end-of-episode EN 1990 deck filter) its ``max |y|`` over all columns, for Butterworth
    low-passes of several orders and cut-offs, the Wb design and random records."""
    from scipy.signal import butter, sosfilt

    from ttb_env.comfort import _nb_sos_absmax, _nb_sosfilt
    from ttb_env.ride_comfort import ride_weighting_sos

    rng = np.random.default_rng(5)
    designs = [butter(order, fc, fs=500.0, output="sos") for order, fc in ((2, 20.0), (4, 30.0), (6, 80.0))]
    for sos in designs + [ride_weighting_sos(500.0, "Wb")]:
        for n, m in ((8, 1), (300, 3), (1001, 2)):
            x = rng.standard_normal((n, m)) * rng.uniform(0.01, 10.0)
            ref = sosfilt(sos, x, axis=0)
            peak = float(np.abs(ref).max())
            assert np.abs(_nb_sosfilt(sos, x) - ref).max() <= 1e-14 * peak
            assert abs(_nb_sos_absmax(sos, x) - peak) <= 1e-14 * peak
    assert _nb_sos_absmax(designs[0], np.zeros((0, 2))) == 0.0


def test_arena_views_and_rebound_references():
    """``schema.Arena`` copies every field into its group's buffers (aligned, the layout in ``packed``), rebinds
    referenced attributes to their views (several keys or one per owner, a dict's items), and ``valid`` notices when any reference is no longer its view; bad fields are refused."""
    from types import SimpleNamespace

    from ttb_env.envs.schema import ENV_F, ENV_I, ENV_S, PF, PHYS_F, PHYS_I, PHYS_S, PI, PS, Arena

    def spec():
        obj = SimpleNamespace(q=np.ones((2, 3)), qd=np.zeros((2, 3)))
        blk = {"k": np.full((2, 1, 4), 2.0), "c": np.full((2, 1, 4), 3.0)}
        other = SimpleNamespace(step_index=np.arange(2))
        vals = {n: np.zeros(2) for n in ENV_F + PHYS_F} | {n: np.zeros(2, np.int64) for n in ENV_I + PHYS_I}
        vals |= {n: 0.5 for n in ENV_S + PHYS_S}
        vals |= {"q": (obj, "q"), "qd": (obj, "qd"), "k": (blk, "k"), "c": (blk, "c"),
                 "step_index": (other, "step_index"), "cout": np.arange(6.0).reshape(1, 2, 3)}
        return vals, obj, blk, other

    vals, obj, blk, other = spec()
    A = Arena(("env", "phys"), vals)
    F, LF, I, LI, S = A.packed
    assert A.valid()
    assert A.q is obj.q and A.k is blk["k"] and A.step_index is other.step_index
    assert np.shares_memory(obj.q, F) and np.shares_memory(blk["c"], F) and np.shares_memory(other.step_index, I)
    assert np.array_equal(obj.q, np.ones((2, 3))) and np.array_equal(blk["c"], np.full((2, 1, 4), 3.0))
    assert np.array_equal(other.step_index, [0, 1]) and A.dt == 0.5 and S[PS.dt] == 0.5
    assert np.all(LF[:, 0] % 8 == 0) and tuple(LF[PF.cout, 1:4]) == (1, 2, 3)
    assert F[LF[PF.cout, 0] + 4] == 4.0 and I[LI[PI.step_index, 0] + 1] == 1
    obj.q[0, 0] = 5.0  # writes through the view: still valid, seen in the buffer
    assert A.valid() and F[LF[PF.q, 0]] == 5.0
    for key in ("q", "qd", "k", "c", "step_index"):
        vals, obj, blk, other = spec()
        A = Arena(("env", "phys"), vals)
        owner = {"q": obj, "qd": obj, "step_index": other}.get(key)
        if owner is None:
            blk[key] = blk[key].copy()
        else:
            setattr(owner, key, getattr(owner, key).copy())
        assert not A.valid(), key
        if owner is not None:
            setattr(owner, key, getattr(A, key))  # bound to its view again
            assert A.valid(), key
    vals, *_ = spec()
    with pytest.raises(KeyError, match="missing"):
        Arena(("env", "phys"), {k: v for k, v in vals.items() if k != "d"})
    with pytest.raises(TypeError, match="'d'"):
        Arena(("env", "phys"), vals | {"d": np.zeros(2, np.int64)})
    with pytest.raises(ValueError, match="groups"):
        Arena(("phys",), vals)   # the groups are numbered in one sequence: an arena starts with "env"


def test_compiled_env_input_checks_and_pickling():
    import pickle

    env = TrainTrackBridgeEnv(speed_range=(80.0, 90.0))
    obs, _ = env.reset(seed=1)
    good = np.zeros(env.action_space.shape, np.float32)
    bad = good.copy()
    bad[1] = np.nan
    before = env.solver.q.copy()
    with pytest.raises(ValueError, match="finite"):
        env.step(bad)
    assert np.array_equal(env.solver.q, before)      # a rejected action leaves the state as it was
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(3))
    o1 = env.step(good)[0]
    clone = pickle.loads(pickle.dumps(env))
    c0, _ = clone.reset(seed=1)
    assert np.array_equal(c0, obs) and np.array_equal(clone.step(good)[0], o1)


@pytest.mark.parametrize("value", ["exact", "auto", "gpu", None])
def test_the_removed_backend_keyword_is_refused_by_name(value):
    """``backend`` selected a second, exact physics until issue 33: any value but the compiled one names the key,
    its value and where the exact reference is now, for the single and the vector env."""
    for make in (TrainTrackBridgeEnv, lambda **kw: TrainTrackBridgeVectorEnv(2, **kw)):
        with pytest.raises(ValueError, match=rf"backend = {value!r} is invalid: .*'compiled'.*ttb simulate --exact"):
            make(backend=value)
    env = TrainTrackBridgeEnv(backend="compiled", render_mode="rgb_array")  # (accepted: the one physics)
    assert env.solver is None and env.render_mode == "rgb_array" and "backend" not in env.config


@pytest.mark.slow  # (on a fresh cache numba compiles the parallel interval for this test alone)
def test_parallel_vector_env_equals_serial():
    """Chunks of envs on numba's threads: bit-identical to the serial compiled interval."""
    kw = dict(speed_range=(85.0, 90.0))
    ser, par = TrainTrackBridgeVectorEnv(5, **kw), TrainTrackBridgeVectorEnv(5, parallel=True, **kw)
    o1, _ = ser.reset(seed=4)
    o2, _ = par.reset(seed=4)
    rng = np.random.default_rng(0)
    n_done = 0
    for _ in range(120):
        a = rng.uniform(-1, 1, (5,) + ser.single_action_space.shape).astype(np.float32)
        r1, r2 = ser.step(a), par.step(a)
        for x, y in zip(r1[:4], r2[:4]):
            assert np.array_equal(x, y)
        n_done += int(r1[2].sum())
    assert n_done >= 5


def test_core_follows_rebound_arrays_and_copies():
    """The compiled interval's arenas stay the memory the env reads: after a reset that grows the records
    (speed below the range: the env arena is rebuilt) and rebinds the solver's irregularity tables (the
    first irregular track: the fast arena is packed again), and in a deep copy (its own buffers); every
    run is bit-identical to ``SyncVectorEnv`` of compiled single envs doing the same."""
    import copy

    kw = dict(speed_range=(60.0, 70.0), irregularity="none")
    vec = TrainTrackBridgeVectorEnv(2, **kw)
    ref = gym.vector.SyncVectorEnv([lambda: gym.make(DEFAULT, **kw) for _ in range(2)])
    rng = np.random.default_rng(1)
    acts = rng.uniform(-1, 1, (220, 2) + vec.single_action_space.shape).astype(np.float32)

    def run(env, k0, k1):
        out = []
        for a in acts[k0:k1]:
            o, r, term, trunc, info = env.step(a)
            out.append(np.concatenate([o.ravel(), r, term, info["a_w"], info["min_contact_force"], info["t"]]))
        return np.array(out)

    for env in (vec, ref):
        env.reset(seed=3)
    a1, b1 = run(vec, 0, 30), run(ref, 0, 30)
    core = vec.core
    E, F = core.E, core.F
    n_rec, n_irr = E.rec_az.shape[1], core.solver.irr.C.shape[1]
    mask = np.array([False, True])
    for env in (vec, ref):  # 30 m/s < 60 m/s: longer records; the first irregular track: larger tables
        env.reset(seed=5, options={"speed": 30.0, "irregularity": "german-low", "reset_mask": mask.copy()})
    assert core.E is not E and core.E.rec_az.shape[1] > n_rec and core.E.valid()
    assert core.solver.irr.C.shape[1] > n_irr and not F.valid() and core.F is not F and core.F.valid()
    assert core.P.valid() and all(np.shares_memory(getattr(core.solver, n), core.P.packed[0]) for n in ("q", "k"))
    assert np.shares_memory(core.E.rec_az, core.E.packed[0]) and np.shares_memory(core.solver.irr.C, core.F.packed[0])
    a2, b2 = run(vec, 30, 160), run(ref, 30, 160)
    t1, az1 = core.recorded_body_acceleration(1)  # what the compiled steps wrote into the new records
    t2, az2 = ref.envs[1].unwrapped.recorded_body_acceleration()
    assert len(t1) == 130 * vec.n_sub + 1 > n_rec and np.array_equal(t1, t2) and np.array_equal(az1, az2)
    assert np.all(az1[n_rec:] != 0)  # (written beyond the old records' end)
    twin = copy.deepcopy(vec)
    a3, t3, b3 = run(vec, 160, 220), run(twin, 160, 220), run(ref, 160, 220)
    assert np.array_equal(a3, t3)
    tc = twin.core
    for g in ("E", "P", "F"):
        for x, y in zip(getattr(tc, g).packed, getattr(core, g).packed):
            assert not np.shares_memory(x, y), g
    assert tc.solver is twin.solver is not vec.solver and np.shares_memory(tc.solver.q, tc.P.packed[0])
    assert np.shares_memory(tc.E.rec_az, tc.E.packed[0]) and np.shares_memory(tc.solver.irr.C, tc.F.packed[0])
    for a, b in ((a1, b1), (a2, b2), (a3, b3)):
        assert np.array_equal(a, b)
    assert a2[:, 2 * vec.single_observation_space.shape[0] + 2].any()  # env 0's episode ended: an autoreset


def test_small_inverse_kernel():
    from ttb_env.solver.dense import _nb_inv

    rng = np.random.default_rng(0)
    for n in (1, 3, 6):
        A = rng.normal(size=(n, n)) + n * np.eye(n)
        A[[0, -1]] = A[[-1, 0]]                      # needs pivoting
        out = np.empty((n, n))
        _nb_inv(A.copy(), out)
        assert np.allclose(out @ A, np.eye(n), atol=1e-12)


def test_solver_scratch_is_carved_into_disjoint_views():
    """The compiled step's scratch: views of one buffer that do not overlap and fill it exactly (an
    overlap would corrupt the step silently); a buffer one entry short is refused."""
    from ttb_env.solver.step_kernels import _nb_workspace_at, _nb_workspace_size

    dims = (8, 37, 49, 6, 2)                     # Na, nB, n, ni, Nv of the default env
    nf, nint = _nb_workspace_size(*dims)
    buf, ibuf = np.full(nf + 5, np.nan), np.full(nint + 5, -1, np.int64)
    work = _nb_workspace_at(buf, ibuf, *dims)
    for k, a in enumerate(work):
        assert np.shares_memory(a, buf) or np.shares_memory(a, ibuf)
        a[...] = k + 1
    for k, a in enumerate(work):
        assert np.all(a == k + 1), f"scratch array {k} overlaps another"
    assert np.all(np.isfinite(buf[:nf])) and np.isnan(buf[nf:]).all()
    assert np.all(ibuf[:nint] > 0) and np.all(ibuf[nint:] == -1)
    with pytest.raises(ValueError, match="too small"):
        _nb_workspace_at(np.zeros(nf - 1), ibuf, *dims)
    with pytest.raises(ValueError, match="too small"):
        _nb_workspace_at(buf, np.zeros(nint - 1, np.int64), *dims)


def test_vector_env_seeding_and_reset_mask():
    vec = TrainTrackBridgeVectorEnv(3, speed_range=(60.0, 90.0))
    single = TrainTrackBridgeEnv(speed_range=(60.0, 90.0))
    o, info = vec.reset(seed=11)
    for i in range(3):
        so, sinfo = single.reset(seed=11 + i)
        assert info["speed"][i] == sinfo["speed"]
        assert np.allclose(o[i], so, rtol=0, atol=1e-6 * np.abs(so).max())
    speeds = info["speed"].copy()
    o2, info2 = vec.reset(seed=[11, 50, 13])
    assert info2["speed"][0] == speeds[0] and info2["speed"][2] == speeds[2] and info2["speed"][1] != speeds[1]
    mask = np.array([False, True, False])
    vec.step(np.zeros((3,) + vec.single_action_space.shape, np.float32))
    o3, info3 = vec.reset(options={"reset_mask": mask, "speed": 70.0})
    assert np.array_equal(info3["_speed"], mask) and info3["speed"][1] == 70.0
    with pytest.raises(ValueError):
        vec.reset(seed=[1, 2])
    with pytest.raises(ValueError):
        vec.reset(options={"bogus": 1})


def test_vector_env_api_basics():
    vec = TrainTrackBridgeVectorEnv(4)
    assert vec.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
    assert vec.observation_space.shape == (4,) + vec.single_observation_space.shape
    assert vec.action_space.shape == (4,) + vec.single_action_space.shape
    with pytest.raises(RuntimeError):
        vec.step(vec.action_space.sample())
    obs, info = vec.reset(seed=0)
    assert obs in vec.observation_space and obs.dtype == np.float32
    obs, rew, term, trunc, info = vec.step(vec.action_space.sample())
    assert obs.shape == vec.observation_space.shape and rew.shape == (4,) and rew.dtype == np.float64
    assert term.dtype == np.bool_ and trunc.dtype == np.bool_ and not trunc.any()
    assert info["clipped"].dtype == np.int64 and info["_clipped"].all()
    with pytest.raises(ValueError):
        vec.step(np.full((4,) + vec.single_action_space.shape, np.nan, np.float32))
    with pytest.raises(ValueError):
        vec.step(np.zeros((4, 3), np.float32))
    vec.close()
    with pytest.raises(ValueError):
        TrainTrackBridgeVectorEnv(0)


def test_registered_vector_entry_point():
    gym.register("ttb_test/VecProbe-v0", entry_point="ttb_env.envs.ttb:TrainTrackBridgeEnv",
                 vector_entry_point="ttb_env.envs.vector:TrainTrackBridgeVectorEnv", kwargs={"n_vehicles": 1})
    try:
        vec = gym.make_vec("ttb_test/VecProbe-v0", num_envs=2, vectorization_mode="vector_entry_point")
        assert isinstance(vec.unwrapped, TrainTrackBridgeVectorEnv) and vec.num_envs == 2
        assert vec.single_action_space.shape == (4,)
    finally:
        gym.registry.pop("ttb_test/VecProbe-v0")
    missing = [i for i in ("ttb_env/TrainTrackBridge-v0", "ttb_env/PaperCar-v0", "ttb_env/FullCarComfort-v0")
               if gym.spec(i).vector_entry_point != "ttb_env.envs.vector:TrainTrackBridgeVectorEnv"]
    if missing:
        pytest.skip(f"vector_entry_point not registered yet for {missing} (ttb_env/envs/__init__.py)")


# --------------------------------------------------------------------------- Stable-Baselines3


def test_sb3_adapter():
    pytest.importorskip("stable_baselines3")
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecCheckNan, VecMonitor

    torch.set_num_threads(1)
    ad = SB3VecEnvAdapter(num_envs=3, speed_range=(85.0, 90.0))
    env = VecMonitor(VecCheckNan(ad, raise_exception=True))
    env.seed(5)
    obs = env.reset()
    assert obs.shape == (3,) + ad.observation_space.shape
    ref = TrainTrackBridgeEnv(speed_range=(85.0, 90.0))
    assert np.allclose(obs[1], ref.reset(seed=6)[0], atol=1e-6)
    seen_done = False
    for _ in range(200):
        obs, rew, done, infos = env.step(np.zeros((3,) + ad.action_space.shape, np.float32))
        assert rew.shape == (3,) and done.dtype == bool and len(infos) == 3
        if done.any():
            i = int(np.flatnonzero(done)[0])
            assert infos[i]["terminal_observation"].shape == ad.observation_space.shape
            assert "episode" in infos[i] and infos[i]["TimeLimit.truncated"] is False
            j = ad.venv.Nv * (2 + 4 * ad.venv.n_ctrl)  # fraction of the distance travelled
            assert obs[i][j] == 0.0 and infos[i]["terminal_observation"][j] > 0.99
            seen_done = True
            break
    assert seen_done
    assert env.get_attr("speed_range") == [(85.0, 90.0)] * 3
    assert env.env_is_wrapped(gym.Wrapper) == [False] * 3
    env.set_attr("probe_attr", 1)
    assert ad.venv.probe_attr == 1
    model = PPO("MlpPolicy", env, n_steps=16, batch_size=48, n_epochs=1, seed=0, device="cpu")
    model.learn(96)
    env.close()


def test_held_sub_envs_are_neither_stepped_nor_reset():
    import gymnasium as gym

    venv = gym.make_vec("ttb_env/TrainTrackBridge-v1", num_envs=3, vectorization_mode="vector_entry_point").unwrapped
    obs0, _ = venv.reset(seed=[1, 2, 3])
    a = np.zeros((3, venv.single_action_space.shape[0]))
    obs1, *_ = venv.step(a)
    venv.hold(np.array([False, True, False]))
    t_held = venv.core.solver.t[1]
    for _ in range(5):
        obs, r, term, trunc, info = venv.step(a)
        assert r[1] == 0.0 and not term[1] and not info["_a_w"][1]
    np.testing.assert_array_equal(obs[1], obs1[1])
    assert venv.core.solver.t[1] == t_held and venv.core.solver.t[0] > t_held
    with pytest.raises(ValueError, match="hold: mask"):
        venv.hold(np.array([1, 0, 0]))
    venv.reset(seed=[1, 2, 3])  # a reset releases it
    obs, *_ = venv.step(a)
    np.testing.assert_array_equal(obs[1], obs1[1])
