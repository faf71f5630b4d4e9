"""Classical suspension controllers for the ``ttb_env`` environments (``docs/baselines.md``).

Every controller has the stable-baselines3 model interface::

    action, state = policy.predict(obs, state=None, episode_start=None, deterministic=True)

for one observation (shape ``(n_obs,)``) or a batch (shape ``(n_envs, n_obs)``), so it drops
into ``stable_baselines3.common.evaluation.evaluate_policy`` and VecEnv loops.  Build them
from an environment so they know its observation / action layout::

    env = gym.make("ttb_env/TrainTrackBridge-v0")
    pi = Skyhook.from_env(env)                      # tuned defaults
    pi = Hybrid.from_env(env, alpha=0.5, c_sky=1e5)

Controllers: :class:`Passive`, :class:`Skyhook`, :class:`Groundhook`, :class:`Hybrid`,
:class:`SkyhookADD` (mixed skyhook–ADD, Savaresi & Spelta 2007) (semi-active damping of the controlled
body-carrying elements, plus a constant stiffness command ``u_k``: the tuned default is ``u_k = -1``, the
softest spring ``k_min``, which the training scenarios favour; ``u_k = 0`` keeps the nominal spring), and the
reference :class:`ConstantDamping`.  Tuned gains and results: ``docs/baselines.md``.  :func:`evaluate` runs a
controller over a list of scenarios, :func:`tune` grid-searches its gains on training scenarios
(``python -m agents.baselines tune``).

Sign convention (the env's): displacements and velocities positive **downwards**; an
element's stroke and stroke rate ``v_rel`` positive in compression, so for a body-to-bogie
element ``v_rel = v_body_point − v_bogie``.  A damper ``c`` pushes the body with
``−c v_rel`` (down positive) and the bogie with ``+c v_rel``.

Estimator state
---------------
The absolute body velocity is not observed: it is estimated by a leaky (high-pass filtered)
trapezoidal integration of the observed body bounce and pitch-at-pivot accelerations.  The
estimator state of every env of a batch, shape ``(n_envs, Nv, 4)`` = ``[v_z, v_p, a_z_prev,
a_p_prev]`` per car, is passed through the SB3 ``state`` argument and return value; when
``state`` is ``None`` the controller's own copy from its previous call is used, so a plain
``a, _ = pi.predict(obs)`` loop works too.  A batch row's estimator is reset to zero (the
env starts in static equilibrium, where every velocity is exactly zero) where
``episode_start`` is true, or — with ``auto_reset=True`` (default) — where the observed
position fraction is exactly 0, which is the first observation of every episode.
"""

from __future__ import annotations

import argparse
import functools
import itertools
import math
import time
from dataclasses import dataclass, field

import numpy as np

from ttb_env.envs.observation import ObservationLayout, command_to_multiple, multiple_to_command, observation_layout
from ttb_env.rollout import rollout
from ttb_env.seeds import check_training_seed, test_seeds

#: Training scenarios: (seed, speed or None = the env's random draw); training seeds only (< 900,
#: :mod:`ttb_env.seeds`).
TRAIN_SEEDS = tuple(range(20))
TRAIN_SPEED_SEEDS = (0, 1, 2, 3, 4)
TRAIN_SPEEDS = (40.0, 65.0, 90.0)
#: held-out episodes of ``python -m agents.baselines evaluate --heldout``: the first 10 test seeds,
#: 1000-1009 (:func:`ttb_env.seeds.test_seeds`; the table of docs/baselines.md)
HELDOUT_EPISODES = 10


def train_scenarios(seeds=TRAIN_SEEDS, speed_seeds=TRAIN_SPEED_SEEDS, speeds=TRAIN_SPEEDS):
    """The training scenarios: ``seeds`` at the env's random speed, plus ``speed_seeds`` at each of ``speeds``
    [m/s]; every seed must be a training seed (< 900; validation and held-out test seeds raise)."""
    out = [(int(s), None) for s in seeds]
    out += [(int(s), float(v)) for v in speeds for s in speed_seeds]
    for s, _ in out:
        check_training_seed(s, "tuning seed")
    return out


# --------------------------------------------------------------------------- layout


