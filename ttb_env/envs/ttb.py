"""Gymnasium environment: suspension control for riding comfort on a train–track–bridge."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import EzPickle

from .. import comfort
from ..params import (BridgeParams, FullCarVehicle, RigidCarVehicle, Scenario, SolverParams, TrackParams,
                      TrainParams, VEHICLE_PRESETS)
from ..physics.irregularity import SPECTRA, IrregularityProfile
from ..physics.track import TrackBridgeModel
from ..solver.cms import CMSSolver
from .config import approach_length_auto, default_config

A_SCALE = 1.0        #: acceleration scale of the observation [m/s²]
RATE_SCALE = 0.1     #: stroke-rate scale of the observation [m/s]
SPEED_SCALE = 100.0  #: speed scale of the observation [m/s]
VEL_SCALE = 0.01     #: car-body velocity-estimate scale of the observation [m/s]
VEL_HP_HZ = 0.1      #: cut-off of the leaky integrator that estimates body velocity from acceleration [Hz]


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
    the passive values).  The setting is held for ``control_interval``.  Out-of-range
    commands are clipped and counted in ``info["n_clipped"]``; non-finite ones raise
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

    With ``full_state=True`` the solver state ``[q, q']`` (modal coordinates in
    sqrt(kg) m and vehicle DOFs in m, rad; and their rates) is appended unscaled.

    ## Rewards
    Per control interval, ``reward = −(r_acc + w_stroke r_stroke + w_effort r_effort)``
    (plus ``−safety_penalty`` at a safety termination) with

    * ``r_acc = mean_j (ms(a_z,j) + w_pitch ms(L theta''_j)) / a_ref²``: mean square over the
      interval's solver steps of the car-body accelerations, ISO 2631-1 ``Wk``-weighted
      (a discretised filter running at the solver rate) if ``reward_weighting="Wk"``;
    * ``r_stroke = mean_e max(0, |stroke_e| / stroke_limit − 1)²`` at the end of the interval;
    * ``r_effort = mean(action²)``.

    Each term is in ``info`` (``reward_acc``, ``reward_stroke``, ``reward_effort``,
    ``reward_safety``).  ``info`` also carries the running comfort and safety metrics
    (worst car): ``body_acc_rms``, ``body_acc_peak`` [m/s²], ``a_w`` (ISO 2631-1
    weighted r.m.s.) [m/s²], ``bridge_acc_peak`` (deck, over the quarter and mid-span
    points) [m/s²], ``bridge_disp_peak`` (mid-span) [m], ``min_contact_force`` [N]; at
    the last step also ``sperling_wz``, ``en1990_level`` and ``bridge_acc_peak_en1990`` (deck
    acceleration low-passed at ``max(30 Hz, 1.5 f1, f3)`` as EN 1990 A2 prescribes).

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

    ``backend`` (not a configuration key: it changes speed, not the model):

    | backend | solver | step cost (default id) |
    |---|---|---|
    | ``"compiled"`` | :mod:`ttb_env.envs.kernel`: shapes tabulated (quintic Hermite, ~1e-10 relative), the whole control interval in one numba call | ~0.1 ms |
    | ``"exact"`` | :class:`~ttb_env.solver.cms.CMSSolver` (analytic shapes) with numpy bookkeeping; needed for rendering and for reading ``env.solver`` as a ``CMSSolver`` | ~1 ms |
    | ``"auto"`` (default) | ``"compiled"`` if numba is installed and ``render_mode`` is None, else ``"exact"`` | |

    Both give the same episodes to ~1e-9 relative (tested to 1e-6, ``docs/performance.md``).
    With ``"compiled"``, ``env.solver`` is the underlying one-env
    :class:`~ttb_env.solver.batched.BatchedCMSSolver` and a non-finite state ends the episode
    as a safety violation (the exact solver raises ``FloatingPointError``).

    ## Version History
    * v0: initial release; ``backend`` added (same dynamics, compiled by default).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 25}

    BACKENDS = ("auto", "compiled", "exact")

    def __init__(self, render_mode: str | None = None, backend: str = "auto", **kwargs):
        EzPickle.__init__(self, render_mode=render_mode, backend=backend, **kwargs)
        cfg = default_config()
        unknown = set(kwargs) - set(cfg)
        if unknown:
            raise ValueError(f"TrainTrackBridgeEnv: unknown keyword(s) {sorted(unknown)}; valid: {sorted(cfg)}")
        cfg.update(kwargs)
        self.config = cfg
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode = {render_mode!r} is invalid: valid values are None, 'rgb_array'")
        self.render_mode = render_mode
        if backend not in self.BACKENDS:
            raise ValueError(f"backend = {backend!r} is invalid: valid values are {list(self.BACKENDS)}")
        if backend == "auto":
            from ..solver.batched import numba_available

            backend = "compiled" if numba_available() and render_mode is None else "exact"
        elif backend == "compiled" and render_mode is not None:
            raise ValueError(f"backend = 'compiled' is invalid with render_mode = {render_mode!r}: "
                             f"rendering needs backend = 'exact'")
        self.backend = backend
        self._setup(cfg)
        self._core = None
        if backend == "compiled":
            from .vector import TrainTrackBridgeVectorEnv

            self._core = TrainTrackBridgeVectorEnv(1, backend="numba", **kwargs)
            self._active = np.ones(1, bool)

    # ---------------------------------------------------------------- construction

    def _setup(self, cfg):
        veh = cfg["vehicle"]
        spacing = cfg["vehicle_spacing"]
        if isinstance(veh, str):
            if veh not in VEHICLE_PRESETS:
                raise ValueError(f"vehicle = {veh!r} is invalid: valid presets are {sorted(VEHICLE_PRESETS)}")
            veh, preset_len = VEHICLE_PRESETS[veh]
            spacing = preset_len if spacing is None else spacing
        if not isinstance(veh, (FullCarVehicle, RigidCarVehicle)):
            raise ValueError(f"vehicle = {veh!r} is invalid: the environment needs a car body with pitch "
                             f"(a FullCarVehicle or RigidCarVehicle, or one of their presets)")
        if spacing is None:
            raise ValueError("vehicle_spacing = None is invalid for a vehicle object: give the spacing [m]")
        train = TrainParams(veh, cfg["n_vehicles"], float(spacing))
        lo, hi = _pair("speed_range", cfg["speed_range"], 0.0)
        if lo <= 0:
            _bad("speed_range", cfg["speed_range"], "0 < v_min <= v_max [m/s]")
        self.speed_range = (lo, hi)
        bridge = BridgeParams(cfg["bridge_lb"], cfg["bridge_E"], cfg["bridge_I"], cfg["bridge_mass"],
                              cfg["bridge_damping"])
        probe = TrackParams(cfg["rail_EI"], cfg["rail_mass"], cfg["rail_damping"], cfg["kf"], cfg["cf"], 1e6)
        self.l0_min = probe.l0_min
        l0 = cfg["approach_length"]
        need = train.length + 2.0 * self.l0_min
        if l0 is None:
            l0 = approach_length_auto(train.length, self.l0_min)
        elif not (isinstance(l0, (int, float)) and math.isfinite(l0) and l0 >= need):
            _bad("approach_length", l0, f"[{need:.4g}, inf) [m] (train length + 2 l0_min), or None")
        track = TrackParams(cfg["rail_EI"], cfg["rail_mass"], cfg["rail_damping"], cfg["kf"], cfg["cf"], float(l0))
        dt = cfg["dt"]
        solver = SolverParams(mb=cfg["mb"], mr=cfg["mr"], dt=dt, window="rail", initial="static")
        ci = cfg["control_interval"]
        if not (isinstance(ci, (int, float)) and math.isfinite(ci) and ci > 0):
            _bad("control_interval", ci, "(0, inf) [s], a multiple of dt")
        n_sub = int(round(ci / solver.dt))
        if n_sub < 1 or abs(n_sub * solver.dt - ci) > 1e-9 * ci:
            _bad("control_interval", ci, f"a positive multiple of dt = {solver.dt} [s]")
        self.n_sub = n_sub
        # start: last axle l0_min from the left clamp; end: last axle l0_min past the right support
        x_start = -track.l0 + self.l0_min + train.length
        self.x_end_last = bridge.lb + self.l0_min
        self.base_scenario = Scenario(bridge, track, train, lo, x_start, solver)
        self.track_model = TrackBridgeModel(bridge, track, solver.mb, solver.mr, solver.n_quad)

        irr = cfg["irregularity"]
        if irr != "none" and irr not in SPECTRA:
            _bad("irregularity", irr, f"'none' or one of {list(SPECTRA)}")
        self._irr_default = irr
        self._irr_scale = _nonneg("irregularity_scale", cfg["irregularity_scale"])
        self._irr_band = _pair("irregularity_band", cfg["irregularity_band"], 0.0)
        self._irr_ramp = _nonneg("irregularity_ramp", cfg["irregularity_ramp"])
        self._irr_n = cfg["irregularity_components"]

        # actuation
        probe_solver = CMSSolver(self.base_scenario, track_model=self.track_model)
        self.vehicle_model = vm = probe_solver.vehicle
        if cfg["controlled"] == "secondary":
            mask = vm.secondary.copy()
        elif cfg["controlled"] == "all":
            mask = np.ones(vm.n_e, bool)
        else:
            _bad("controlled", cfg["controlled"], "'secondary' or 'all'")
        self.ctrl_mask = mask
        self.ctrl_idx = np.flatnonzero(mask)
        self.n_ctrl = mask.sum()
        self.Nv = train.n_vehicles
        self.k_range = _pair("k_range", cfg["k_range"], 0.0, strict_low=True, around_one=True)
        self.c_range = _pair("c_range", cfg["c_range"], 0.0, around_one=True)
        for name in ("a_ref", "stroke_limit"):
            if _nonneg(name, cfg[name]) <= 0:
                _bad(name, cfg[name], "(0, inf)")
        for name in ("w_pitch", "w_stroke", "w_effort", "safety_penalty", "safety_stroke_factor"):
            _nonneg(name, cfg[name])
        if cfg["reward_weighting"] not in ("Wk", "none"):
            _bad("reward_weighting", cfg["reward_weighting"], "'Wk' or 'none'")
        ib, ip, _ = vm.bodies[0]
        self._body_z, self._body_p = ib, ip
        self.L_pivot = 0.5 * (veh.bogie_distance if isinstance(veh, FullCarVehicle) else veh.lv)

        n_act = 2 * self.Nv * self.n_ctrl
        self.action_space = spaces.Box(-1.0, 1.0, (n_act,), np.float32)
        n_obs = self.Nv * (2 + 4 * self.n_ctrl) + 2
        if cfg["velocity_estimates"]:
            n_obs += 2 * self.Nv
        if cfg["full_state"]:
            n_obs += 2 * probe_solver.n
        self.observation_space = spaces.Box(-np.inf, np.inf, (n_obs,), np.float32)
        self.fs = 1.0 / solver.dt
        self._filter = comfort.WeightingFilter(self.fs, "Wk")  # designed once (~2 ms), reset per episode
        self.solver = None
        self.profile = None

    # ---------------------------------------------------------------- gymnasium API

    def reset(self, *, seed=None, options=None):
        """Start a passage.  ``options``: ``speed`` [m/s], ``irregularity`` (spectrum name or
        ``"none"``), ``irregularity_seed`` (int) override the episode's random draws."""
        super().reset(seed=seed)
        options = dict(options or {})
        bad = set(options) - {"speed", "irregularity", "irregularity_seed"}
        if bad:
            raise ValueError(f"reset options {sorted(bad)} are invalid: valid are speed, irregularity, "
                             f"irregularity_seed")
        v, irr, irr_seed = self.draw_episode(self.np_random, options)
        self.episode_irregularity, self.episode_irregularity_seed = irr, irr_seed
        if self._core is not None:
            return self._reset_compiled(v, irr, irr_seed)
        self.scenario = self.base_scenario.replace(speed=v)
        tr = self.scenario.track
        if irr == "none" or self._irr_scale == 0:
            self.profile = None
        else:
            # tabulate wherever an axle can be while the solver evaluates its look-ahead chunk
            x_lo = -tr.l0 - self.base_scenario.train.length - 10.0
            x_hi = self._irr_x_hi(v)
            self.profile = IrregularityProfile.sample(
                irr, np.random.default_rng(irr_seed), x_lo, x_hi,
                wavelength_band=self._irr_band, n_components=self._irr_n, scale=self._irr_scale)
            self.profile.precompute()
        self.solver = s = CMSSolver(self.scenario, self.profile, self.track_model, self._irr_ramp)
        self.speed = v
        d_last = s.d[-1]
        self.distance = self.x_end_last + d_last - self.scenario.x0
        self.n_steps_episode = int(math.ceil(self.distance / v / (s.dt * self.n_sub) - 1e-9))
        self._u = np.zeros(self.action_space.shape, np.float32)
        self._filter.reset()
        self._v_est = np.zeros(2 * self.Nv)  # leaky-integrated [a_z; L theta''] of every car [m/s]
        self._n_clipped = 0
        self._elapsed = 0
        n_tot = self.n_steps_episode * self.n_sub + 1
        self._rec_az = np.zeros((n_tot, self.Nv))
        self._rec_deck = np.zeros((n_tot, 3))
        self._rec_i = 0
        self._sum_az2 = np.zeros(self.Nv)
        self._sum_aw2 = np.zeros(self.Nv)
        self._peak_az = np.zeros(self.Nv)
        self._bridge_acc_peak = 0.0
        self._bridge_disp_peak = 0.0
        self._min_contact = math.inf
        self._max_stroke = 0.0
        self._effort_sum = 0.0
        self._xb = np.array([0.25, 0.5, 0.75]) * self.scenario.bridge.lb
        self._rows_b = s.tb.shape_bridge(self._xb)
        self._record_sample(*self._body_signals())
        self._update_track_metrics()
        return self._obs(), self._info(0.0, 0.0, 0.0, 0.0, False)

    @property
    def scenario(self):
        """The episode's :class:`~ttb_env.params.Scenario` (``base_scenario`` at the episode's speed [m/s])."""
        if getattr(self, "_scenario", None) is None:
            self._scenario = self.base_scenario.replace(speed=getattr(self, "speed", self.base_scenario.speed))
        return self._scenario

    @scenario.setter
    def scenario(self, value):
        self._scenario = value

    def draw_episode(self, rng, options):
        """Speed [m/s], irregularity name and irregularity seed of the next episode, drawn from
        ``rng`` (speed uniform in ``speed_range``, then the seed) unless ``options`` fix them."""
        v = float(rng.uniform(*self.speed_range))
        irr_seed = int(rng.integers(2**31))
        if "speed" in options:
            v = float(options["speed"])
            if not (math.isfinite(v) and v > 0):
                _bad("options['speed']", options["speed"], "(0, inf) [m/s]")
        irr = options.get("irregularity", self._irr_default)
        if irr != "none" and irr not in SPECTRA:
            _bad("options['irregularity']", irr, f"'none' or one of {list(SPECTRA)}")
        if "irregularity_seed" in options:
            irr_seed = int(options["irregularity_seed"])
        return v, irr, irr_seed

    def step(self, action):
        if self.solver is None:
            raise RuntimeError("call reset() before step()")
        a = np.ascontiguousarray(action, dtype=np.float64).reshape(-1)
        if a.shape != self.action_space.shape:
            raise ValueError(f"action shape {a.shape} is invalid: expected {self.action_space.shape}")
        if self._core is not None:  # checks finiteness and clips in the compiled step
            return self._step_compiled(a)
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action = {a!r} is invalid: every command must be finite, in [-1, 1]")
        clipped = int(np.count_nonzero(np.abs(a) > 1.0))
        self._n_clipped += clipped
        a = np.clip(a, -1.0, 1.0)
        self._u = a.astype(np.float32)
        self._apply(a)
        s = self.solver
        ms_z = np.zeros(self.Nv)
        ms_p = np.zeros(self.Nv)
        weighted = self.config["reward_weighting"] == "Wk"
        safe = True
        for _ in range(self.n_sub):
            s.step()
            az, ap, wz, wp = self._body_signals()
            self._record_sample(az, ap, wz, wp)
            ms_z += (wz if weighted else az) ** 2
            ms_p += (wp if weighted else ap) ** 2
            self._update_track_metrics()
            if not np.all(np.isfinite(s.q)):
                safe = False
                break
        ms_z /= self.n_sub
        ms_p /= self.n_sub
        cfg = self.config
        r_acc = float(np.mean(ms_z + cfg["w_pitch"] * ms_p) / cfg["a_ref"] ** 2)
        stroke, rate = susp = s.suspension_state()
        sc = stroke[:, self.ctrl_idx] / cfg["stroke_limit"]
        r_stroke = float(np.mean(np.maximum(0.0, np.abs(sc) - 1.0) ** 2))
        r_effort = float(np.mean(a**2))
        self._elapsed += 1
        self._effort_sum += r_effort
        self._max_stroke = max(self._max_stroke, float(np.abs(stroke[:, self.ctrl_idx]).max()))
        lift_off = self._min_contact < 0.0
        over_stroke = bool(np.any(np.abs(sc) > cfg["safety_stroke_factor"]))
        violation = (not safe) or lift_off or over_stroke or not math.isfinite(r_acc)
        r_safety = -cfg["safety_penalty"] if violation else 0.0
        if not math.isfinite(r_acc):
            r_acc = 0.0
        reward = -(r_acc + cfg["w_stroke"] * r_stroke + cfg["w_effort"] * r_effort) + r_safety
        x_last = s.axle_positions(s.t)[-1]
        done = violation or x_last >= self.x_end_last - 1e-9
        info = self._info(r_acc, r_stroke, r_effort, r_safety, done)
        info["clipped"] = clipped
        info["safety_violation"] = bool(violation)
        info["lift_off"] = bool(lift_off)
        info["over_stroke"] = over_stroke
        obs = self._obs(susp) if safe else np.zeros(self.observation_space.shape, np.float32)
        return obs, float(reward), bool(done), False, info

    # ---------------------------------------------------------------- compiled backend

    def _reset_compiled(self, v, irr, irr_seed):
        core = self._core
        core._reset_envs(np.array([0]), [None], {"speed": v, "irregularity": irr, "irregularity_seed": irr_seed})
        self.solver = core.solver
        self.speed = v
        self._scenario = None  # (built on first use: ~40 us per reset otherwise)
        self.profile = core.episode_profiles[0]
        self.distance = core.distance
        self.n_steps_episode = int(core._n_steps_episode[0])
        self._elapsed = 0
        c = core
        info = {"reward_acc": 0.0, "reward_stroke": 0.0, "reward_effort": 0.0, "reward_safety": 0.0,
                "n_clipped": 0, "t": float(c.solver.t[0]), "speed": v,
                "body_acc_rms": math.sqrt(float(c._sum_az2[0].max())), "body_acc_peak": float(c._peak_az[0].max()),
                "a_w": math.sqrt(float(c._sum_aw2[0].max())), "bridge_acc_peak": float(c._bridge_acc_peak[0]),
                "bridge_disp_peak": float(c._bridge_disp_peak[0]), "min_contact_force": float(c._min_contact[0]),
                "max_stroke": 0.0, "control_effort": 0.0}
        return core._obs[0].copy(), info

    def _step_compiled(self, a):
        """One step on the compiled core (``a``: float64 commands of the right shape)."""
        core = self._core
        o = core._interval(a[None], self._active)[0].tolist()
        if o[19]:
            raise ValueError(f"action = {a!r} is invalid: every command must be finite, in [-1, 1]")
        self._elapsed += 1
        done = o[8] > 0.5
        info = {"reward_acc": o[1], "reward_stroke": o[2], "reward_effort": o[3], "reward_safety": o[4],
                "n_clipped": int(core._n_clipped[0]), "t": o[17], "speed": self.speed,
                "body_acc_rms": o[9], "body_acc_peak": o[10], "a_w": o[11], "bridge_acc_peak": o[12],
                "bridge_disp_peak": o[13], "min_contact_force": o[14], "max_stroke": o[15],
                "control_effort": o[16]}
        if done:
            info["sperling_wz"], info["bridge_acc_peak_en1990"], info["en1990_level"] = core._final_info(0)
        info["clipped"] = int(o[18])
        info["safety_violation"] = o[5] > 0.5
        info["lift_off"] = o[6] > 0.5
        info["over_stroke"] = o[7] > 0.5
        return core._obs[0].copy(), o[0], done, False, info

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        from .render import render_rgb

        return render_rgb(self)

    # ---------------------------------------------------------------- internals

    def command_to_setting(self, u_k, u_c):
        """Map commands in [-1, 1] (shape (Nv, n_ctrl)) to stiffness [N/m] and damping [N s/m] of all elements."""
        k0 = self.vehicle_model.k0[self.ctrl_idx]
        c0 = self.vehicle_model.c0[self.ctrl_idx]
        k = np.tile(self.vehicle_model.k0, (self.Nv, 1))
        c = np.tile(self.vehicle_model.c0, (self.Nv, 1))
        k[:, self.ctrl_idx] = k0 * _scale(u_k, *self.k_range)
        c[:, self.ctrl_idx] = c0 * _scale(u_c, *self.c_range)
        return k, c

    def _apply(self, a):
        m = self.Nv * self.n_ctrl
        k, c = self.command_to_setting(a[:m].reshape(self.Nv, -1), a[m:].reshape(self.Nv, -1))
        s = self.solver
        if not (np.array_equal(k, s.k) and np.array_equal(c, s.c)):
            s.set_suspension(k=k, c=c)

    def _body_signals(self):
        s = self.solver
        _, _, acc = s.vehicle_state()
        az = acc[:, self._body_z]
        ap = acc[:, self._body_p] * self.L_pivot
        both = np.concatenate([az, ap])
        dt = self.solver.dt
        self._v_est += dt * (both - 2 * np.pi * VEL_HP_HZ * self._v_est)
        w = self._filter.step(both)
        return az, ap, w[: self.Nv], w[self.Nv:]

    def _record_sample(self, az, ap, wz, wp):
        i = self._rec_i
        if i < len(self._rec_az):
            self._rec_az[i] = az
        self._rec_i = i + 1
        self._sum_az2 += az**2
        self._sum_aw2 += wz**2
        np.maximum(self._peak_az, np.abs(az), out=self._peak_az)

    def _update_track_metrics(self):
        s = self.solver
        deck = self._rows_b @ s.qdd[: s.nB]
        i = self._rec_i - 1
        if 0 <= i < len(self._rec_deck):
            self._rec_deck[i] = deck
        acc = np.abs(deck).max()
        disp = abs(self._rows_b[1] @ s.q[: s.nB])
        self._bridge_acc_peak = max(self._bridge_acc_peak, float(acc))
        self._bridge_disp_peak = max(self._bridge_disp_peak, float(disp))
        self._min_contact = min(self._min_contact, float(s.contact_forces().min()))

    def _obs(self, susp=None):
        s = self.solver
        cfg = self.config
        _, _, acc = s.vehicle_state()
        stroke, rate = s.suspension_state() if susp is None else susp
        m = self.Nv * self.n_ctrl
        per = np.concatenate([
            acc[:, [self._body_z]] / A_SCALE,
            acc[:, [self._body_p]] * self.L_pivot / A_SCALE,
            stroke[:, self.ctrl_idx] / cfg["stroke_limit"],
            rate[:, self.ctrl_idx] / RATE_SCALE,
            self._u[:m].reshape(self.Nv, -1),
            self._u[m:].reshape(self.Nv, -1),
        ], axis=1).ravel()
        x_last = s.axle_positions(s.t)[-1]
        frac = (x_last - (self.scenario.x0 - s.d[-1])) / (self.x_end_last - (self.scenario.x0 - s.d[-1]))
        parts = [per, [min(max(frac, 0.0), 1.0), self.speed / SPEED_SCALE]]
        if cfg["velocity_estimates"]:
            parts.append(self._v_est / VEL_SCALE)
        if cfg["full_state"]:
            parts += [s.q, s.qd]
        return np.concatenate(parts).astype(np.float32)

    def _info(self, r_acc, r_stroke, r_effort, r_safety, final):
        n = max(self._rec_i, 1)
        info = {
            "reward_acc": r_acc, "reward_stroke": r_stroke, "reward_effort": r_effort, "reward_safety": r_safety,
            "n_clipped": self._n_clipped, "t": float(self.solver.t), "speed": self.speed,
            "body_acc_rms": float(np.sqrt(self._sum_az2 / n).max()),
            "body_acc_peak": float(self._peak_az.max()),
            "a_w": float(np.sqrt(self._sum_aw2 / n).max()),
            "bridge_acc_peak": self._bridge_acc_peak,
            "bridge_disp_peak": self._bridge_disp_peak,
            "min_contact_force": self._min_contact,
            "max_stroke": self._max_stroke,
            "control_effort": self._effort_sum / max(self._elapsed, 1),
        }
        if final:
            rec = self._rec_az[: min(self._rec_i, len(self._rec_az))]
            wz = comfort.sperling_wz(rec, self.fs) if len(rec) > 16 else [0.0]  # (one value per car)
            info["sperling_wz"] = float(max(wz))
            info["bridge_acc_peak_en1990"] = self._deck_acc_en1990()
            info["en1990_level"] = comfort.en1990_comfort_level(info["body_acc_peak"])
        return info

    def _irr_x_hi(self, v):
        """End [m] of the irregularity tabulation: the solver's look-ahead chunk at ``max(v, v_max)``
        (the same grid every episode of the speed range, so its transform plan is reused)."""
        bs = self.base_scenario
        return bs.bridge.lb + bs.track.l0 + max(v, self.speed_range[1]) * CMSSolver.CHUNK * bs.solver.dt + 10.0

    def en1990_sos(self):
        """Second-order sections of the EN 1990 A2 deck-acceleration low-pass (4th-order Butterworth at
        ``max(30 Hz, 1.5 f1, f3)``, capped at 0.45 of the sampling rate), designed once."""
        if getattr(self, "_en_sos", None) is None:
            from scipy.signal import butter

            b = self.base_scenario.bridge
            fc = min(max(30.0, 1.5 * b.frequency(1), b.frequency(3)), 0.45 * self.fs)
            self._en_sos = butter(4, fc, fs=self.fs, output="sos")
        return self._en_sos

    def _deck_acc_en1990(self) -> float:
        """Peak deck acceleration [m/s²] low-passed (4th-order Butterworth, causal) at EN 1990 A2's
        ``max(30 Hz, 1.5 f1, f3)`` (capped at 0.45 of the sampling rate)."""
        from scipy.signal import sosfilt

        rec = self._rec_deck[: min(self._rec_i, len(self._rec_deck))]
        if len(rec) < 8:
            return float(np.abs(rec).max()) if len(rec) else 0.0
        return float(np.abs(sosfilt(self.en1990_sos(), rec, axis=0)).max())

    def recorded_body_acceleration(self):
        """Time [s], shape (n,), and car-body centre vertical acceleration [m/s²], shape (n, Nv), since reset."""
        if self._core is not None:
            c = self._core
            n = int(min(c._rec_i[0], c._n_tot[0]))
            return self.solver.t_start[0] + self.solver.dt * np.arange(n), c._rec_az[0, :n].copy()
        n = min(self._rec_i, len(self._rec_az))
        return self.solver.t_start + self.solver.dt * np.arange(n), self._rec_az[:n].copy()

    def close(self):
        self.solver = None


# --------------------------------------------------------------------------- helpers


def _scale(u, lo, hi):
    """Piecewise-linear map of commands [-1, 1] -> multiples [lo, hi] of the passive value, 0 -> 1."""
    u = np.asarray(u, float)
    return np.where(u >= 0, 1.0 + u * (hi - 1.0), 1.0 + u * (1.0 - lo))


def _bad(name, value, valid):
    raise ValueError(f"TrainTrackBridgeEnv: {name} = {value!r} is invalid: valid range is {valid}")


def _nonneg(name, value):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
        _bad(name, value, "[0, inf)")
    return float(value)


def _pair(name, value, low, strict_low=False, around_one=False):
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        _bad(name, value, "a pair (low, high) of finite numbers")
    ok = math.isfinite(lo) and math.isfinite(hi) and lo <= hi and (lo > low if strict_low else lo >= low)
    if around_one:
        ok = ok and lo <= 1.0 <= hi
    if not ok:
        _bad(name, value, f"a pair {'(' if strict_low else '['}{low}, ...) with low <= high"
                          + (" and low <= 1 <= high" if around_one else ""))
    return lo, hi
