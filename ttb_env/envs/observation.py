"""What the environments show: observation scales and layout, the command map, the ``info`` keys.

One definition each, read by the environments (single, vector, compiled) and by every
consumer (the baselines in :mod:`agents.baselines`, the evaluation and benchmark code), so
that none of them keeps a copy:

* the observation scales (:data:`A_SCALE`, :data:`RATE_SCALE`, :data:`SPEED_SCALE`,
  :data:`VEL_SCALE`) and the velocity estimator's cut-off :data:`VEL_HP_HZ`;
* :func:`observation_layout`: the named index of every entry of the observation vector;
* :func:`command_to_multiple` / :func:`multiple_to_command`: the map between a command in
  [-1, 1] and the stiffness or damping as a multiple of its passive value;
* :data:`INFO_KEYS`, :data:`INFO_FLAG_KEYS`, :data:`FINAL_INFO_KEYS`: the keys of ``info``.

Observation of an env with ``Nv`` cars and ``n_ctrl`` controlled elements per car (float32)::

    per car j (2 + 4 n_ctrl entries):  a_z, L theta'', stroke[n_ctrl], stroke rate[n_ctrl],
                                       u_k[n_ctrl], u_c[n_ctrl]
    global:                            position fraction, speed
    velocity_estimates=True:           v_z of every car, then L theta' of every car
    line_info=True (a line):           distance from the first axle to the start and to the end of the
                                       span it is on or the next one, on-span flag, that span's length
    actuator="lag":                    the actual settings as commands, k of every element, then c
    preview=K:                         the first car's front-bogie acceleration ahead of each other bogie
    track_preview_points=K:            the surveyed track profile ahead of each car's leading wheelset, K
                                       points per car (car-major)
    full_state=True:                   q[n_state], q'[n_state] (the solver state, unscaled)

Nothing here imports the environment (so the env modules and the agents can both import it).  The command
map is compiled (:func:`to_multiple`, :func:`to_command`: the scalar maps the env's transition calls), and
the array functions for Python run those same compiled maps, so both see one definition, bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..jit import jit

A_SCALE = 1.0        #: acceleration scale of the observation [m/s²]
RATE_SCALE = 0.1     #: stroke-rate scale of the observation [m/s]
SPEED_SCALE = 100.0  #: speed scale of the observation [m/s]
VEL_SCALE = 0.01     #: car-body velocity-estimate scale of the observation [m/s]
VEL_HP_HZ = 0.1      #: cut-off of the leaky integrator that estimates body velocity from acceleration [Hz]
LINE_SCALE = 100.0   #: distance scale of the line observations [m] (distances clipped to +-10 LINE_SCALE)
PREVIEW_SCALE = 1.0  #: acceleration scale of the preview observations [m/s²]
TRACK_SCALE = 1e-3   #: scale of the surveyed track profile in the observation [m] (millimetres)

#: ``info`` keys of every step and of ``reset``, in this order: the step's reward terms [-], the
#: number of clipped commands so far, time [s], speed [m/s], then the running comfort and safety
#: metrics of the episode (worst car): r.m.s. and peak car-body acceleration [m/s²], ISO 2631-1
#: weighted r.m.s. ``a_w`` [m/s²], peak deck acceleration [m/s²], peak mid-span deck displacement
#: [m], smallest wheel-rail contact force [N], largest |stroke| of a controlled element [m] and
#: the mean squared command (control effort) [-].
INFO_KEYS = ("reward_acc", "reward_stroke", "reward_effort", "reward_safety", "n_clipped", "t", "speed",
             "body_acc_rms", "body_acc_peak", "a_w", "bridge_acc_peak", "bridge_disp_peak",
             "min_contact_force", "max_stroke", "control_effort", "wheel_unloading", "bump_stop_impacts",
             "bump_stop_force_peak")
#: the running metrics among :data:`INFO_KEYS` (SI units as listed there)
METRIC_KEYS = INFO_KEYS[INFO_KEYS.index("body_acc_rms"):]
#: ``info`` keys of every step (not of ``reset``): commands clipped in this step, and the safety
#: flags (any violation, a wheel lifting off, a stroke beyond the safety limit)
INFO_FLAG_KEYS = ("clipped", "safety_violation", "lift_off", "over_stroke")
#: ``info`` keys of the last step of an episode only: Sperling ride index ``Wz`` [-] (worst car),
#: the EN 1990 A2 low-passed peak deck acceleration [m/s²] and the EN 1990 comfort level (a name)
#: and EN 12299: the vertical part of the mean comfort ``N_MV`` (``6 a_ZP95`` of the Wb-weighted 5 s r.m.s.
#: values at the car-body centre, worst car) [-] and the largest continuous comfort ``Cc_z`` [m/s²] (5 s
#: running r.m.s., every 1 s, worst car); an episode shorter than 5 s counts as one block of its own length
FINAL_INFO_KEYS = ("sperling_wz", "bridge_acc_peak_en1990", "nmv_z", "cc_z_max", "en1990_level")
#: the numeric ones among :data:`FINAL_INFO_KEYS`
FINAL_METRIC_KEYS = FINAL_INFO_KEYS[:-1]
#: ``info`` keys of every step whose values are arrays: the actual stiffness [N/m] and damping [N s/m] of every
#: controlled element (with ``actuator="ideal"`` the commanded ones) and its bump stop's force for the next step
#: [N] (compression positive; 0 within the free stroke), shape (Nv, n_ctrl) (vector env: (num_envs, Nv, n_ctrl))
SETTING_INFO_KEYS = ("suspension_k", "suspension_c", "bump_stop_force")


# --------------------------------------------------------------------------- command map


@jit()
def to_multiple(u, lo, hi):
    """The env's command map: command ``u`` in [-1, 1] -> multiple of the passive value in ``[lo, hi]``.

    Piecewise linear, ``0 -> 1``, ``-1 -> lo``, ``+1 -> hi`` (``lo <= 1 <= hi``, e.g. ``k_range`` or
    ``c_range``); the stiffness [N/m] or damping [N s/m] is the passive value times the multiple.  Scalar,
    compiled (the transition's :func:`~ttb_env.envs.transition._actuate` calls it)."""
    return 1.0 + u * (hi - 1.0) if u >= 0.0 else 1.0 + u * (1.0 - lo)


@jit()
def to_command(m, lo, hi):
    """Inverse of :func:`to_multiple` on ``[lo, hi]``: multiple ``m`` of the passive value -> command in
    [-1, 1] (multiples outside ``[lo, hi]`` give the clipped command ±1; a flat side, ``lo = 1`` or
    ``hi = 1``, gives 0).  Scalar, compiled."""
    if m >= 1.0:
        u = (m - 1.0) / (hi - 1.0) if hi > 1.0 else 0.0
    else:
        u = (m - 1.0) / (1.0 - lo) if lo < 1.0 else 0.0
    return min(max(u, -1.0), 1.0)


@jit()
def _map_all(x, lo, hi, inverse, out):
    """``out[i] = to_multiple(x[i], lo, hi)`` (``inverse``: :func:`to_command`) over flat arrays."""
    for i in range(x.shape[0]):
        out[i] = to_command(x[i], lo, hi) if inverse else to_multiple(x[i], lo, hi)


def _map(x, lo, hi, inverse):
    x = np.asarray(x, float)
    out = np.empty(x.shape)
    _map_all(np.ascontiguousarray(x).reshape(-1), float(lo), float(hi), inverse, out.reshape(-1))
    return out


def command_to_multiple(u, lo, hi):
    """:func:`to_multiple` of every command in ``u`` (any shape): a float64 array of ``u``'s shape."""
    return _map(u, lo, hi, False)


def multiple_to_command(m, lo, hi):
    """:func:`to_command` of every multiple in ``m`` (any shape): a float64 array of ``m``'s shape."""
    return _map(m, lo, hi, True)


# --------------------------------------------------------------------------- layout


@dataclass(frozen=True, eq=False)
class ObservationLayout:
    """Named indices into an env's observation vector, and its scales.

    Index arrays are int64; an observation ``obs`` (shape ``(n_obs,)``, or ``(n_envs, n_obs)``
    indexed as ``obs[:, idx]``) gives, in physical units:

    * ``obs[a_z] * a_scale``: car-body vertical acceleration at the centre [m/s²], (Nv,);
    * ``obs[pitch] * a_scale``: pitch acceleration × ``L_pivot`` [m/s²], (Nv,);
    * ``obs[stroke] * stroke_scale``: dynamic stroke of each controlled element, compression
      positive [m], (Nv, n_ctrl) (``stroke_scale`` = the env's ``stroke_limit``);
    * ``obs[stroke_rate] * rate_scale``: stroke rate [m/s], (Nv, n_ctrl);
    * ``obs[u_k]``, ``obs[u_c]``: the current stiffness and damping commands [-1, 1], (Nv, n_ctrl);
    * ``obs[position]``: fraction of the episode's distance travelled [0, 1] (an int index);
    * ``obs[speed] * speed_scale``: train speed [m/s] (an int index);
    * ``obs[v_bounce] * vel_scale``, ``obs[v_pitch] * vel_scale``: on-board estimates of the
      car-body vertical velocity and pitch rate × ``L_pivot`` [m/s], (Nv,) each, empty without
      ``velocity_estimates``;
    * over a line (``line``: 4 indices, empty without ``line_info``): ``obs[line[:2]] * line_scale``, the
      distance [m] from the first axle to the start and to the end of the span it is on or the next one
      ahead (negative once passed; +-1000 m at most; both 1000 m past the last span); ``obs[line[2]]``,
      1 on that span's deck else 0; ``obs[line[3]] * line_scale``, its span [m] (0 past the last span);
    * with actuator dynamics (``settings``): ``obs[k_act]``, ``obs[c_act]``, the elements' actual stiffness
      and damping as commands [-1, 1] (the command map's inverse), (Nv, n_ctrl); empty arrays otherwise;
    * with ``preview`` (``K`` samples per bogie): ``obs[preview] * preview_scale``, the first car's front-bogie
      vertical acceleration [m/s²] when it was where each other bogie (rows: car-major, front then rear bogie,
      the first car's front bogie excluded) will be ``preview_x`` ahead, (2 Nv - 1, K); 0 before the first car got
      there;
    * with ``track_preview_points`` (``K`` points per car, the v2 ids): ``obs[track] * track_scale``, the
      surveyed vertical track profile (longitudinal level, positive downwards: a dip is positive) [m] at
      ``track_x`` [m] (K,) ahead of each car's leading wheelset, where the train believes that wheelset is (its
      position error included), (Nv, K); a survey with errors, not the ridden rail, without the decks'
      deflection (``docs/environments.md``, "Track preview"); empty arrays otherwise;
    * ``obs[state]``: the solver state ``[q, q']`` (modal coordinates in sqrt(kg) m, vehicle DOFs
      in m and rad, and their rates), unscaled, a slice (empty without ``full_state``).
    """

    Nv: int
    n_ctrl: int
    n_state: int
    velocity_estimates: bool
    full_state: bool
    a_z: np.ndarray
    pitch: np.ndarray
    stroke: np.ndarray
    stroke_rate: np.ndarray
    u_k: np.ndarray
    u_c: np.ndarray
    position: int
    speed: int
    v_bounce: np.ndarray
    v_pitch: np.ndarray
    state: slice
    n_obs: int
    line: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    k_act: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), np.int64))
    c_act: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), np.int64))
    preview: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), np.int64))
    preview_scale: float = PREVIEW_SCALE
    track: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), np.int64))
    track_x: np.ndarray = field(default_factory=lambda: np.zeros(0))
    track_scale: float = TRACK_SCALE
    a_scale: float = A_SCALE
    rate_scale: float = RATE_SCALE
    speed_scale: float = SPEED_SCALE
    vel_scale: float = VEL_SCALE
    line_scale: float = LINE_SCALE
    stroke_scale: float | None = None

    @property
    def per_car(self) -> int:
        """Entries per car: ``2 + 4 n_ctrl``."""
        return 2 + 4 * self.n_ctrl

    @property
    def n_act(self) -> int:
        """Length of the action vector: ``2 Nv n_ctrl`` (all ``u_k`` commands, then all ``u_c``)."""
        return 2 * self.Nv * self.n_ctrl