@dataclass
class Layout:
    """What a controller needs to know about an env's observation and action vectors.

    Attributes
    ----------
    Nv, n_ctrl : int
        Cars and controlled elements per car.
    dt : float
        Control interval [s] (the estimator's time step).
    arm : ndarray (n_ctrl,)
        Signed distance of each controlled element's attachment ahead of the car-body centre
        as a multiple of ``L_pivot`` (+1 front, −1 rear): the body-point acceleration is
        ``a_z + arm * (L theta'')``.
    on_body : ndarray of bool (n_ctrl,)
        Whether the element carries the car body (primary elements of ``controlled="all"``
        do not: they get the passive command).
    c0 : ndarray (n_ctrl,)
        Passive damping [N s/m] of each controlled element.
    k_range, c_range : (float, float)
        Command bounds as multiples of the passive values.
    L_pivot : float
        Half the bogie-pivot (or suspension) distance [m] that scales the pitch channels.
    obs : ObservationLayout
        The env's observation layout and scales (:func:`ttb_env.envs.observation.observation_layout`,
        read from the env by :meth:`from_env`; without it, the layout of ``Nv`` cars and ``n_ctrl``
        elements with no optional parts): the controllers take every index and scale from it.
    """

    Nv: int
    n_ctrl: int
    dt: float
    arm: np.ndarray
    on_body: np.ndarray
    c0: np.ndarray
    k_range: tuple = (0.5, 1.5)
    c_range: tuple = (0.2, 3.0)
    L_pivot: float = 1.0
    obs: ObservationLayout | None = None

    def __post_init__(self):
        if self.obs is None:  # the env's observation layout without its optional parts
            self.obs = observation_layout(self.Nv, self.n_ctrl)
        elif (self.obs.Nv, self.obs.n_ctrl) != (self.Nv, self.n_ctrl):
            raise ValueError(f"Layout: the observation layout (Nv = {self.obs.Nv}, n_ctrl = {self.obs.n_ctrl}) "
                             f"does not match Nv = {self.Nv}, n_ctrl = {self.n_ctrl}")

    @property
    def per_car(self) -> int:
        return self.obs.per_car

    @property
    def n_obs_min(self) -> int:
        """Observation entries the controllers read (the per-car blocks, position and speed)."""
        return self.Nv * self.per_car + 2

    @property
    def n_act(self) -> int:
        return self.obs.n_act

    @classmethod
    def from_env(cls, env) -> "Layout":
        u = env.unwrapped
        vm = u.vehicle_model
        ib, ip, _ = vm.bodies[0]
        idx = np.asarray(u.ctrl_idx)
        Bz = vm.B[idx, ib]
        Bp = vm.B[idx, ip] if ip is not None else np.zeros(len(idx))
        on_body = Bz != 0
        arm = np.where(on_body, Bp / np.where(on_body, Bz, 1.0) / u.L_pivot, 0.0)
        return cls(Nv=int(u.Nv), n_ctrl=int(u.n_ctrl), dt=float(u.config["control_interval"]),
                   arm=arm.astype(float), on_body=on_body, c0=np.asarray(vm.c0[idx], float),
                   k_range=tuple(u.k_range), c_range=tuple(u.c_range), L_pivot=float(u.L_pivot),
                   obs=env_observation_layout(env))

    def obs_index(self):
        """Observation indices (from the env's layout :attr:`obs`): a_z (Nv,), L theta'' (Nv,), stroke
        (Nv, n_ctrl), stroke rate (Nv, n_ctrl), position."""
        o = self.obs
        return o.a_z, o.pitch, o.stroke, o.stroke_rate, o.position


def env_observation_layout(env) -> ObservationLayout:
    """The observation layout of ``env`` (wrapped or not): ``env.unwrapped.observation_layout`` where the
    env exports it, else :func:`ttb_env.envs.observation.observation_layout` of its ``Nv``, ``n_ctrl``,
    ``velocity_estimates``, ``full_state`` and observation size."""
    u = env.unwrapped
    lay = getattr(u, "observation_layout", None)
    if callable(lay) and not isinstance(lay, ObservationLayout):
        lay = lay()
    if lay is not None:
        return lay
    cfg = u.config
    vel, full = bool(cfg["velocity_estimates"]), bool(cfg["full_state"])
    Nv, n_ctrl = int(u.Nv), int(u.n_ctrl)
    n_state = 0
    if full:  # the solver state [q, q'] fills the rest of the observation
        n_state = (int(u.observation_space.shape[0]) - Nv * (2 + 4 * n_ctrl) - 2 - (2 * Nv if vel else 0)) // 2
    return observation_layout(Nv, n_ctrl, vel, full, n_state, stroke_limit=float(cfg["stroke_limit"]))


# --------------------------------------------------------------------------- base class


