"""Stable-Baselines3 ``VecEnv`` adapter of the natively batched env (SB3 does not accept a
``gymnasium.vector.VectorEnv``)."""

from __future__ import annotations

import numpy as np
from gymnasium.utils import seeding
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from ttb_env.envs.vector import TrainTrackBridgeVectorEnv


_MISSING = object()


def find_wrapper(venv, name: str):
    """The wrapper of class ``name`` in the VecEnv chain from ``venv`` down (``.venv`` links), or None."""
    while venv is not None and type(venv).__name__ != name:
        venv = getattr(venv, "venv", None)
    return venv


class SB3VecEnvAdapter(VecEnv):
    """Stable-Baselines3 ``VecEnv`` over a :class:`TrainTrackBridgeVectorEnv` (or its constructor kwargs).

    SB3 semantics: ``step_wait`` resets finished sub-envs at once, returns the new
    episode's first observation and puts the last one in ``infos[i]["terminal_observation"]``
    (``TimeLimit.truncated`` when truncated and not terminated); ``reset()`` uses the seeds of
    :meth:`seed` (sub-env ``i`` gets ``seed + i``) and the options of ``set_options``.

    Each sub-env's current episode is kept as its replay (:meth:`episodes`): the state of its random
    generator before the episode's draw and the actions since, so that :meth:`replay` puts a fresh
    adapter in the same state bit for bit (a resumed training run, :mod:`agents.resume`).
    """

    def __init__(self, venv: TrainTrackBridgeVectorEnv | None = None, num_envs: int | None = None, **kwargs):
        if venv is None:
            venv = TrainTrackBridgeVectorEnv(num_envs or 1, **kwargs)
        self.venv = venv
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
        self._actions = None
        self.render_mode = None
        N = venv.num_envs
        self._episode_rng = [None] * N          # bit generator state before the episode's draw (None: unknown)
        self._episode_actions = [[] for _ in range(N)]  # float64 actions since the episode's start
        self._replayable = True                 # False once a reset had options (not recorded)

    def _rng_state(self, i):
        rng = self.venv._np_randoms[i]
        return None if rng is None else rng.bit_generator.state

    def reset(self):
        seeds = [None if sd is None else int(sd) for sd in self._seeds]
        opts = self._options[0] if self._options and self._options[0] else None
        for i, sd in enumerate(seeds):
            self._episode_rng[i] = (seeding.np_random(sd)[0].bit_generator.state if sd is not None
                                    else self._rng_state(i))
            self._episode_actions[i] = []
        self._replayable = opts is None
        obs, _ = self.venv.reset(seed=seeds, options=opts)
        self.venv._autoreset[:] = False
        self._reset_seeds()
        self._reset_options()
        return obs

    def episodes(self) -> dict:
        """The replay of every sub-env's current episode: ``rng`` (bit generator states, JSON-able),
        ``seeds`` (the sub-envs' ``np_random_seed``), ``actions`` (a list of ``(n_steps_i, n_act)``
        float64 arrays) and ``obs`` (the current observations).  Raises ``ValueError`` when an episode
        cannot be replayed (an unseeded first reset or reset options)."""
        if not self._replayable or any(r is None for r in self._episode_rng):
            raise ValueError("the training envs cannot be replayed: a reset without a seed or with options")
        n_act = self.venv.single_action_space.shape[0]
        return {"rng": list(self._episode_rng), "seeds": list(self.venv._np_random_seeds),
                "actions": [np.array(a, np.float64).reshape(-1, n_act) for a in self._episode_actions],
                "obs": self.venv.core.obs.copy()}

    def replay(self, episodes: dict) -> np.ndarray:
        """Put the sub-envs in the state that :meth:`episodes` recorded (each episode drawn again from its
        generator state and stepped again with its actions); returns the observations, which must equal
        the recorded ones bit for bit (else ``ValueError``)."""
        venv, N = self.venv, self.num_envs
        rng, actions = episodes["rng"], episodes["actions"]
        if len(rng) != N or len(actions) != N:
            raise ValueError(f"the replay holds {len(rng)} envs, the training env {N}: resume with the same --n-envs")
        for i in range(N):
            g = np.random.Generator(getattr(np.random, rng[i]["bit_generator"])())
            g.bit_generator.state = rng[i]
            venv._np_randoms[i], venv._np_random_seeds[i] = g, episodes["seeds"][i]
            self._episode_rng[i] = rng[i]
            self._episode_actions[i] = list(np.asarray(actions[i], np.float64))
        venv._reset_envs(np.arange(N), [None] * N, None)
        venv._autoreset[:] = False
        venv._held[:] = False
        venv._started = True
        n = np.array([len(a) for a in actions])
        shape = (N,) + venv.single_action_space.shape
        for t in range(int(n.max(initial=0))):
            active = n > t
            a = np.zeros(shape)
            for i in np.flatnonzero(active):
                a[i] = actions[i][t]
            _, done, _ = venv._step_core(a, active)
            if done.any():
                raise ValueError(f"the replay of the training envs ended an episode at its step {t + 1} "
                                 f"(env {int(np.flatnonzero(done)[0])}): not the recorded state")
        obs = venv.core.obs.copy()
        if not np.array_equal(obs, episodes["obs"]):
            raise ValueError("the replay of the training envs reached other observations than recorded")
        self._replayable = True
        return obs

    def step_async(self, actions):
        self._actions = np.asarray(actions)

    def step_wait(self):
        venv = self.venv
        N = self.num_envs
        rew, done, info = venv._step_core(self._actions, np.ones(N, bool))
        act = self.venv.task.actions(self._actions, (N,) + venv.single_action_space.shape)
        for i in range(N):
            self._episode_actions[i].append(act[i].copy())
        obs = venv.core.obs.copy()
        truncated = np.zeros(N, bool)
        infos = _unbatch(info, N)
        idx = np.flatnonzero(done)
        if len(idx):
            for i in idx:
                infos[i]["terminal_observation"] = obs[i].copy()
                infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not done[i])
                self._episode_rng[i] = self._rng_state(i)
                self._episode_actions[i] = []
            venv._reset_envs(idx, [None] * len(idx), None)
            obs[idx] = venv.core.obs[idx]
        return obs, rew.astype(np.float32), done.copy(), infos

    def close(self):
        self.venv.close()

    def _indices(self, indices):
        if indices is None:
            return range(self.num_envs)
        if isinstance(indices, (int, np.integer)):
            return [int(indices)]
        return indices

    def get_attr(self, attr_name, indices=None):
        val = getattr(self.venv, attr_name, _MISSING)
        if val is _MISSING:
            val = getattr(self.venv.task, attr_name)
        out = []
        for i in self._indices(indices):
            if isinstance(val, np.ndarray) and val.shape[:1] == (self.num_envs,):
                out.append(val[i])
            elif isinstance(val, list) and len(val) == self.num_envs:
                out.append(val[i])
            else:
                out.append(val)
        return out

    def set_attr(self, attr_name, value, indices=None):
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name, *method_args, indices=None, **method_kwargs):
        fn = getattr(self.venv, method_name)
        res = fn(*method_args, **method_kwargs)
        return [res for _ in self._indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False for _ in self._indices(indices)]

    def get_images(self):
        return [None for _ in range(self.num_envs)]


def _unbatch(info, N):
    """Dict of arrays with ``_key`` masks -> list of per-env dicts of Python scalars."""
    out = [dict() for _ in range(N)]
    for key, val in info.items():
        if key.startswith("_"):
            continue
        mask = info.get("_" + key)
        lst = val.tolist()
        for i in (range(N) if mask is None else np.flatnonzero(mask)):
            out[i][key] = lst[i]
    return out