def observation_layout(Nv: int, n_ctrl: int, velocity_estimates: bool = False, full_state: bool = False,
                       n_state: int = 0, stroke_limit: float | None = None, line_info: bool = False,
                       settings: bool = False, n_preview: int = 0, preview_k: int = 0,
                       track_x=None) -> ObservationLayout:
    """The layout of the observation of an env with ``Nv`` cars and ``n_ctrl`` controlled elements per car.

    ``velocity_estimates`` and ``full_state`` are the env's configuration keys; ``n_state`` is the
    number of solver coordinates (``q`` has ``n_state`` entries; used with ``full_state`` only);
    ``stroke_limit`` [m], when given, is the stroke scale; ``line_info``: the env runs over a line and shows
    it (:data:`LINE_SCALE`); ``settings``: the actual settings are observed (``actuator="lag"``); ``n_preview``
    bogies with ``preview_k`` preview samples each (:data:`PREVIEW_SCALE`); ``track_x``: the distances [m] ahead
    of each car's leading wheelset of its surveyed track points (None: no track preview; :data:`TRACK_SCALE`).  Pure: the same arguments give the same
    layout (the order of :meth:`TrainTrackBridgeEnv._obs` and of the compiled ``_nb_observe``).
    """
    Nv, n_ctrl, n_state = int(Nv), int(n_ctrl), int(n_state)
    if Nv < 1 or n_ctrl < 1 or n_state < 0:
        raise ValueError(f"observation_layout: Nv = {Nv}, n_ctrl = {n_ctrl}, n_state = {n_state} are invalid: "
                         f"valid ranges are Nv >= 1, n_ctrl >= 1, n_state >= 0")
    per = 2 + 4 * n_ctrl
    base = np.arange(Nv, dtype=np.int64) * per
    e = np.arange(n_ctrl, dtype=np.int64)
    block = base[:, None] + 2 + e                      # (Nv, n_ctrl): the strokes
    o = Nv * per
    position, speed = o, o + 1
    o += 2
    if velocity_estimates:
        v_bounce = np.arange(o, o + Nv, dtype=np.int64)
        v_pitch = v_bounce + Nv
        o += 2 * Nv
    else:
        v_bounce = v_pitch = np.zeros(0, np.int64)
    line = np.arange(o, o + 4, dtype=np.int64) if line_info else np.zeros(0, np.int64)
    o += line.size
    if settings:
        k_act = o + np.arange(Nv * n_ctrl, dtype=np.int64).reshape(Nv, n_ctrl)
        c_act = k_act + Nv * n_ctrl
        o += 2 * Nv * n_ctrl
    else:
        k_act = c_act = np.zeros((0, 0), np.int64)
    preview = o + np.arange(n_preview * preview_k, dtype=np.int64).reshape(n_preview, preview_k)
    o += preview.size
    track_x = np.zeros(0) if track_x is None else np.array(track_x, float).reshape(-1)
    track = o + np.arange(Nv * track_x.size, dtype=np.int64).reshape(Nv, track_x.size)
    o += track.size
    if full_state:
        state = slice(o, o + 2 * n_state)
        o += 2 * n_state
    else:
        state = slice(o, o)
    return ObservationLayout(
        Nv=Nv, n_ctrl=n_ctrl, n_state=n_state if full_state else 0, velocity_estimates=bool(velocity_estimates),
        full_state=bool(full_state), a_z=base, pitch=base + 1, stroke=block, stroke_rate=block + n_ctrl,
        u_k=block + 2 * n_ctrl, u_c=block + 3 * n_ctrl, position=position, speed=speed, v_bounce=v_bounce,
        v_pitch=v_pitch, state=state, n_obs=o, line=line, k_act=k_act, c_act=c_act, preview=preview,
        track=track if track_x.size else np.zeros((0, 0), np.int64), track_x=track_x,
        stroke_scale=None if stroke_limit is None else float(stroke_limit))


__all__ = ["A_SCALE", "RATE_SCALE", "SPEED_SCALE", "VEL_SCALE", "VEL_HP_HZ", "LINE_SCALE", "PREVIEW_SCALE", "TRACK_SCALE", "INFO_KEYS", "METRIC_KEYS",
           "INFO_FLAG_KEYS", "FINAL_INFO_KEYS", "SETTING_INFO_KEYS", "FINAL_METRIC_KEYS", "ObservationLayout", "observation_layout",
           "command_to_multiple", "multiple_to_command"]