class BaselinePolicy:
    """Base class: SB3-style ``predict`` over an env's layout; subclasses implement :meth:`_damping`.

    ``u_k`` (command in [-1, 1]; 0 = nominal ``k0``) is the constant stiffness command of every
    controlled element that carries the car body.
    """

    stateful = False

    def __init__(self, observation_space, action_space, layout: Layout, u_k: float = 0.0):
        self.observation_space = observation_space
        self.action_space = action_space
        self.layout = layout
        if action_space is not None and tuple(action_space.shape) != (layout.n_act,):
            raise ValueError(f"action space shape {action_space.shape} does not match the layout ({layout.n_act},)")
        if observation_space is not None and observation_space.shape[0] < layout.n_obs_min:
            raise ValueError(f"observation space shape {observation_space.shape} is too small for the layout")
        if not -1.0 <= u_k <= 1.0:
            raise ValueError(f"u_k = {u_k!r} is invalid: valid range is [-1, 1]")
        self.u_k = float(u_k)
        self._idx = layout.obs_index()
        self._state = None

    @classmethod
    def from_env(cls, env, **gains):
        """Build the controller for ``env`` (a gymnasium env, wrapped or not) with ``gains`` overriding the defaults."""
        return cls(env.observation_space, env.action_space, Layout.from_env(env), **gains)

    def params(self) -> dict:
        """The controller's gains."""
        return {"u_k": self.u_k}

    def __repr__(self):
        return f"{type(self).__name__}({', '.join(f'{k}={v!r}' for k, v in self.params().items())})"

    # ------------------------------------------------------------ SB3 interface

    def reset(self):
        """Forget the estimator state (the next call starts from rest)."""
        self._state = None

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        """Actions for one observation ``(n_obs,)`` or a batch ``(n_envs, n_obs)``; returns ``(action, state)``.

        ``state``: the estimator state returned by the previous call (``None``: the
        controller's own copy).  ``episode_start``: bool per env; true rows restart the
        estimator.  ``deterministic`` is ignored (the controllers are deterministic).
        """
        obs = np.asarray(observation, dtype=np.float64)
        single = obs.ndim == 1
        obs = np.atleast_2d(obs)
        if obs.ndim != 2 or obs.shape[1] < self.layout.n_obs_min:
            raise ValueError(f"observation shape {np.shape(observation)} is invalid: expected "
                             f"(n_obs,) or (n_envs, n_obs) with n_obs >= {self.layout.n_obs_min}")
        n_envs = obs.shape[0]
        st = self._state if state is None else np.array(state, dtype=np.float64, copy=True)
        if st is not None and single and st.ndim == 2:
            st = st[None]
        if st is None or st.shape != (n_envs, self.layout.Nv, 4):
            st = np.zeros((n_envs, self.layout.Nv, 4))
            fresh = np.ones(n_envs, bool)
        else:
            fresh = np.zeros(n_envs, bool)
        if episode_start is not None:
            fresh |= np.broadcast_to(np.asarray(episode_start, bool).reshape(-1), (n_envs,))
        if getattr(self, "auto_reset", False):
            fresh |= obs[:, self._idx[4]] == 0.0
        act, st = self._act(obs, st, fresh)
        self._state = st
        act = np.clip(act, -1.0, 1.0).astype(np.float32)
        if single:
            return act[0], st[0]
        return act, st

    # ------------------------------------------------------------ internals

    def _act(self, obs, st, fresh):
        lay = self.layout
        m = self._damping(obs, st, fresh)                    # (n_envs, Nv, n_ctrl) multiples of c0
        u_c = multiple_to_command(m, *lay.c_range)
        u_c = np.where(lay.on_body, u_c, 0.0)
        u_k = np.where(lay.on_body, self.u_k, 0.0) * np.ones_like(u_c)
        n = obs.shape[0]
        return np.concatenate([u_k.reshape(n, -1), u_c.reshape(n, -1)], axis=1), st

    def _damping(self, obs, st, fresh):
        return np.ones((obs.shape[0], self.layout.Nv, self.layout.n_ctrl))


class Passive(BaselinePolicy):
    """The nominal suspension: every command 0."""

    def __init__(self, observation_space, action_space, layout: Layout):
        super().__init__(observation_space, action_space, layout, u_k=0.0)

    def params(self):
        return {}

    def _act(self, obs, st, fresh):
        return np.zeros((obs.shape[0], self.layout.n_act)), st


class _HookBase(BaselinePolicy):
    """Shared parts of the skyhook family: the body-velocity estimator and the signals.

    Parameters
    ----------
    f_c : float
        Cut-off [Hz] of the estimator's high-pass (leak): ``v_k = rho v_{k-1} + dt (a_k + a_{k-1}) / 2``,
        ``rho = exp(-2 pi f_c dt)`` — the first-order filter ``1 / (s + 2 pi f_c)`` applied to
        the acceleration.  ``f_c = 0`` is a pure integrator.
    variant : "onoff" or "continuous"
    auto_reset : bool
        Also reset a row's estimator when its observed position fraction is exactly 0.
    """

    stateful = True

    def __init__(self, observation_space, action_space, layout, *, variant="continuous", f_c=0.05, u_k=0.0,
                 auto_reset=True):
        super().__init__(observation_space, action_space, layout, u_k=u_k)
        if variant not in ("onoff", "continuous"):
            raise ValueError(f"variant = {variant!r} is invalid: valid values are 'onoff', 'continuous'")
        if not (math.isfinite(f_c) and f_c >= 0):
            raise ValueError(f"f_c = {f_c!r} is invalid: valid range is [0, inf) [Hz]")
        self.variant = variant
        self.f_c = float(f_c)
        self.auto_reset = bool(auto_reset)
        self.rho = math.exp(-2.0 * math.pi * self.f_c * layout.dt)

    def params(self):
        return {"variant": self.variant, "f_c": self.f_c, "u_k": self.u_k}

    def _estimate(self, obs, st, fresh):
        """Update the estimator (in place) and return (v_body_point, v_rel), each (n_envs, Nv, n_ctrl) [m/s]."""
        iz, ip, _, irate, _ = self._idx
        sc = self.layout.obs
        az = obs[:, iz] * sc.a_scale                          # (n_envs, Nv)
        ap = obs[:, ip] * sc.a_scale
        st[fresh] = 0.0
        st[fresh, :, 2] = az[fresh]
        st[fresh, :, 3] = ap[fresh]
        h = 0.5 * self.layout.dt
        st[:, :, 0] = self.rho * st[:, :, 0] + h * (az + st[:, :, 2])
        st[:, :, 1] = self.rho * st[:, :, 1] + h * (ap + st[:, :, 3])
        st[fresh, :, 0:2] = 0.0                               # static equilibrium: exactly at rest
        st[:, :, 2] = az
        st[:, :, 3] = ap
        v_body = st[:, :, 0:1] + self.layout.arm * st[:, :, 1:2]
        v_rel = obs[:, irate] * sc.rate_scale
        return v_body, v_rel

    # laws, in multiples of c0; each returns (term, active)
    def _sky(self, v_b, v_rel, c_gain):
        on = v_b * v_rel > 0.0
        ratio = np.divide(v_b, v_rel, out=np.zeros_like(v_b), where=v_rel != 0.0)
        return np.where(on, c_gain / self.layout.c0 * ratio, 0.0), on

    def _gnd(self, v_w, v_rel, c_gain):
        on = v_w * v_rel < 0.0
        ratio = np.divide(-v_w, v_rel, out=np.zeros_like(v_w), where=v_rel != 0.0)
        return np.where(on, c_gain / self.layout.c0 * ratio, 0.0), on

    def _bounds(self):
        lo, hi = self.layout.c_range
        return lo, hi


