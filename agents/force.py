"""Force commands: the agent asks each damper for a force, the semi-active damper gives what it can (issue 32).

A semi-active damper can only dissipate: its force is ``c v_rel`` with ``c`` in ``[c_min, c_max]`` and
``v_rel`` the stroke rate.  Skyhook asks for the force ``F = c_sky v_b`` (``v_b`` the body's absolute
velocity) and realises it where the damper can; in the env's command, a damping multiple, that is the
nonlinear, sign-switching law ``clip(c_sky v_b / (c0 v_rel))``, which a policy network must learn from noisy
returns.  As a force demand it is linear in the observation, and so is the passive damper (``c0 v_rel``).
This is the *clipped-optimal* realisation of semi-active control (Dyke, Spencer, Sain & Carlson, Smart Mater.
Struct. 5, 1996): the controller computes a desired force, the device follows it where it can dissipate it and
sits at its softest setting elsewhere.

The agent's action ``[u_k, f]`` in ``[-1, 1]^(2 n)`` (``n`` = ``Nv n_ctrl`` controlled elements, the env's
order) gives the env the command ``[u_k, u_c]`` with, for each element,

    F   = c0 v_rel + f F_REF                      desired damper force [N] (compression positive, like v_rel)
    m   = clip(F / (c0 v_rel), c_lo, c_hi)        where F v_rel > 0 (multiple of c0); c_lo where F v_rel <= 0
                                                  (it would put energy in); 1 where v_rel = 0 (no force at any c)
    u_c = to_command(m)

with ``v_rel`` the stroke rate observed at the control instant (the controller's measurement: the same
signal skyhook uses), ``c0`` the element's passive damping and ``c_lo, c_hi`` the env's ``c_range``.
``F_REF`` [N] (:func:`force_scale`) is the force of the passive damper at the stroke-rate scale of the observation
(``c0 RATE_SCALE``, per element).  ``f`` is the force asked for beyond the passive damper's, so that the zero
action is the passive suspension, as the env's zero command is.  The stiffness commands ``u_k`` pass unchanged.

* :func:`force_to_command`: the map, pure (observation, action, layout) -> command;
* :class:`ForceEnv` / ``ForceVecEnv``: the wrappers of a single gymnasium env and of an SB3 ``VecEnv``;
* :class:`ForcePolicy`: a model trained on either, as a policy of the plain env (SB3 ``predict``).

The env is unchanged (its id, reward and metrics): the map is the controller's, computed from what it observes.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import VecEnvWrapper

from agents.baselines import Layout
from ttb_env.envs.observation import multiple_to_command
from ttb_env.io import InputError

#: ``train.py --action``: the env's commands (``setting``) or force demands (``force``, this module)
ACTIONS = ("setting", "force")


def force_scale(layout: Layout) -> np.ndarray:
    """``F_REF`` of each controlled element [N], shape ``(n_ctrl,)``: its passive damping [N s/m] times the
    observation's stroke-rate scale [m/s] (the force that ``f = 1`` asks for)."""
    return layout.c0 * layout.obs.rate_scale


