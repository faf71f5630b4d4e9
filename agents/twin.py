"""A reward relative to a passive twin on the same track (issue 32: a control variate for learners from scratch).

On the line ids the track ahead (not observed) spreads the return of every sample ~50x more than a deviation
from passive moves it (``python -m agents.studies learning-signal``).  :class:`PassiveTwinVecEnv` steps, beside the
training env, a *twin* vector env of the same configuration with the zero (passive) command on the same
episodes (each twin sub-env drawn from the same generator state as its training sub-env at every reset), and
gives the learner

    r'_t = r_t(policy) - beta r_t(passive twin)

with ``beta = 1`` (``passive``) or ``beta`` the regression coefficient of the env's reward on the twin's
(``passive-fit``: ``Cov(r, r_twin) / Var(r_twin)``, running moments over the last ~``1 / FIT_RATE`` vector
steps, 1 until ``FIT_WARMUP`` steps), the variance-minimising coefficient of a control variate: near passive
it is ~1, near skyhook ~0.2 (where the policy's reward is ~5x smaller than passive's and ``beta = 1`` would add
noise instead of removing it).

The twin's reward does not depend on the agent's actions, so every policy's expected return moves by the same
amount on a given episode: the optimal policy is unchanged and the policy gradient stays unbiased, while the
part of the return that the track alone makes (common to both) cancels.  The cost is a second physics step
per env step.  Evaluations and the benchmark use the plain env (its reward and metrics), unchanged.

An env version would carry the same as a config key (e.g. ``reward_baseline="passive"``, default ``"none"``,
the released behaviour) with the twin as a second sub-env of the core; this wrapper is the training-side form.
"""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnvWrapper

from ttb_env.io import InputError

#: ``train.py --reward-baseline``: ``none`` (the env's reward), ``passive`` / ``passive-fit`` (relative to a passive
#: twin) or ``policy`` (relative to a twin that rides the policy's own deterministic action: :class:`PassiveTwinVecEnv`)
REWARD_BASELINES = ("none", "passive", "passive-fit", "policy")
#: ``passive-fit``: weight of each vector step in the running moments of the rewards [-], steps at ``beta = 1``
FIT_RATE = 1e-3
FIT_WARMUP = 100


def check_reward_baseline(value, option: str = "--reward-baseline") -> str:
    """``value`` in lower case if it is one of :data:`REWARD_BASELINES`; else :class:`~ttb_env.io.InputError`."""
    if not isinstance(value, str) or value.lower() not in REWARD_BASELINES:
        raise InputError(f"{option} = {value!r} is invalid: valid values are {list(REWARD_BASELINES)}")
    return value.lower()