class Skyhook(_HookBase):
    """Semi-active skyhook damping of the body-carrying controlled elements.

    ``v_b`` = estimated absolute (downward) velocity of the body point above the element,
    ``v_rel`` = stroke rate.  The damper can push the body against its motion when
    ``v_b v_rel > 0``:

    * ``variant="onoff"``: ``c = c_on`` there, else ``c_off`` (commands ``u_on``, ``u_off``);
    * ``variant="continuous"``: ``c = clip(c_sky v_b / v_rel, c_min, c_max)`` there, else ``c_min``.

    Gains: ``c_sky`` [N s/m] (continuous), ``u_on``, ``u_off`` [-] (on/off commands), ``f_c`` [Hz],
    ``u_k`` [-].  Tuned defaults (training scenarios, docs/baselines.md): continuous,
    ``c_sky = 7e4``, ``f_c = 0.05``, ``u_k = -1``; on/off ``u_on = -0.9``, ``u_off = -1``.
    """

    def __init__(self, observation_space, action_space, layout, *, variant="continuous", c_sky=7.0e4, u_on=-0.9,
                 u_off=-1.0, f_c=0.05, u_k=-1.0, auto_reset=True):
        super().__init__(observation_space, action_space, layout, variant=variant, f_c=f_c, u_k=u_k,
                         auto_reset=auto_reset)
        self.c_sky, self.u_on, self.u_off = float(c_sky), float(u_on), float(u_off)

    def params(self):
        g = {"c_sky": self.c_sky} if self.variant == "continuous" else {"u_on": self.u_on, "u_off": self.u_off}
        return {**super().params(), **g}

    def _damping(self, obs, st, fresh):
        v_b, v_rel = self._estimate(obs, st, fresh)
        lo, hi = self._bounds()
        if self.variant == "onoff":
            on = v_b * v_rel > 0.0
            m_on, m_off = command_to_multiple([self.u_on, self.u_off], lo, hi)
            return np.where(on, m_on, m_off)
        term, _ = self._sky(v_b, v_rel, self.c_sky)
        return np.clip(term, lo, hi)


class Groundhook(_HookBase):
    """Semi-active groundhook damping: damp the bogie's (unsprung side's) absolute motion.

    The bogie velocity is estimated as ``v_w = v_b − v_rel`` (exact kinematics of the
    body–bogie element, with the estimated body-point velocity ``v_b``).  The damper pushes
    the bogie (``+c v_rel``) against its motion when ``v_w v_rel < 0``:

    * ``variant="onoff"``: ``c = c_on`` there, else ``c_off``;
    * ``variant="continuous"``: ``c = clip(−c_gnd v_w / v_rel, c_min, c_max)`` there, else ``c_min``.

    Gains: ``c_gnd`` [N s/m], ``u_on``, ``u_off`` [-], ``f_c`` [Hz], ``u_k`` [-].  Tuned defaults:
    continuous, ``c_gnd = 1e4`` (the smallest value of the grid: on a comfort reward groundhook
    tends to constant ``c_min``), ``f_c = 0.05``, ``u_k = -1``; on/off ``u_on = -0.5``, ``u_off = -1``.
    """

    def __init__(self, observation_space, action_space, layout, *, variant="continuous", c_gnd=1.0e4, u_on=-0.5,
                 u_off=-1.0, f_c=0.05, u_k=-1.0, auto_reset=True):
        super().__init__(observation_space, action_space, layout, variant=variant, f_c=f_c, u_k=u_k,
                         auto_reset=auto_reset)
        self.c_gnd, self.u_on, self.u_off = float(c_gnd), float(u_on), float(u_off)

    def params(self):
        g = {"c_gnd": self.c_gnd} if self.variant == "continuous" else {"u_on": self.u_on, "u_off": self.u_off}
        return {**super().params(), **g}

    def _damping(self, obs, st, fresh):
        v_b, v_rel = self._estimate(obs, st, fresh)
        v_w = v_b - v_rel
        lo, hi = self._bounds()
        if self.variant == "onoff":
            on = v_w * v_rel < 0.0
            m_on, m_off = command_to_multiple([self.u_on, self.u_off], lo, hi)
            return np.where(on, m_on, m_off)
        term, _ = self._gnd(v_w, v_rel, self.c_gnd)
        return np.clip(term, lo, hi)


