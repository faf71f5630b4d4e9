"""Gymnasium environment: suspension control for riding comfort on a train–track–bridge."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium.utils import EzPickle

from .core import EnvCore
from .observation import FINAL_INFO_KEYS, INFO_FLAG_KEYS, INFO_KEYS, SETTING_INFO_KEYS
from .schema import O
from .task import Task

#: columns of the transition's ``out`` read by a step
_BAD, _DONE, _REWARD = (int(O[k]) for k in ("bad_action", "done", "reward"))
#: ``out``'s columns of the flags of :data:`INFO_FLAG_KEYS`
_FLAG_COLUMNS = tuple(int(O[k]) for k in INFO_FLAG_KEYS)


def _info(o, s, final=None, flags=True):
    """The ``info`` dict of env 0: the values of :data:`INFO_KEYS` (``out``'s first columns ``o``, a list of
    floats; the clipped count as an int), the settings ``s`` (rows of :meth:`EnvCore.settings_rows`), the final
    metrics ``final`` of an episode's last step (:meth:`EnvCore.final_info`) and, at a step (``flags``), the flags
    (``out``'s columns of their names: the clipped count of the step as an int, the others as bools)."""
    info = dict(zip(INFO_KEYS, o))
    info["n_clipped"] = int(info["n_clipped"])
    info.update(zip(SETTING_INFO_KEYS, s))
    if final is not None:
        info.update(zip(FINAL_INFO_KEYS, final))
    if flags:
        for key, j in zip(INFO_FLAG_KEYS, _FLAG_COLUMNS):
            info[key] = int(o[j]) if key == "clipped" else o[j] > 0.5
    return info


#: attributes of the task that the env exposes as its own (read-only by convention)
TASK_ATTRS = ("config", "speed_range", "base_scenario", "track_model", "vehicle_model", "ctrl_mask", "ctrl_idx",
              "n_ctrl", "Nv", "k_range", "c_range", "n_sub", "x_end_last", "L_pivot", "fs", "l0_min",
              "observation_layout")


class TrainTrackBridgeEnv(gym.Env, EzPickle):
    """Active suspension control of a train crossing a railway bridge.

    ## Description
    A train of identical railway vehicles (2-DOF rigid cars or full cars with two
    bogies and four wheelsets) runs at constant speed over a simply supported bridge
    and the track leading to and from it; the rails are a beam on a viscoelastic rail
    bed.  The coupled dynamics are those of Biondi, Muscolino & Sofi (2005), integrated
    by :class:`ttb_env.solver.cms.CMSSolver` (``docs/method.md``), with a random
    vertical track irregularity.  Every control interval the agent sets the stiffness
    and damping of the controlled suspension elements of every car (active /
    semi-active suspensions whose static preload is carried by a levelling device) to
    minimise the car-body acceleration felt by passengers.

    ## Action Space
    ``Box(-1, 1, (2 * Nv * n_ctrl,), float32)``: first one stiffness command per
    controlled element (vehicle-major: vehicle 0 elements, vehicle 1 elements, ...),
    then one damping command per element in the same order.  A command ``u`` maps to
    ``k = k0 * (1 + u * (k_max/k0 − 1))`` for ``u >= 0`` and
    ``k = k0 * (1 + u * (1 − k_min/k0))`` for ``u < 0`` (likewise ``c``), so ``u = 0`` is
    the passive suspension and ``±1`` the bounds ``k_range``, ``c_range`` (multiples of
    the passive values).  The command is held for ``control_interval``.  With
    ``actuator="ideal"`` (the v0 ids) it is the element's setting at once; with ``actuator="lag"``
    (the v1 ids) it is the setting's target, which the element follows through a first-order lag
    (time constants ``tau_k``, ``tau_c`` [s]) with rate limits (``rate_k``, ``rate_c`` [passive values
    per s]) of ``suspension_hardware`` (defaults per vehicle preset, ``docs/vehicles.md``).  The actual
    settings are in ``info["suspension_k"]``, ``info["suspension_c"]`` [N/m, N s/m], shape (Nv, n_ctrl).
    Out-of-range commands are clipped and counted in ``info["n_clipped"]``; non-finite ones raise
    ``ValueError``.

    | controlled | elements per car | ICE3 default |
    |---|---|---|
    | ``"secondary"`` | body–bogie (full car) or the two suspensions (2-DOF car) | 2 |
    | ``"all"`` | also the four primary (bogie–wheelset) elements | 6 |

    ## Observation Space
    ``Box(-inf, inf, (Nv * (2 + 4 n_ctrl) + 2 + 2 Nv,), float32)``, what on-board sensors give:

    | index (per car ``j``) | observation | scale |
    |---|---|---|
    | 0 | car-body vertical acceleration at the centre | / 1 m/s² |
    | 1 | car-body pitch acceleration × ``L`` (vertical acc. at the bogie pivot due to pitch) | / 1 m/s² |
    | 2 .. 1+n | dynamic stroke of each controlled element (compression +) | / ``stroke_limit`` |
    | .. | stroke rate of each controlled element | / 0.1 m/s |
    | .. | current stiffness command ``u_k`` of each element | [-1, 1] |
    | .. | current damping command ``u_c`` of each element | [-1, 1] |
    | global | position: fraction of the episode's distance travelled | [0, 1] |
    | global | train speed | / 100 m/s |
    | 2 per car | car-body vertical velocity and pitch rate × ``L``, estimated on board by
      leaky integration of the measured accelerations (cut-off 0.1 Hz), all cars' bounce
      values first (``velocity_estimates=True``) | / 0.01 m/s |

    With ``actuator="lag"`` the elements' actual stiffness and damping follow, as commands in
    [-1, 1] (the command map's inverse; all cars' ``k`` then all cars' ``c``).  With
    ``track_preview_points=K`` (the v2 ids) the surveyed vertical track profile follows, K points per car
    ahead of its leading wheelset, / 1 mm (layout ``track``).  With
    ``full_state=True`` the solver state ``[q, q']`` (modal coordinates in
    sqrt(kg) m and vehicle DOFs in m, rad; and their rates) is appended unscaled.

    ## Rewards
    Per control interval, ``reward = −(r_acc + w_stroke r_stroke + w_effort r_effort)``
    (plus ``−safety_penalty`` at a safety termination) with

    * ``r_acc = mean_j (ms(a_z,j) + w_pitch ms(L theta''_j)) / a_ref²``: mean square over the
      interval's solver steps of the car-body accelerations, ISO 2631-1 ``Wk``-weighted
      (a discretised filter running at the solver rate) if ``reward_weighting="Wk"``, EN 12299
      ``Wb``-weighted if ``"Wb"``, unweighted if ``"none"``;
    * ``r_stroke = mean_e max(0, |stroke_e| / stroke_limit − 1)²`` at the end of the interval;
    * ``r_effort = mean(action²)``.

    Each term is in ``info`` (``reward_acc``, ``reward_stroke``, ``reward_effort``,
    ``reward_safety``).  ``info`` also carries the running comfort and safety metrics
    (worst car): ``body_acc_rms``, ``body_acc_peak`` [m/s²], ``a_w`` (ISO 2631-1
    weighted r.m.s.) [m/s²], ``bridge_acc_peak`` (deck, over the quarter and mid-span
    points) [m/s²], ``bridge_disp_peak`` (mid-span) [m], ``min_contact_force`` [N],
    ``wheel_unloading`` (``ΔQ/Q0``, max over wheels: ``1 − min Q / Q0`` with the static wheel load
    ``Q0`` on rigid support) [-], ``bump_stop_impacts`` (contacts begun) and
    ``bump_stop_force_peak`` [N]; at the last step also ``sperling_wz``, ``en1990_level``,
    ``bridge_acc_peak_en1990`` (deck acceleration low-passed at ``max(30 Hz, 1.5 f1, f3)`` as EN
    1990 A2 prescribes), and EN 12299's ``nmv_z`` (vertical part of the mean comfort ``N_MV``,
    ``6 a_ZP95`` of the Wb-weighted 5 s r.m.s. values) [-] and ``cc_z_max`` (largest continuous
    comfort ``Cc_z``) [m/s²] (an episode shorter than 5 s counts as one block of its own length).

    ## Suspension as built
    With ``bump_stops=True`` (the v1 ids) every element with a finite free stroke meets a progressive
    bump stop beyond it: an element force ``k_b δ (1 + (δ/δ_p)²)``, ``δ = |stroke| − s0``
    (``ttb_env.physics.suspension``; ICE3 secondary: 40 mm free stroke, ``docs/vehicles.md``),
    evaluated for each solver step at the stroke extrapolated from the step before.

    ## Starting State
    The speed is drawn uniformly from ``speed_range`` and the irregularity profile
    from its spectrum with ``np_random``.  The whole train stands on the modelled
    approach rail, its last axle ``l0_min`` (Eq. 3) from the clamped left end, the
    front of the train not yet on the bridge, and the coupled train–track–bridge
    system starts in **static equilibrium** (no axle ever enters the model, so there
    is no entry transient; ``docs/environments.md``).  The irregularity fades in over
    ``irregularity_ramp`` seconds.

    ## Episode End
    ``terminated=True`` when the last axle is ``l0_min`` past the right support (the
    crossing, whose progress is observed, is over), or at a safety violation: a
    stroke beyond ``safety_stroke_factor * stroke_limit``, a wheel lifting off (contact
    force < 0) or a non-finite state.  ``truncated`` is always False here (the
    episode length is set by the distance, not by a time limit).

    ## Arguments
    Every key of :func:`ttb_env.envs.config.default_config` (documented there with
    units) is a keyword: vehicle model and count, speed range, bridge and track
    parameters, solver settings, irregularity, control interval and bounds, reward
    weights.  ``render_mode="rgb_array"`` draws the deformed track and bridge and the train.

    One physics: the transition of :mod:`ttb_env.envs.transition` (:class:`~ttb_env.envs.core.EnvCore`)
    steps the :class:`~ttb_env.solver.batched.BatchedCMSSolver` (shapes tabulated, quintic Hermite, ~1e-10
    relative to the analytic ones), the whole control interval in one compiled call; ``env.solver`` is that
    one-env solver, and a non-finite state ends the episode as a safety violation.  A rendered run is the
    same run as an unrendered one: each frame is drawn from an exact solver of the episode that is handed
    the compiled step's state (:meth:`~ttb_env.envs.core.EnvCore.exact_view`).  The exact solver
    (:class:`~ttb_env.solver.cms.CMSSolver`, analytic shapes) is the reference: ``ttb simulate --exact``,
    ``simulate(..., physics="exact")``; an env episode equals it to the round-off of the shape tables
    (``tests/solver/test_vector.py``).  ``backend`` is no longer a keyword (it selected a second, exact stepping
    loop until issue 33): ``backend="compiled"`` is accepted, any other value raises ``ValueError``.

    ## Version History
    * v0: initial release; ``backend`` added (same dynamics, compiled by default; the exact backend removed
      by issue 33, the same trajectories); the transition written once for both backends (same trajectories
      to 1e-12, ``tests/envs/test_trajectories.py``); new ``info`` keys
      (``suspension_k/c``, ``wheel_unloading``, bump-stop counts, ``nmv_z``, ``cc_z_max``) with the same dynamics.
    * v1: suspensions as built: ``actuator="lag"`` (the actual settings observed) and ``bump_stops=True``;
      ``ttb_env/Line-v1`` was the default id for training and benchmarks until v2.
    * v2 (``Line-v2``, ``Viaduct-v2``, ``TrainTrackBridge-v2``): v1 plus the surveyed track ahead of every car
      in the observation (``track_preview_points=10`` over ``track_preview_distance``; a survey with errors:
      ``docs/environments.md``, "Track preview"); the same dynamics as ``Line-v1``; ``ttb_env/Line-v2`` was the
      default id for training and benchmarks until v3.
    * v3 (``Line-v3``, ``Viaduct-v3``): v2 with 100 m of the survey ahead (``track_preview_points=20`` over
      ``track_preview_distance=100``) instead of 50 m: the clairvoyant ceiling gains up to 100 m of preview and no
      more (``docs/benchmark.md``); the same dynamics as ``Line-v1``; ``ttb_env/Line-v3`` is the default id for
      training and benchmarks.
    """

    #: (``gymnasium.make(..., render_mode="human")`` shows the rgb_array frames in gymnasium's pygame viewer)
    metadata = {"render_modes": ["rgb_array"], "render_fps": 25}

    def __init__(self, render_mode: str | None = None, **kwargs):
        EzPickle.__init__(self, render_mode=render_mode, **kwargs)
        self.task = task = Task(**kwargs)
        for name in TASK_ATTRS:
            setattr(self, name, getattr(task, name))
        self.action_space, self.observation_space = task.action_space, task.observation_space
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode = {render_mode!r} is invalid: valid values are None, 'rgb_array'")
        self.render_mode = render_mode
        self._core = EnvCore(task, 1)
        self._active = np.ones(1, bool)
        self._act_shape = self.action_space.shape
        self._arena = None  # the core's arena that _rows views (a new one where the core packs again)
        self._done = False
        self.solver = None
        self.profile = None
        self._scenario = None

    # ---------------------------------------------------------------- gymnasium API

    def reset(self, *, seed=None, options=None):
        """Start a passage.  ``options``: ``speed`` [m/s], ``irregularity`` (spectrum name or
        ``"none"``), ``irregularity_seed`` (int) override the episode's random draws."""
        super().reset(seed=seed)
        v, irr, irr_seed = draw = self.task.draw_episode(self.np_random, options)
        self.episode_irregularity, self.episode_irregularity_seed = irr, irr_seed
        core = self._core
        core.reset(np.array([0]), [draw])
        self.solver = core.solver
        self._done = False
        self.speed = v
        self._scenario = None  # (built on first use: most episodes never read it)
        self.profile = core.episode_profiles[0]
        self.distance = self.task.distance
        self.n_steps_episode = int(core.n_steps_episode[0])
        out0, sinfo0, obs0 = self._env_rows()
        return obs0.copy(), _info(out0.tolist(), sinfo0.copy(), flags=False)

    def _env_rows(self):
        """Views of env 0's rows of the core's ``out``, ``sinfo`` and ``obs`` (what a step reads), bound again
        where the core packed a new arena."""
        core = self._core
        if core.A is not self._arena:
            self._arena = core.A
            self._rows = core.A._views["out"][0], core.settings_rows()[0], core.obs[0]
        return self._rows

    @property
    def scenario(self):
        """The episode's :class:`~ttb_env.params.Scenario` (``base_scenario`` at the episode's speed [m/s])."""
        if self._scenario is None:
            self._scenario = self.base_scenario.replace(speed=getattr(self, "speed", self.base_scenario.speed))
        return self._scenario

    def draw_episode(self, rng, options):
        """Speed [m/s], irregularity name and seed of the next episode (:meth:`Task.draw_episode`)."""
        return self.task.draw_episode(rng, options)

    def step(self, action):
        if self._done or self.solver is None:
            raise RuntimeError("call reset() before step()" if self.solver is None else
                               "the episode has ended (terminated = True): call reset() before step()")
        a = self.task.actions(action, self._act_shape)
        core = self._core
        core.step(a[None], self._active)
        out0, sinfo0, obs0 = self._env_rows()
        o = out0.tolist()
        if o[_BAD]:
            raise ValueError(f"action = {a!r} is invalid: every command must be finite, in [-1, 1]")
        self._done = done = o[_DONE] > 0.5
        info = _info(o, sinfo0.copy(), core.final_info(0) if done else None)
        return obs0.copy(), o[_REWARD], done, False, info

    # ---------------------------------------------------------------- snapshots

    def get_state(self, records: bool = True):
        """An opaque, picklable snapshot of the env (:mod:`ttb_env.envs.snapshot`): its physics, actuators,
        filters, metrics, observation, generator and, unless ``records=False`` (planning: cheaper; the episode's
        Sperling, N_MV, Cc and EN 1990 values are then NaN at its end), the records of the episode so far."""
        if self.solver is None:
            raise RuntimeError("call reset() before get_state()")
        return self._core.get_state(0, records, python=dict(
            rng=self.np_random.bit_generator.state, done=self._done, irregularity=self.episode_irregularity,
            irregularity_seed=self.episode_irregularity_seed))

    def set_state(self, state):
        """Continue from ``state`` (:meth:`get_state` of an env of the same configuration): the steps that follow
        are those that followed the snapshot, bit for bit.  Another configuration's state raises ``ValueError``."""
        core = self._core
        core.set_state(state, [0])
        py = state.python
        self.np_random.bit_generator.state = py["rng"]
        self._done = py["done"]
        self.episode_irregularity, self.episode_irregularity_seed = py["irregularity"], py["irregularity_seed"]
        self.solver = core.solver
        self.speed = float(core.speed[0])
        self.profile = core.episode_profiles[0]
        self.distance = self.task.distance
        self.n_steps_episode = int(core.n_steps_episode[0])
        self._scenario = None

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        from .render import render_rgb

        return render_rgb(self, self._core.exact_view(0))

    # ---------------------------------------------------------------- helpers

    def command_to_setting(self, u_k, u_c):
        """Commands in [-1, 1] (shape (Nv, n_ctrl)) -> stiffness [N/m] and damping [N s/m] of all elements
        (:meth:`Task.command_to_setting`)."""
        return self.task.command_to_setting(u_k, u_c)

    def en1990_sos(self):
        """Second-order sections of the EN 1990 A2 deck-acceleration low-pass (:meth:`Task.en1990_sos`)."""
        return self.task.en1990_sos()

    def recorded_body_acceleration(self):
        """Time [s], shape (n,), and car-body centre vertical acceleration [m/s²], shape (n, Nv), since reset."""
        return self._core.recorded_body_acceleration(0)

    def close(self):
        self.solver = None