class PassiveTwinVecEnv(VecEnvWrapper):
    """The SB3 adapter ``venv`` (:class:`agents.vecenv.SB3VecEnvAdapter`) with its reward made relative to a
    passive twin: ``twin`` is a :class:`~ttb_env.envs.vector.TrainTrackBridgeVectorEnv` of the same
    configuration and number of sub-envs, stepped with zero commands.

    Twin sub-env ``i`` is reset, from the generator state that the adapter recorded before the draw of its
    sub-env ``i``'s episode, whenever that sub-env is reset (so both ride the same track, vehicle and speed).
    A twin episode that ends before its training one (a safety termination of passive) adds 0 from then on.
    ``fit``: ``beta`` fitted (``passive-fit``), else 1.  ``infos[i]["reward_env"]`` holds the env's own reward
    of the step [-], ``infos[i]["reward_beta"]`` the coefficient used.
    """

    def __init__(self, venv, twin, fit: bool = False):
        super().__init__(venv)
        self.fit = bool(fit)
        self.policy = None       # set_policy: the twin rides this policy's deterministic action, else passive
        self._policy_state = None
        self._policy_start = np.ones(venv.num_envs, bool)
        self.beta = 1.0
        self._moments = np.zeros(5)  # running E[r], E[r_twin], E[r r_twin], E[r_twin^2] and the step count
        if twin.num_envs != venv.num_envs:
            raise ValueError(f"twin num_envs = {twin.num_envs!r} is invalid: valid value is {venv.num_envs}")
        self.twin = twin
        self._zero = np.zeros((venv.num_envs,) + twin.single_action_space.shape)
        self._twin_done = np.zeros(venv.num_envs, bool)

    def _adapter(self):
        env = self.venv
        while not hasattr(env, "_episode_rng"):
            env = env.venv
        return env

    def _reset_twin(self, idx):
        """Twin sub-envs ``idx`` start the episodes their training sub-envs have just drawn."""
        ad = self._adapter()
        for i in idx:
            state = ad._episode_rng[i]
            if state is None:
                raise ValueError(f"the training sub-env {i} was reset without a known generator state: "
                                 "the passive twin cannot draw the same episode")
            g = np.random.Generator(getattr(np.random, state["bit_generator"])())
            g.bit_generator.state = state
            self.twin._np_randoms[i], self.twin._np_random_seeds[i] = g, ad.venv._np_random_seeds[i]
        self.twin._reset_envs(np.asarray(idx), [None] * len(idx), None)
        self.twin._autoreset[idx] = False
        self.twin._held[idx] = False
        self.twin._started = True
        self._twin_done[idx] = False
        self._policy_start[idx] = True

    def set_policy(self, policy) -> None:
        """Let the twin ride ``policy`` (an object with SB3's ``predict`` on raw observations of the plain env,
        e.g. the model being trained as :func:`train._policy` gives it) deterministically instead of passive:
        ``r' = r - r_twin`` is then the effect of the exploration noise alone, the track's part cancelled
        (common random numbers).  The twin's reward never depends on the actions the learner samples, so the
        policy gradient stays unbiased."""
        self.policy = policy

    def _twin_actions(self):
        if self.policy is None:
            return self._zero
        act, self._policy_state = self.policy.predict(self.twin.core.obs.copy(), state=self._policy_state,
                                                      episode_start=self._policy_start.copy(), deterministic=True)
        self._policy_start[:] = False
        return np.asarray(act, np.float64).reshape(self._zero.shape)

    def reset(self):
        obs = self.venv.reset()
        self._reset_twin(np.arange(self.num_envs))
        return obs

    def sync(self, n_steps):
        """Put the twin where a run whose training sub-env ``i`` is ``n_steps[i]`` steps into its current
        episode has it (after the adapter's ``replay``, on ``--resume``)."""
        n = np.asarray(n_steps, int)
        self._reset_twin(np.arange(self.num_envs))
        for t in range(int(n.max(initial=0))):
            active = (n > t) & ~self._twin_done
            _, done, _ = self.twin._step_core(self._twin_actions(), active)
            self._twin_done |= done

    def step_wait(self):
        obs, rew, done, infos = self.venv.step_wait()
        active = ~self._twin_done
        r_twin, twin_done, _ = self.twin._step_core(self._twin_actions(), active)
        r_twin = r_twin.astype(rew.dtype)  # the adapter's float32: passive's own reward cancels exactly
        self._twin_done |= twin_done
        if self.fit:
            self._update_beta(rew[active], r_twin[active])
        for i in range(self.num_envs):
            infos[i]["reward_env"] = float(rew[i])
            infos[i]["reward_beta"] = self.beta
        idx = np.flatnonzero(done)
        if len(idx):
            self._reset_twin(idx)
        return obs, (rew - self.beta * r_twin).astype(np.float32), done, infos

    def _update_beta(self, r, r_twin):
        """Running moments of the step's rewards (active twins) and ``beta = Cov(r, r_twin) / Var(r_twin)``."""
        if len(r) == 0:
            return
        m = self._moments
        x = np.array([r.mean(), r_twin.mean(), (r * r_twin).mean(), (r_twin ** 2).mean()])
        m[4] += 1
        w = max(FIT_RATE, 1.0 / m[4])
        m[:4] += w * (x - m[:4])
        var = m[3] - m[1] ** 2
        if m[4] >= FIT_WARMUP and var > 0:
            self.beta = float((m[2] - m[0] * m[1]) / var)

    def close(self):
        self.twin.close()
        self.venv.close()