class Hybrid(_HookBase):
    """Hybrid skyhook–groundhook (Ahmadian): blend ``alpha`` in [0, 1] of the two laws' damping.

    * ``variant="onoff"``: ``c = c_off + (c_on − c_off) (alpha [v_b v_rel > 0] + (1 − alpha) [v_w v_rel < 0])``;
    * ``variant="continuous"``: ``c = clip(alpha s_sky + (1 − alpha) s_gnd, c_min, c_max)`` with
      ``s_sky = c_sky v_b / v_rel`` where ``v_b v_rel > 0`` (else 0) and ``s_gnd = −c_gnd v_w / v_rel``
      where ``v_w v_rel < 0`` (else 0).

    ``alpha = 1`` is :class:`Skyhook`, ``alpha = 0`` :class:`Groundhook` with the same gains.
    Gains: ``alpha`` [-], ``c_sky``, ``c_gnd`` [N s/m], ``u_on``, ``u_off`` [-], ``f_c`` [Hz], ``u_k`` [-].
    Tuned defaults: continuous, ``alpha = 0.9``, ``c_sky = 7e4``, ``c_gnd = 1e4``, ``f_c = 0.05``,
    ``u_k = -1`` (as good as pure skyhook, ``alpha = 1``).
    """

    def __init__(self, observation_space, action_space, layout, *, variant="continuous", alpha=0.9, c_sky=7.0e4,
                 c_gnd=1.0e4, u_on=-0.9, u_off=-1.0, f_c=0.05, u_k=-1.0, auto_reset=True):
        super().__init__(observation_space, action_space, layout, variant=variant, f_c=f_c, u_k=u_k,
                         auto_reset=auto_reset)
        if not 0.0 <= alpha <= 1.0:
            raise ValueError(f"alpha = {alpha!r} is invalid: valid range is [0, 1]")
        self.alpha = float(alpha)
        self.c_sky, self.c_gnd, self.u_on, self.u_off = float(c_sky), float(c_gnd), float(u_on), float(u_off)

    def params(self):
        g = ({"c_sky": self.c_sky, "c_gnd": self.c_gnd} if self.variant == "continuous"
             else {"u_on": self.u_on, "u_off": self.u_off})
        return {**super().params(), "alpha": self.alpha, **g}

    def _damping(self, obs, st, fresh):
        v_b, v_rel = self._estimate(obs, st, fresh)
        v_w = v_b - v_rel
        lo, hi = self._bounds()
        a = self.alpha
        if self.variant == "onoff":
            m_on, m_off = command_to_multiple([self.u_on, self.u_off], lo, hi)
            w = a * (v_b * v_rel > 0.0) + (1.0 - a) * (v_w * v_rel < 0.0)
            return m_off + (m_on - m_off) * w
        t_sky, _ = self._sky(v_b, v_rel, self.c_sky)
        t_gnd, _ = self._gnd(v_w, v_rel, self.c_gnd)
        return np.clip(a * t_sky + (1.0 - a) * t_gnd, lo, hi)


