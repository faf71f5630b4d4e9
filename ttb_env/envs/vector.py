"""Natively batched vector environment.

:class:`TrainTrackBridgeVectorEnv` runs ``num_envs`` copies of
:class:`~ttb_env.envs.ttb.TrainTrackBridgeEnv` on one :class:`~ttb_env.envs.core.EnvCore` (the
single env's transition over ``N`` envs): same observations, actions, rewards,
``info`` (as a dict of arrays with ``_key`` masks, gymnasium's vector convention), episode logic
and seeding as ``gymnasium.vector.SyncVectorEnv`` over single envs (bit for bit: tested):

* ``reset(seed=s)`` seeds sub-env ``i`` with ``s + i`` (a list seeds each); every
  sub-env draws its speed and irregularity from its own ``np_random`` exactly as a
  single env does, so episode ``k`` of sub-env ``i`` is the single env's episode ``k``;
* autoreset: ``metadata["autoreset_mode"] = AutoresetMode.NEXT_STEP`` (gymnasium 1.x's
  default): the step after a sub-env's episode ended returns that sub-env's reset
  observation and reset info with reward 0, ``terminated = truncated = False``, its
  action ignored;
* ``options={"reset_mask": mask}`` resets only the masked sub-envs.

A non-finite state terminates only that sub-env, as a safety violation (zero observation,
``safety_penalty``).  Registered as the ``vector_entry_point`` of every id, so
``gymnasium.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point")`` builds it;
:class:`agents.vecenv.SB3VecEnvAdapter` exposes it as a Stable-Baselines3 ``VecEnv``.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from .core import EnvCore
from .observation import FINAL_INFO_KEYS, INFO_KEYS
from .schema import O
from .task import Task


class TrainTrackBridgeVectorEnv(gym.vector.VectorEnv):
    """``num_envs`` train–track–bridge suspension-control envs stepped in lock step.

    Parameters
    ----------
    num_envs : int
    render_mode : None
        Rendering is not supported by the batched env (use a single env).
    shape_dx : float
        Node spacing of the tabulated shapes [m].
    parallel : bool
        Spread the envs over numba's threads (``NUMBA_NUM_THREADS``, default one per core) in
        contiguous chunks; results are identical to the serial run.
    **kwargs
        Any key of :func:`ttb_env.envs.config.default_config`, as for the single env.
    """

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, render_mode=None, shape_dx: float = 0.1, parallel: bool = False,
                 **kwargs):
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs = {num_envs!r} is invalid: valid range is [1, inf)")
        if render_mode is not None:
            raise ValueError(f"render_mode = {render_mode!r} is invalid for the vector env: valid value is None")
        self.render_mode = None
        self.task = task = Task(**kwargs)
        self.config = task.config
        self.num_envs = N = int(num_envs)
        self.single_observation_space = task.observation_space
        self.single_action_space = task.action_space
        self.observation_space = batch_space(task.observation_space, N)
        self.action_space = batch_space(task.action_space, N)
        self.spec = None
        self.n_sub, self.Nv, self.n_ctrl, self.ctrl_idx = task.n_sub, task.Nv, task.n_ctrl, task.ctrl_idx
        self.observation_layout = task.observation_layout
        self.core = EnvCore(task, N, parallel=parallel, shape_dx=shape_dx)
        self.solver = self.core.solver
        self._np_randoms = [None] * N
        self._np_random_seeds = [None] * N
        self._autoreset = np.zeros(N, bool)
        self._held = np.zeros(N, bool)  # sub-envs left as they are until their next reset (:meth:`hold`)
        self._started = False
        self.episode_irregularity = [None] * N
        self.episode_profiles = self.core.episode_profiles  # IrregularityProfile of each sub-env's episode (None: flat)
        self.episode_irregularity_seed = np.zeros(N, np.int64)
        self.closed = False

    @property
    def np_random_seed(self):
        return tuple(self._np_random_seeds)

    def _reset_envs(self, idx, seeds, options):
        """Reset sub-envs ``idx`` (seeds: per env or None)."""
        draws = []
        for i, sd in zip(idx, seeds):
            if sd is not None:
                self._np_randoms[i], self._np_random_seeds[i] = seeding.np_random(int(sd))
            elif self._np_randoms[i] is None:
                self._np_randoms[i], self._np_random_seeds[i] = seeding.np_random(None)
            v, irr, irr_seed = draw = self.task.draw_episode(self._np_randoms[i], options)
            self.episode_irregularity[i], self.episode_irregularity_seed[i] = irr, irr_seed
            draws.append(draw)
        self.core.reset(idx, draws)

    # ---------------------------------------------------------------- gymnasium API

    def reset(self, *, seed=None, options=None):
        """Reset every sub-env (or those of ``options["reset_mask"]``); seeds as ``SyncVectorEnv``."""
        N = self.num_envs
        if seed is None:
            seeds = [None] * N
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + i for i in range(N)]
        else:
            seeds = list(seed)
            if len(seeds) != N:
                raise ValueError(f"If seeds are passed as a list the length must match num_envs={N} "
                                 f"but got length={len(seeds)}.")
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        if mask is None:
            mask = np.ones(N, bool)
        else:
            mask = np.asarray(mask)
            if mask.shape != (N,) or mask.dtype != np.bool_ or not mask.any():
                raise ValueError(f"options['reset_mask'] must be a bool array of shape ({N},) with a True value")
        idx = np.flatnonzero(mask)
        self._reset_envs(idx, [seeds[i] for i in idx], options)
        self._autoreset[idx] = False
        self._held[idx] = False
        self._started = True
        return self.core.obs.copy(), self._settings(_masked(self.core.reset_info(), mask))

    def step(self, actions):
        """Step every sub-env; sub-envs whose episode ended at the previous step are reset instead (NEXT_STEP)."""
        if not self._started:
            raise RuntimeError("call reset() before step()")
        N = self.num_envs
        rs = self._autoreset & ~self._held
        active = ~rs & ~self._held
        reward, done, info = self._step_core(actions, active)
        if rs.any():
            idx = np.flatnonzero(rs)
            self._reset_envs(idx, [None] * len(idx), None)
            rinfo = _masked(self.core.reset_info(), rs)
            for key in INFO_KEYS:  # base keys: stepped envs' values and reset envs' values
                info[key] = np.where(rs, rinfo[key], info[key])
                info["_" + key] = info["_" + key] | rs
        self._settings(info)
        terminated = done.copy()
        truncated = np.zeros(N, bool)
        self._autoreset = terminated | truncated
        return self.core.obs.copy(), reward.astype(np.float64), terminated, truncated, info

    def _step_core(self, actions, active):
        """One control interval of the ``active`` sub-envs: ``(reward, done, info)`` (masked to ``active``)."""
        N = self.num_envs
        a = self.task.actions(actions, (N,) + self.single_action_space.shape)
        if not np.all(np.isfinite(a[active])):
            raise ValueError("actions are invalid: every command must be finite, in [-1, 1]")
        # C-contiguous always: numba would otherwise run a non-contiguous ("A" layout) specialisation,
        # whose summation order differs at round-off level (results would depend on the call history)
        out = self.core.step(np.ascontiguousarray(a), np.ascontiguousarray(active))
        reward = np.where(active, out[:, O.reward], 0.0)
        done = (out[:, O.done] > 0.5) & active
        info = self.core.step_info(out)
        info.update(clipped=out[:, O.clipped].astype(np.int64), safety_violation=out[:, O.safety_violation] > 0.5,
                    lift_off=out[:, O.lift_off] > 0.5, over_stroke=out[:, O.over_stroke] > 0.5)
        info = _masked(info, active)
        fin = np.flatnonzero(done)
        if len(fin):
            final = {k: np.zeros(N) for k in FINAL_INFO_KEYS}
            final[FINAL_INFO_KEYS[-1]] = np.full(N, None, dtype=object)
            for i in fin:
                for k, v in zip(FINAL_INFO_KEYS, self.core.final_info(i)):
                    final[k][i] = v
            info.update(_masked(final, done))
        return reward, done, info

    def hold(self, mask):
        """Leave the sub-envs of ``mask`` (bool, (num_envs,)) as they are until their next ``reset``: not stepped
        and not autoreset (their rewards 0, flags False, ``info`` masked out; e.g. episodes of an evaluation that
        have ended while others run on).  Extends the Gymnasium API; other sub-envs are unaffected."""
        mask = np.asarray(mask)
        if mask.shape != (self.num_envs,) or mask.dtype != np.bool_:
            raise ValueError(f"hold: mask must be a bool array of shape ({self.num_envs},), got {mask!r}")
        self._held |= mask

    def get_state(self, i: int = 0, records: bool = True):
        """A snapshot of sub-env ``i`` (as :meth:`TrainTrackBridgeEnv.get_state`)."""
        if not self._started:
            raise RuntimeError("call reset() before get_state()")
        rng = self._np_randoms[i]
        return self.core.get_state(int(i), records, python=dict(
            rng=rng.bit_generator.state, done=bool(self._autoreset[i]), irregularity=self.episode_irregularity[i],
            irregularity_seed=int(self.episode_irregularity_seed[i])))

    def set_state(self, state, idx):
        """Sub-envs ``idx`` (an int or ints) continue from ``state``, a snapshot of a single env (or of a sub-env)
        of the same configuration: N candidate futures of one state in one batched call.  A state whose episode
        had ended is reset at the next step (NEXT_STEP autoreset); held sub-envs among ``idx`` are released.
        Before the first ``reset()``, ``idx`` must name every sub-env."""
        idx = np.atleast_1d(np.asarray(idx, np.intp))
        if not self._started and set(idx.tolist()) != set(range(self.num_envs)):
            raise RuntimeError("call reset() before set_state() of some sub-envs (or set every sub-env)")
        self.core.set_state(state, idx)
        py = state.python
        for i in idx:
            rng = self._np_randoms[i] = np.random.Generator(np.random.PCG64())
            rng.bit_generator.state = py["rng"]
            self.episode_irregularity[i] = py["irregularity"]
        self.episode_irregularity_seed[idx] = py["irregularity_seed"]
        self._autoreset[idx] = py["done"]
        self._held[idx] = False
        self._started = True

    def _settings(self, info):
        """``info`` with every sub-env's actual suspension settings (after any reset), (N, Nv, n_ctrl) each."""
        for k, v in self.core.settings_info().items():
            info[k] = v
            info["_" + k] = np.ones(self.num_envs, bool)
        return info

    def close_extras(self, **kwargs):
        self.solver = None

    def render(self):
        return None


def _masked(info, mask):
    """Add gymnasium's ``_key`` masks; values of unmasked envs are zeroed like ``VectorEnv._add_info``."""
    out = {}
    everyone = bool(mask.all())
    for key, val in info.items():
        val = np.asarray(val)
        if everyone:
            v = val
        elif val.dtype == object:
            v = np.where(mask, val, None).astype(object)
        else:
            v = np.where(mask, val, np.zeros((), val.dtype))
        out[key] = v
        out["_" + key] = mask.copy()
    return out
