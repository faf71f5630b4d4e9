"""Snapshots of an env's state: what planners (:mod:`agents.ceiling`) branch from.

:func:`get_state` copies env ``i`` of an :class:`~ttb_env.envs.core.EnvCore` into an :class:`EnvState`;
:func:`set_state` writes one into envs ``idx`` of a core of the same configuration (the single env's core, or
sub-envs of a vector env: N candidate futures of one state in one batched call).  Continuing from a restored
state is the original continuation, bit for bit (``tests/envs/test_snapshot.py``).

What a state holds, by the field lists of :mod:`ttb_env.envs.schema`:

* the env's state fields (:data:`~ttb_env.envs.schema.STATE_AXES`: the physics' ``q, q', q''``, the settings
  and their targets, the vehicle blocks, filters, sums, peaks, counters), the solver's own per-env arrays
  (:meth:`~ttb_env.solver.batched.BatchedCMSSolver.env_state`), the commands and observation;
* the episode's tables (the irregularity splines, :data:`~ttb_env.envs.schema.EPISODE_FIELDS`), copied once per
  episode and shared, read-only, by every state of that episode; a target that already holds them (the same
  episode token) is not written again;
* the records of the past (:data:`~ttb_env.envs.schema.RECORD_FIELDS`: the body and deck accelerations that the
  end-of-episode metrics read), unless ``records=False`` (planning): an env restored without them reports NaN
  for those metrics (Sperling, N_MV, Cc, the EN 1990 peak) at its episode's end;
* the env's random generator (the next episode's draws).

A state is plain data (numpy arrays, the profile, the configuration): it pickles.  It is refused by a core of
another configuration (any key of the id's config, so another id or version too) with an error naming the keys.
"""

from __future__ import annotations

import hashlib
import math
import os
from dataclasses import dataclass

import numpy as np

from .schema import EPISODE_FIELDS, RECORD_FIELDS, STATE_AXES

#: the layout of :class:`EnvState`; a state of another layout is refused
FORMAT = 1


@dataclass(frozen=True, eq=False)
class EpisodeTables:
    """One episode's tables (read-only copies of env ``i``'s rows of :data:`EPISODE_FIELDS`) and its token."""

    token: int
    arrays: dict
    profile: object  # the episode's IrregularityProfile (None: flat)
    speed: float     # [m/s]
    n_steps: int     # control intervals of the episode


@dataclass(frozen=True, eq=False)
class EnvState:
    """The state of one env at the end of a control interval (opaque: read it through an env).

    ``config``: the env's configuration (every key); ``fields``: env ``i``'s block of every state field;
    ``solver``: the solver's own per-env values; ``records``: the records up to now, or None (left out);
    ``python``: the commands ``u_now``, the observation, the generator's state and the episode's end flag."""

    format: int
    digest: str
    config: dict
    tables: EpisodeTables
    fields: dict
    solver: dict
    records: dict | None
    python: dict


def config_digest(config: dict) -> str:
    """A digest of a configuration (every key and value, by ``repr``: floats exactly, lines by their segments)."""
    return hashlib.sha256(repr(sorted(config.items())).encode()).hexdigest()


def new_tokens(n: int) -> np.ndarray:
    """Tokens of ``n`` new episodes (random 63-bit integers, never 0: unique across processes, so that a pickled
    state keeps its meaning; 0 marks an env without an episode)."""
    return np.frombuffer(os.urandom(8 * n), np.int64) & np.int64(2 ** 62 - 1) | np.int64(1)


def _block(axis, n_envs, shape, i):
    """The index of env ``i``'s block in an array of ``shape`` whose env axis is ``axis``: entries
    ``i w .. (i + 1) w`` along it, ``w = shape[axis] // n_envs`` (axis 0: just ``i``)."""
    if axis == 0:
        return i
    w = shape[axis] // n_envs
    return (slice(None),) * axis + (slice(i * w, (i + 1) * w),)


def get_state(core, i: int = 0, records: bool = True, python: dict | None = None) -> EnvState:
    """The state of env ``i`` of ``core``, with its records unless ``records=False``;
    ``python``: the wrapper's own values (the generator's state, the end flag)."""
    core._packed()  # (the views of the current arrays)
    V, N = core.A._views, core.N
    tables = core._episode_tables[i]
    if tables is None or tables.token != core.episode_token[i]:
        arrays = {}
        for name in EPISODE_FIELDS:
            a = np.array(V[name][i])  # (a copy; 0-d for a scalar per env)
            a.flags.writeable = False
            arrays[name] = a
        tables = core._episode_tables[i] = EpisodeTables(int(core.episode_token[i]), arrays,
                                                         core.episode_profiles[i], float(core.speed[i]),
                                                         int(core.n_steps_episode[i]))
    fields = {name: V[name][_block(axis, N, V[name].shape, i)].copy() for name, axis in STATE_AXES.items()}
    solver = {name: a[i].copy() for name, a in core.solver.env_state().items()}
    recs = None
    if records and core.records_valid[i]:
        n = int(min(V["rec_i"][i], V["n_tot"][i]))  # (what is recorded: final_info's records)
        recs = {name: V[name][i, :n].copy() for name in RECORD_FIELDS}
    py = dict(python or {}, u_now=core.u_now[i].copy(), obs=core.obs[i].copy())
    return EnvState(FORMAT, core.config_digest, core.task.config, tables, fields, solver, recs, py)