class SkyhookADD(_HookBase):
    """Mixed skyhook–ADD (Savaresi & Spelta, "Mixed Sky-Hook and ADD: approaching the filtering limits of a
    semi-active suspension", ASME J. Dyn. Sys. Meas. Control 129(4), 2007), one-sensor version.

    With ``v_b`` the estimated body-point velocity [m/s], ``a_b = a_z + arm L theta''`` the observed
    body-point acceleration [m/s²] and ``v_rel`` the stroke rate [m/s], each element follows

    * skyhook (SH) where ``a_b² − alpha² v_b² <= 0``: the damper can oppose the body's velocity when
      ``v_b v_rel > 0``;
    * the acceleration-driven damper (ADD) elsewhere: the damper can oppose the body's acceleration
      when ``a_b v_rel > 0``;

    with ``alpha = 2 pi f_cross`` [rad/s]: SH below the crossover frequency ``f_cross`` [Hz] (near the
    body's resonance), ADD above it.  Both conditions keep their products' signs in the env's convention
    (everything positive downwards, ``v_rel`` positive in compression, the body pushed with ``−c v_rel``).

    * ``variant="onoff"`` (the paper's law): ``c = c_on`` (command ``u_on``) where the active law's
      condition holds, else ``c_off`` (``u_off``);
    * ``variant="continuous"`` (this module's extension): the target body force is skyhook's
      ``c_sky v_b`` in the SH regime and ``(c_sky / alpha) a_b`` in the ADD regime (equal magnitudes on the
      crossover, ``|a_b| = alpha |v_b|``); ``c = clip(target / v_rel, c_min, c_max)`` where
      ``target v_rel > 0``, else ``c_min``.  Where every element is in the SH regime it is
      :class:`Skyhook`'s continuous law with the same ``c_sky``.

    Gains: ``f_cross`` [Hz], ``c_sky`` [N s/m] (continuous), ``u_on``, ``u_off`` [-] (on/off), ``f_c`` [Hz],
    ``u_k`` [-].  Tuned defaults (training scenarios of ``ttb_env/Line-v1``, by mean return as skyhook's;
    docs/baselines.md): continuous, ``f_cross = 1`` Hz, ``c_sky = 7e4`` (skyhook's), ``f_c = 0.05``, ``u_k = -1``;
    on/off ``u_on = 0``, ``u_off = -1``.
    """

    def __init__(self, observation_space, action_space, layout, *, variant="continuous", f_cross=1.0, c_sky=7.0e4,
                 u_on=0.0, u_off=-1.0, f_c=0.05, u_k=-1.0, auto_reset=True):
        super().__init__(observation_space, action_space, layout, variant=variant, f_c=f_c, u_k=u_k,
                         auto_reset=auto_reset)
        if not (math.isfinite(f_cross) and f_cross > 0):
            raise ValueError(f"f_cross = {f_cross!r} is invalid: valid range is (0, inf) [Hz]")
        if not (math.isfinite(c_sky) and c_sky >= 0):
            raise ValueError(f"c_sky = {c_sky!r} is invalid: valid range is [0, inf) [N s/m]")
        for name, u in (("u_on", u_on), ("u_off", u_off)):
            if not -1.0 <= u <= 1.0:
                raise ValueError(f"{name} = {u!r} is invalid: valid range is [-1, 1]")
        self.f_cross, self.c_sky, self.u_on, self.u_off = float(f_cross), float(c_sky), float(u_on), float(u_off)
        self.alpha = 2.0 * math.pi * self.f_cross

    def params(self):
        g = {"c_sky": self.c_sky} if self.variant == "continuous" else {"u_on": self.u_on, "u_off": self.u_off}
        return {**super().params(), "f_cross": self.f_cross, **g}

    def body_acceleration(self, obs):
        """The observed body-point acceleration above each element, ``a_z + arm L theta''`` [m/s²],
        shape (n_envs, Nv, n_ctrl)."""
        iz, ip = self._idx[0], self._idx[1]
        sc = self.layout.obs
        return (obs[:, iz] * sc.a_scale)[:, :, None] + self.layout.arm * (obs[:, ip] * sc.a_scale)[:, :, None]

    def regime(self, a_b, v_b):
        """True where skyhook acts (``a_b² − alpha² v_b² <= 0``), False where ADD does."""
        return a_b * a_b - self.alpha * self.alpha * v_b * v_b <= 0.0

    def _damping(self, obs, st, fresh):
        v_b, v_rel = self._estimate(obs, st, fresh)
        a_b = self.body_acceleration(obs)
        sh = self.regime(a_b, v_b)
        lo, hi = self._bounds()
        if self.variant == "onoff":
            on = np.where(sh, v_b * v_rel > 0.0, a_b * v_rel > 0.0)
            m_on, m_off = command_to_multiple([self.u_on, self.u_off], lo, hi)
            return np.where(on, m_on, m_off)
        target = np.where(sh, v_b, a_b / self.alpha)              # [m/s]: times c_sky, the target force
        term, _ = self._sky(target, v_rel, self.c_sky)
        return np.clip(term, lo, hi)


class ConstantDamping(BaselinePolicy):
    """Reference: a constant damping command ``u_c`` (and stiffness command ``u_k``) on every controlled element."""

    def __init__(self, observation_space, action_space, layout, *, u_c=-1.0, u_k=0.0):
        super().__init__(observation_space, action_space, layout, u_k=u_k)
        if not -1.0 <= u_c <= 1.0:
            raise ValueError(f"u_c = {u_c!r} is invalid: valid range is [-1, 1]")
        self.u_c = float(u_c)

    def params(self):
        return {"u_c": self.u_c, "u_k": self.u_k}

    def _damping(self, obs, st, fresh):
        m = command_to_multiple(self.u_c, *self.layout.c_range)
        return np.full((obs.shape[0], self.layout.Nv, self.layout.n_ctrl), float(m))


CONTROLLERS = {"passive": Passive, "skyhook": Skyhook, "groundhook": Groundhook, "hybrid": Hybrid,
               "sh-add": SkyhookADD, "constant": ConstantDamping}


# --------------------------------------------------------------------------- evaluation and tuning


@dataclass
class EvalResult:
    """Mean (and per-episode) return and final ``a_w`` [m/s²] of a controller over scenarios."""

    mean_return: float
    mean_a_w: float
    returns: list = field(default_factory=list)
    a_w: list = field(default_factory=list)
    n_violations: int = 0
    seconds: float = 0.0
    max_stroke: float = 0.0  #: largest |dynamic stroke| of a controlled element over all episodes [m]

    def row(self):
        return {"mean_return": self.mean_return, "mean_a_w": self.mean_a_w, "n_violations": self.n_violations,
                "max_stroke": self.max_stroke}


def run_episode(env, policy, seed, speed=None):
    """One episode of ``policy`` on ``env`` from ``reset(seed=seed)``, at ``speed`` [m/s] if given
    (:func:`ttb_env.rollout.rollout`); returns (return, final info).

    ``info["max_stroke"]`` is added: the largest observed |dynamic stroke| of a controlled element [m].
    """
    options = {} if speed is None else {"speed": float(speed)}
    istroke = env_observation_layout(env).stroke
    s_max = [0.0]

    def track(obs, r, info):
        s_max[0] = max(s_max[0], float(np.abs(obs[istroke]).max()))

    ep = rollout(env, policy, int(seed), options, on_step=track)
    return ep.ret, dict(ep.info, max_stroke=s_max[0] * env.unwrapped.config["stroke_limit"])