def force_to_command(obs, action, layout: Layout) -> np.ndarray:
    """The env's command ``[u_k, u_c]`` for the force action ``[u_k, f]`` on observation ``obs``.

    ``obs`` ``(n_obs,)`` or ``(n, n_obs)`` (raw, not normalised), ``action`` of shape ``(2 Nv n_ctrl,)`` or
    ``(n, 2 Nv n_ctrl)`` in ``[-1, 1]`` (clipped); returns float32 commands of the action's shape (module
    docstring for the map)."""
    obs = np.asarray(obs, np.float64)
    act = np.clip(np.asarray(action, np.float64), -1.0, 1.0)
    single = act.ndim == 1
    obs, act = np.atleast_2d(obs), np.atleast_2d(act)
    n_el = layout.Nv * layout.n_ctrl
    if act.shape[1] != 2 * n_el:
        raise InputError(f"action shape {np.shape(action)} is invalid: expected (..., {2 * n_el})")
    lo, hi = layout.c_range
    v_rel = obs[:, layout.obs.stroke_rate.reshape(-1)] * layout.obs.rate_scale   # (n, Nv n_ctrl) [m/s]
    c0 = np.tile(layout.c0, layout.Nv)                                             # (Nv n_ctrl,) [N s/m]
    force = c0 * v_rel + act[:, n_el:] * np.tile(force_scale(layout), layout.Nv)   # desired force [N]
    dissipative = force * v_rel > 0.0
    m = np.divide(force, c0 * v_rel, out=np.full_like(force, lo), where=dissipative)
    m[v_rel == 0.0] = 1.0          # no stroke rate, no damper force whatever c: hold the passive setting
    u_c = multiple_to_command(np.clip(m, lo, hi), lo, hi)
    out = np.concatenate([act[:, :n_el], u_c], axis=1).astype(np.float32)
    return out[0] if single else out


def _check_box(space, what: str):
    if not isinstance(space, gym.spaces.Box) or len(space.shape) != 1:
        raise InputError(f"{what} = {space!r} is invalid: a force-command policy needs a 1-d Box")


class ForceEnv(gym.Wrapper):
    """``env`` driven by force actions (module docstring); the observation and reward are ``env``'s."""

    def __init__(self, env):
        super().__init__(env)
        _check_box(env.action_space, "action space")
        self.layout = Layout.from_env(env)
        self._obs = None

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._obs = obs
        return obs, info

    def action(self, action) -> np.ndarray:
        """The command to the inner env for the agent's ``action`` on the current observation."""
        if self._obs is None:
            raise RuntimeError("ForceEnv: call reset() before step()")
        return force_to_command(self._obs, action, self.layout)

    def step(self, action):
        obs, r, term, trunc, info = self.env.step(self.action(action))
        self._obs = obs
        return obs, r, term, trunc, info


class ForceVecEnv(VecEnvWrapper):
    """The force-command wrapper of an SB3 ``VecEnv`` (e.g. :class:`agents.vecenv.SB3VecEnvAdapter`); ``env``: a
    single env of the same id and keywords (its layout).  A sub-env reset by the VecEnv maps its next action on
    the new episode's first observation, which ``step_wait`` returns."""

    def __init__(self, venv, env):
        _check_box(venv.action_space, "action space")
        super().__init__(venv)
        self.layout = Layout.from_env(env)
        self._obs = None

    def reset(self):
        self._obs = self.venv.reset()
        return self._obs

    def step_async(self, actions):
        if self._obs is None:
            raise RuntimeError("ForceVecEnv: call reset() before step()")
        self.venv.step_async(force_to_command(self._obs, np.reshape(actions, (self.num_envs, -1)), self.layout))

    def step_wait(self):
        obs, rew, dones, infos = self.venv.step_wait()
        self._obs = obs
        return obs, rew, dones, infos


class ForcePolicy:
    """A model trained on :class:`ForceEnv` / ``ForceVecEnv`` as a policy of the plain env (SB3 ``predict``:
    ``obs`` ``(n_obs,)`` or ``(n, n_obs)``, raw): the model's force action on ``obs`` (normalised by
    ``vecnorm`` where given), mapped to the env's command on ``obs``.  ``env``: a single env of the
    evaluation's id (the layout)."""

    def __init__(self, model, vecnorm=None, *, env):
        self.model, self.vecnorm = model, vecnorm
        self.layout = Layout.from_env(env)

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        obs = np.asarray(observation)
        x = obs if self.vecnorm is None else self.vecnorm.normalize_obs(np.asarray(obs, np.float32))
        act, state = self.model.predict(x, state=state, episode_start=episode_start, deterministic=deterministic)
        return force_to_command(obs, act, self.layout), state

    def __repr__(self):
        return "ForcePolicy()"