def check_state(core, state) -> None:
    """Raise ``ValueError`` unless ``state`` is an :class:`EnvState` of ``core``'s configuration."""
    if not isinstance(state, EnvState) or state.format != FORMAT:
        raise ValueError(f"state = {type(state).__name__} is invalid: valid is an EnvState of format {FORMAT} "
                         f"(env.get_state())")
    if state.digest != core.config_digest:
        mine, theirs = core.task.config, state.config
        keys = sorted(k for k in set(mine) | set(theirs) if repr(mine.get(k)) != repr(theirs.get(k)))
        diff = ", ".join(f"{k} = {theirs.get(k)!r} (this env: {mine.get(k)!r})" for k in keys[:6])
        raise ValueError(f"state is invalid for this env: it is of another configuration ({diff}"
                         f"{', ...' if len(keys) > 6 else ''})")


def set_state(core, state: EnvState, idx) -> None:
    """Write ``state`` into envs ``idx`` (ints) of ``core``: each continues as the env the state was taken of."""
    check_state(core, state)
    idx = np.atleast_1d(np.asarray(idx, np.intp))
    if idx.size == 0:
        return
    N = core.N
    if idx.min() < 0 or idx.max() >= N:
        raise ValueError(f"idx = {idx.tolist()!r} is invalid: valid range is [0, {N - 1}]")
    tables = state.tables
    need = tables.arrays["irrC"].shape[0]
    if need > core.solver.irr.C.shape[1]:  # a longer table than this core's: grow it (rebinds: packed again)
        core.solver.irr._grow(need)
        core._checked = False
    n_tot = int(state.fields["n_tot"])  # (the records are at most this long)
    if n_tot > core.E.rec_az.shape[1]:
        core._grow_records(n_tot)
    core._packed()  # (packed again where an array grew)
    V = core.A._views
    new = idx[core.episode_token[idx] != tables.token]
    if len(new):
        for name, a in tables.arrays.items():
            tgt = V[name]
            if tgt.ndim == 1:
                tgt[new] = a
            else:
                m = a.shape[0]
                tgt[new, :m] = a
                tgt[new, m:] = 0.0 if name == "irrC" else a[-1]
        core.episode_token[new] = tables.token
        for e in new:
            core.episode_profiles[e] = tables.profile
            core._episode_tables[e] = tables
        core.speed[new] = tables.speed
        core.n_steps_episode[new] = tables.n_steps
    for name, axis in STATE_AXES.items():
        a, block = V[name], state.fields[name]
        if axis == 0:
            a[idx] = block
        else:
            for e in idx:
                a[_block(axis, N, a.shape, e)] = block
    for name, a in core.solver.env_state().items():
        a[idx] = state.solver[name]
    if state.records is not None:
        for name in RECORD_FIELDS:
            r = state.records[name]
            V[name][idx, :r.shape[0]] = r
    core.records_valid[idx] = state.records is not None
    core.u_now[idx] = state.python["u_now"]
    core.obs[idx] = state.python["obs"]
    core.solver.state_restored()


def override_track(core, idx, x_from: float, x_to: float, tables: EpisodeTables, fade: float):
    """Envs ``idx`` (of one episode, as :func:`set_state` leaves them) ride on ``[x_from, x_to]`` [m] the track of
    ``tables`` (another episode's, on the same grid: the same speed and spectrum) instead of their own, faded in
    over ``fade`` [m] from ``x_from``: ``r = r_own + w (r_other - r_own)``, ``w`` a raised cosine from 0 to 1,
    sampled at the grid's nodes and fitted again by a cubic spline whose value and slope at ``x_from`` are the
    envs' own (a smooth joint: a step in the profile would hit the stiff wheel-rail contact); their own track
    elsewhere.  What a planner that knows the track only up to ``x_from`` rides.  Returns what
    :func:`restore_track` needs to undo it."""
    from scipy.interpolate import CubicSpline

    idx = np.atleast_1d(np.asarray(idx, np.intp))
    core._packed()
    V = core.A._views
    e = int(idx[0])
    if np.any(core.episode_token[idx] != core.episode_token[e]):
        raise ValueError(f"idx = {idx.tolist()!r} is invalid: every env must hold one episode (set_state first)")
    if not (math.isfinite(fade) and fade > 0.0):
        raise ValueError(f"fade = {fade!r} is invalid: valid range is (0, inf) [m]")
    m = int(V["irrn"][e])
    xb, alt_xb = V["irrxb"][e, :m + 1], tables.arrays["irrxb"]
    if alt_xb.shape[0] < m + 1 or not np.array_equal(alt_xb[:m + 1], xb):
        raise ValueError("tables are invalid: their grid is not the envs' (valid: an episode of the same speed "
                         "and spectrum)")
    j0 = int(np.clip(np.searchsorted(xb, x_from, side="right") - 1, 0, m - 1))
    j1 = int(np.clip(np.searchsorted(xb, x_to) + 1, j0 + 1, m))
    C = V["irrC"]
    own, other = C[e, j0:j1].copy(), tables.arrays["irrC"][j0:j1]
    x = xb[j0:j1 + 1]
    h = x[-1] - x[-2]
    ends = lambda c: np.append(c[:, 3], c[-1] @ np.array([h ** 3, h ** 2, h, 1.0]))  # noqa: E731  (node values)
    w = 0.5 - 0.5 * np.cos(np.pi * np.clip((x - x_from) / fade, 0.0, 1.0))
    r = ends(own) + w * (ends(other) - ends(own))
    spline = CubicSpline(x, r, bc_type=((1, own[0, 2]), "not-a-knot"))
    C[idx, j0:j1] = spline.c.T
    return idx, j0, j1, own


def restore_track(core, saved) -> None:
    """Undo :func:`override_track` (``saved``: what it returned)."""
    idx, j0, j1, own = saved
    core.A._views["irrC"][idx, j0:j1] = own