#: The baselines by name, the one table that ``evaluate.py``, ``ttb bench --policy``
#: (:func:`agents.evaluation.load_policy`), ``train.py --residual`` and :mod:`agents.residual` read: name ->
#: ``factory(env)``, the controller with its default (tuned) gains.  ``softest`` holds every controlled element
#: that carries the body at its softest bound (u_k = u_c = -1).  A law defined in another module is added as a
#: function that imports it when called (that module may import this one).
BASELINES = {
    "passive": Passive.from_env,
    "softest": functools.partial(ConstantDamping.from_env, u_c=-1.0, u_k=-1.0),
    "skyhook": Skyhook.from_env,
    "skyhook-onoff": functools.partial(Skyhook.from_env, variant="onoff"),
    "groundhook": Groundhook.from_env,
    "hybrid": Hybrid.from_env,
    "sh-add": SkyhookADD.from_env,
}
#: the names of :data:`BASELINES`
NAMES = tuple(BASELINES)


def from_name(name: str, env):
    """The baseline ``name`` (one of :data:`NAMES`, any case) for ``env``, with its default (tuned) gains; an
    unknown name raises ``KeyError``."""
    return BASELINES[name.lower()](env)


def evaluate(policy_or_cls, env_id="ttb_env/TrainTrackBridge-v0", scenarios=None, env_kwargs=None, env=None,
             **gains) -> EvalResult:
    """Mean episode return and mean final ``a_w`` over ``scenarios`` (list of (seed, speed or None)).

    ``policy_or_cls``: a controller, or a controller class built with ``gains`` from the env.
    """
    import gymnasium as gym

    import ttb_env  # noqa: F401  (registers the ids)

    own = env is None
    if own:
        env = gym.make(env_id, **(env_kwargs or {}))
    try:
        pol = policy_or_cls.from_env(env, **gains) if isinstance(policy_or_cls, type) else policy_or_cls
        scenarios = train_scenarios() if scenarios is None else scenarios
        t0 = time.perf_counter()
        rets, aws, nv, smax = [], [], 0, 0.0
        for seed, speed in scenarios:
            r, info = run_episode(env, pol, seed, speed)
            rets.append(r)
            aws.append(info["a_w"])
            nv += bool(info.get("safety_violation", False))
            smax = max(smax, info["max_stroke"])
        return EvalResult(float(np.mean(rets)), float(np.mean(aws)), rets, aws, nv, time.perf_counter() - t0, smax)
    finally:
        if own:
            env.close()


def tune(controller_cls, env_id="ttb_env/TrainTrackBridge-v0", seeds=TRAIN_SEEDS, grid=None, speeds=TRAIN_SPEEDS,
         speed_seeds=TRAIN_SPEED_SEEDS, env_kwargs=None, fixed=None, verbose=False):
    """Grid search of ``controller_cls``'s gains on training scenarios (training seeds < 900 only).

    ``grid``: dict gain -> list of values (the Cartesian product is searched); ``fixed``: gains
    held constant.  Returns a list of ``(gains, EvalResult)`` sorted best (highest mean
    return) first.
    """
    import gymnasium as gym

    import ttb_env  # noqa: F401

    scen = train_scenarios(seeds, speed_seeds, speeds)
    grid = dict(grid or {})
    keys = list(grid)
    env = gym.make(env_id, **(env_kwargs or {}))
    out = []
    try:
        for vals in itertools.product(*(grid[k] for k in keys)):
            g = {**(fixed or {}), **dict(zip(keys, vals))}
            res = evaluate(controller_cls, scenarios=scen, env=env, **g)
            out.append((g, res))
            if verbose:
                print(f"{controller_cls.__name__:11s} {g}  return {res.mean_return:9.3f}  a_w {res.mean_a_w:.5f}"
                      f"  stroke {1e3 * res.max_stroke:.1f} mm  viol {res.n_violations}  ({res.seconds:.1f} s)",
                      flush=True)
    finally:
        env.close()
    out.sort(key=lambda t: -t[1].mean_return)
    return out


#: Default tuning grids (``python -m agents.baselines tune NAME``), searched in this order; the
#: later ones fix the gains the earlier ones found (docs/baselines.md).
GRIDS = {
    "constant": (ConstantDamping, {"u_c": [-1.0, -0.5, 0.0], "u_k": [-1.0, -0.5, 0.0]}),
    "skyhook-onoff": (Skyhook, {"variant": ["onoff"], "u_on": [-0.5, 0.0, 0.5, 1.0], "u_off": [-1.0],
                                "f_c": [0.05], "u_k": [0.0, -1.0]}),
    "skyhook-continuous": (Skyhook, {"variant": ["continuous"], "c_sky": [2e4, 5e4, 1e5, 2e5, 5e5],
                                     "f_c": [0.05], "u_k": [0.0, -1.0]}),
    # refinements around the best of the two above
    "skyhook-onoff-2": (Skyhook, {"variant": ["onoff"], "u_on": [-0.9, -0.75], "u_off": [-1.0], "f_c": [0.05],
                                  "u_k": [-1.0]}),
    "skyhook-continuous-2": (Skyhook, {"variant": ["continuous"], "c_sky": [3e4, 7e4], "f_c": [0.05],
                                       "u_k": [-1.0]}),
    "skyhook-fc": (Skyhook, {"variant": ["continuous"], "c_sky": [5e4], "f_c": [0.0, 0.02, 0.1, 0.2, 0.5],
                             "u_k": [-1.0]}),
    "groundhook-onoff": (Groundhook, {"variant": ["onoff"], "u_on": [-0.5, 0.0, 0.5, 1.0], "u_off": [-1.0],
                                      "f_c": [0.05], "u_k": [0.0, -1.0]}),
    "groundhook-continuous": (Groundhook, {"variant": ["continuous"], "c_gnd": [1e4, 3e4, 1e5, 3e5],
                                           "f_c": [0.05], "u_k": [0.0, -1.0]}),
    "hybrid-continuous": (Hybrid, {"variant": ["continuous"], "alpha": [0.5, 0.75, 0.9], "c_sky": [7e4],
                                   "c_gnd": [1e4, 3e4], "f_c": [0.05], "u_k": [-1.0]}),
    # mixed skyhook-ADD, tuned on ttb_env/Line-v1 (``tune sh-add-continuous sh-add-continuous-2 sh-add-onoff
    # --env ttb_env/Line-v1``)
    "sh-add-continuous": (SkyhookADD, {"variant": ["continuous"], "f_cross": [0.5, 0.75, 1.0, 1.5, 2.0, 3.0, 5.0],
                                       "c_sky": [7e4], "f_c": [0.05], "u_k": [-1.0]}),
    "sh-add-continuous-2": (SkyhookADD, {"variant": ["continuous"], "f_cross": [1.0], "c_sky": [5e4, 1e5],
                                         "f_c": [0.05], "u_k": [-1.0]}),
    "sh-add-onoff": (SkyhookADD, {"variant": ["onoff"], "f_cross": [1.0, 2.0], "u_on": [-0.75, 0.0, 1.0],
                                  "u_off": [-1.0], "f_c": [0.05], "u_k": [-1.0]}),
}


def _main(argv=None):
    p = argparse.ArgumentParser(prog="python -m agents.baselines", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    t = sub.add_parser("tune", help="grid-search gains on the training scenarios")
    t.add_argument("names", nargs="*", default=list(GRIDS), help=f"grids among {list(GRIDS)}")
    t.add_argument("--env", default="ttb_env/TrainTrackBridge-v0")
    e = sub.add_parser("evaluate", help="evaluate the tuned defaults on training and held-out scenarios")
    e.add_argument("--env", default="ttb_env/TrainTrackBridge-v0")
    e.add_argument("--heldout", action="store_true",
                   help=f"also the first {HELDOUT_EPISODES} held-out test seeds (1000-1009)")
    e.add_argument("names", nargs="*", help="controllers of REFERENCE_SET (default: all)")
    a = p.parse_args(argv)
    if a.cmd == "tune":
        for name in a.names:
            cls, grid = GRIDS[name]
            res = tune(cls, a.env, grid=grid, verbose=True)
            g, r = res[0]
            print(f"BEST {name}: {g} return {r.mean_return:.3f} a_w {r.mean_a_w:.5f}", flush=True)
    else:
        sets = [("train", train_scenarios())]
        if a.heldout:
            seeds = test_seeds(HELDOUT_EPISODES)
            sets.append((f"held-out {seeds[0]}-{seeds[-1]}", [(s, None) for s in seeds]))
        names = [n for n, _, _ in REFERENCE_SET] if not a.names else a.names
        for label, scen in sets:
            print(f"\n{label} ({len(scen)} episodes)\n\n| controller | gains | mean return | mean a_w [m/s²] "
                  f"| max stroke [mm] | s |\n|---|---|---|---|---|---|", flush=True)
            for name, cls, g in REFERENCE_SET:
                if name not in names:
                    continue
                r = evaluate(cls, a.env, scenarios=scen, **g)
                gains = ", ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}"
                                  for k, v in cls.from_env(_probe_env(a.env), **g).params().items())
                print(f"| {name} | {gains} | {r.mean_return:.3f} | {r.mean_a_w:.5f} | {1e3 * r.max_stroke:.1f} "
                      f"| {r.seconds:.1f} |", flush=True)


#: Controllers of the evaluation tables (docs/baselines.md): (name, class, gains over the defaults).
REFERENCE_SET = [
    ("passive", Passive, {}),
    ("constant-soft", ConstantDamping, {"u_c": -1.0, "u_k": -1.0}),
    ("skyhook", Skyhook, {}),
    ("skyhook-onoff", Skyhook, {"variant": "onoff"}),
    ("skyhook-uk0", Skyhook, {"c_sky": 1.0e5, "u_k": 0.0}),
    ("groundhook", Groundhook, {}),
    ("hybrid", Hybrid, {}),
    ("sh-add", SkyhookADD, {}),
]


def _probe_env(env_id, _cache={}):
    import gymnasium as gym

    import ttb_env  # noqa: F401

    if env_id not in _cache:
        _cache[env_id] = gym.make(env_id)
    return _cache[env_id]

if __name__ == "__main__":
    _main()
