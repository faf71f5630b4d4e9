"""The control task of one env id: its configuration validated and everything derived from it.

:class:`Task` turns a configuration (:func:`ttb_env.envs.config.default_config` plus overrides)
into the model (scenario, modal track model, vehicle model), the action and observation spaces,
the controlled elements, the episode draws (speed, irregularity) and the episode's geometry.
The single env, the vector env and the core share one ``Task``; nothing here steps anything.
"""

from __future__ import annotations

import math
import numbers

import numpy as np
from gymnasium import spaces

from ..line import LINE_PRESETS, Line, LineScenario, l0_min, load_line
from ..params import (HARDWARE_PRESETS, V_MAX, BridgeParams, FullCarVehicle, RigidCarVehicle, Scenario, SolverParams,
                      SuspensionHardware, TrackParams, TrainParams, VEHICLE_PRESETS, WRONG_UNITS, check_time_step)
from ..physics.irregularity import SPECTRA, IrregularityProfile
from ..physics.line_track import LineTrackModel
from ..physics.track import TrackBridgeModel
from ..physics.vehicles import build_vehicle
from ..solver.batched_line import line_keys
from ..solver.cms import CMSSolver
from .config import approach_length_auto, default_config
from .observation import command_to_multiple, observation_layout

#: reset options an episode draw accepts
RESET_OPTIONS = ("speed", "irregularity", "irregularity_seed")


class Task:
    """Validated configuration of one environment and the model it defines.

    Parameters
    ----------
    **kwargs
        Keys of :func:`~ttb_env.envs.config.default_config` (units there); unknown keys raise (``backend``, an
        env keyword until issue 33, takes its one value ``"compiled"`` only).

    Attributes
    ----------
    config : dict
        The full configuration.
    base_scenario : Scenario or LineScenario
        Bridge, track, train, solver at the lowest speed of ``speed_range``; the train's last axle
        ``l0_min`` from the left clamp (``x0`` [m]).  Over a line (``line`` given): the line with the
        ring rail, the train's last axle ``l0_min`` from the line's start.
    track_model : TrackBridgeModel or LineTrackModel
        Modal matrices of the bridge and rail (``mb``, ``mr`` modes), or of the line's spans and ring.
    line : Line or None
        The line (None: one span).
    line_keys, key_index : list, dict
        Over a line: its configurations (spans in the model) in order, and their indices.
    vehicle_model : VehicleModel
        Matrices of one vehicle (:func:`ttb_env.physics.vehicles.build_vehicle`).
    Nv, n_ctrl, ctrl_idx : int, int, ndarray
        Cars, controlled elements per car and their indices among the vehicle's elements.
    k_range, c_range : (float, float)
        Command bounds as multiples of the passive stiffness and damping.
    n_sub : int
        Newmark steps per control interval.
    x_end_last : float
        Position [m] of the last axle at which the episode ends (``l0_min`` past the right support;
        over a line ``l0_min`` before its end).
    L_pivot : float
        Half the bogie-pivot distance (full car) or of the suspension distance (2-DOF car) [m].
    fs : float
        Solver sampling rate ``1 / dt`` [Hz].
    action_space, observation_space : gymnasium.spaces.Box
    observation_layout : ObservationLayout
        Named indices and scales of the observation (:func:`~ttb_env.envs.observation.observation_layout`).
    track_k, track_x, track_d : int, ndarray, ndarray
        Track preview (``track_preview_*`` keys): points per car, their distances ahead of a car's leading
        wheelset [m] (K,) and each car's leading wheelset's distance behind the first axle [m] (Nv,).
    track_grid : (float, float, int)
        The survey's grid ``x_first + i h`` [m], ``i < n``: from behind the train at the start to
        ``track_preview_distance`` past the first axle's last position at any speed (``(0, 1, 1)`` without).
    """

    def __init__(self, **kwargs):
        backend = kwargs.pop("backend", "compiled")  # (an env keyword until issue 33: the exact physics is gone)
        if backend != "compiled":
            raise ValueError(f"backend = {backend!r} is invalid: the envs step only the compiled physics (valid value: "
                             f"'compiled', or leave it out); the exact reference is `ttb simulate --exact`, "
                             f"simulate(..., physics='exact') or CMSSolver")
        cfg = default_config()
        unknown = set(kwargs) - set(cfg)
        if unknown:
            raise ValueError(f"TrainTrackBridgeEnv: unknown keyword(s) {sorted(unknown)}; valid: {sorted(cfg)}")
        cfg.update(kwargs)
        self.config = cfg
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
        train = TrainParams(veh, cfg["n_vehicles"], spacing)  # (validated there, naming TrainParams.spacing)
        lo, hi = _pair("speed_range", cfg["speed_range"], 0.0)
        if not V_MIN <= lo <= hi <= V_MAX:
            _bad("speed_range", cfg["speed_range"], f"{V_MIN:g} <= v_min <= v_max <= {V_MAX:g} [m/s]")
        self.speed_range = (lo, hi)
        solver = SolverParams(mb=cfg["mb"], mr=cfg["mr"], dt=cfg["dt"], window="rail", initial="static")
        ci = cfg["control_interval"]
        if not (_real(ci) and math.isfinite(ci) and ci > 0):
            _bad("control_interval", ci, "(0, inf) [s], a multiple of dt")
        n_sub = int(round(ci / solver.dt))
        if n_sub < 1 or abs(n_sub * solver.dt - ci) > 1e-9 * ci:
            _bad("control_interval", ci, f"a positive multiple of dt = {solver.dt} [s]")
        self.n_sub = n_sub
        self.line = _as_line(cfg["line"])
        if self.line is None:
            self._one_span(cfg, train, solver, lo, hi)
        else:
            self._on_line(cfg, train, solver, lo, hi)

        irr = cfg["irregularity"]
        if irr != "none" and irr not in SPECTRA:
            _bad("irregularity", irr, f"'none' or one of {list(SPECTRA)}")
        self.irr_default = irr
        self.irr_scale = _bounded("irregularity_scale", cfg["irregularity_scale"], 0.0, IRR_SCALE_MAX, "-")
        self.irr_band = band = _pair("irregularity_band", cfg["irregularity_band"], 0.0)
        if not IRR_WAVELENGTH[0] <= band[0] < band[1] <= IRR_WAVELENGTH[1]:
            _bad("irregularity_band", cfg["irregularity_band"],
                 f"a pair (low, high) with {IRR_WAVELENGTH[0]:g} <= low < high <= {IRR_WAVELENGTH[1]:g} [m] (track "
                 f"geometry; shorter waves are rail roughness, longer ones the alignment){WRONG_UNITS}")
        self.irr_ramp = _bounded("irregularity_ramp", cfg["irregularity_ramp"], 0.0, RAMP_MAX, "s")
        self.irr_n = n_irr = cfg["irregularity_components"]
        if isinstance(n_irr, bool) or not isinstance(n_irr, numbers.Integral) or not 1 <= n_irr <= 100_000:
            _bad("irregularity_components", n_irr, "an integer in [1, 100000]")

        # actuation
        self.vehicle_model = vm = build_vehicle(veh)
        if cfg["controlled"] == "secondary":
            mask = vm.secondary.copy()
        elif cfg["controlled"] == "all":
            mask = np.ones(vm.n_e, bool)
        else:
            _bad("controlled", cfg["controlled"], "'secondary' or 'all'")
        self.ctrl_mask = mask
        self.ctrl_idx = np.flatnonzero(mask)
        self.n_ctrl = int(mask.sum())
        self.Nv = train.n_vehicles
        self.k_range = _pair("k_range", cfg["k_range"], 0.0, strict_low=True, around_one=True)
        self.c_range = _pair("c_range", cfg["c_range"], 0.0, around_one=True)
        for name, (lo_, hi_, unit) in REWARD_SCALES.items():
            _bounded(name, cfg[name], lo_, hi_, unit)
        for name in ("w_pitch", "w_stroke", "w_effort", "safety_penalty", "safety_stroke_factor"):
            _bounded(name, cfg[name], 0.0, WEIGHT_MAX, "-")
        if cfg["reward_weighting"] not in ("Wk", "Wb", "none"):
            _bad("reward_weighting", cfg["reward_weighting"], "'Wk', 'Wb' or 'none'")
        self._hardware(cfg, vm)
        ib, ip, _ = vm.bodies[0]
        self.body_z, self.body_p = ib, ip
        self.L_pivot = 0.5 * (veh.bogie_distance if isinstance(veh, FullCarVehicle) else veh.lv)

        n_act = 2 * self.Nv * self.n_ctrl
        self.action_space = spaces.Box(-1.0, 1.0, (n_act,), np.float32)
        self.n_state = self.track_model.nB + self.Nv * vm.n_i
        self.line_info = self.line is not None and bool(cfg["line_info"])
        self._preview(cfg, veh, train)
        self._track_preview(cfg, train)
        self.observation_layout = observation_layout(self.Nv, self.n_ctrl, bool(cfg["velocity_estimates"]),
                                                     bool(cfg["full_state"]), self.n_state, cfg["stroke_limit"],
                                                     self.line_info, self.actuator_lag, self.preview_D.size,
                                                     self.preview_k, self.track_x if self.track_k else None)
        self.observation_space = spaces.Box(-np.inf, np.inf, (self.observation_layout.n_obs,), np.float32)
        self.fs = 1.0 / solver.dt
        self._en_sos = None
        self._grids = {}  # visited_grid's answers, by (components' array, speed [m/s]): (that array, grid)
        self.d_last = d_last = float(np.array(train.axle_distances)[-1])  #: first to last axle [m]
        self.x0 = self.base_scenario.x0          #: first axle at the start [m]
        self.x_first_last = self.x0 - d_last     #: last axle at the start [m]
        self.distance = self.x_end_last + d_last - self.x0  #: travel of an episode [m]
        self.track_grid = (0.0, 1.0, 1)
        if self.track_k:
            lo, hi = self.visit_range(V_MAX)  # (every speed an episode may take)
            h = self.track_spacing
            self.track_grid = (lo, h, int(math.ceil((hi + self.track_x[-1] - lo) / h)) + 2)

    def _preview(self, cfg, veh, train):
        """The preview observation: ``preview_k`` samples per bogie of the first car's front-bogie vertical
        acceleration, at ``preview_x`` [m] ahead of each other bogie, whose distances behind the first car's
        front bogie are ``preview_D`` [m] (car-major: front, rear bogie); ``preview_dof``: that DOF's index."""
        K, H = cfg["preview"], cfg["preview_horizon"]
        if isinstance(K, bool) or not isinstance(K, numbers.Integral) or not 0 <= K <= 20:
            _bad("preview", K, "an integer in [0, 20] (samples per bogie)")
        self.preview_k = int(K)
        self.preview_D = np.zeros(0)
        self.preview_x = np.zeros(0)
        self.preview_dof = 0
        if K == 0:
            return
        if not isinstance(veh, FullCarVehicle):
            _bad("preview", K, "0 for a vehicle without bogies (the preview is the first car's front-bogie "
                               "acceleration)")
        two_L = veh.bogie_distance
        if not (_real(H) and 0.0 < H <= two_L):
            _bad("preview_horizon", H, f"(0, {two_L:g}] [m] (at most the bogie distance)")
        spacing = train.spacing
        D = [j * spacing + b * two_L for j in range(train.n_vehicles) for b in (0, 1)]
        self.preview_D = np.array(D[1:], float)
        self.preview_x = np.linspace(0.0, float(H), K) if K > 1 else np.array([float(H)])
        self.preview_dof = self.track_model.nB + 2  # z_f of the first car (full car: body z, pitch, front bogie z)

    def _track_preview(self, cfg, train):
        """The track preview's keys: ``track_k`` points per car at ``track_x`` [m] ahead of each car's leading
        wheelset (``track_d`` [m] behind the first axle), the survey's spacing, noise and position error [m]."""
        K, D = cfg["track_preview_points"], cfg["track_preview_distance"]
        if isinstance(K, bool) or not isinstance(K, numbers.Integral) or not 0 <= K <= 100:
            _bad("track_preview_points", K, "an integer in [0, 100] (points per car)")
        self.track_k = int(K)
        D = _bounded("track_preview_distance", D, 0.0, 1000.0, "m")
        self.track_spacing = _bounded("track_preview_spacing", cfg["track_preview_spacing"], 0.01, 10.0, "m")
        self.track_noise = _bounded("track_preview_noise", cfg["track_preview_noise"], 0.0, 0.1, "m r.m.s.")
        self.track_position_error = _bounded("track_preview_position_error", cfg["track_preview_position_error"],
                                             0.0, 100.0, "m r.m.s.")
        self.track_x = np.linspace(0.0, D, K) if K > 1 else np.full(K, D)
        lead = min(train.vehicle.axle_offsets)
        self.track_d = np.array([j * train.spacing + lead for j in range(train.n_vehicles)], float)

    def survey(self, profile, irr_seed):
        """The episode's survey of the track on :attr:`track_grid` (n,) [m]: ``profile`` (None: flat) where the
        train believes each grid point is, ``r(x_i + delta)``, plus independent errors of r.m.s.
        ``track_preview_noise`` at every point; ``delta`` [m], the train's position error, one normal draw of
        r.m.s. ``track_preview_position_error``.  Both are drawn from ``irr_seed``'s own stream
        (:data:`SURVEY_STREAM`): the episode's draws from the env's generator are those of the v1 ids, and a track
        (a seed) has one survey.  The irregularity's fade-in (``irregularity_ramp``) is not in it."""
        x_first, h, n = self.track_grid
        rng = np.random.default_rng([int(irr_seed), SURVEY_STREAM])
        delta = rng.normal(0.0, self.track_position_error)
        table = rng.normal(0.0, self.track_noise, n)
        if profile is not None:
            table += profile(x_first + h * np.arange(n) + delta)
        return table

    def _hardware(self, cfg, vm):
        """The suspension as built: actuator lags, bump stops (per element, ``inf`` free stroke: none) and the
        static wheel loads [N] (rigid support) that the wheel unloading ratio refers to."""
        if cfg["actuator"] not in ("ideal", "lag"):
            _bad("actuator", cfg["actuator"], "'ideal' or 'lag'")
        if not isinstance(cfg["bump_stops"], (bool, np.bool_)):
            _bad("bump_stops", cfg["bump_stops"], "True or False")
        hw = cfg["suspension_hardware"]
        veh = cfg["vehicle"]
        base = HARDWARE_PRESETS.get(veh, SuspensionHardware()) if isinstance(veh, str) else SuspensionHardware()
        if hw is None:
            hw = base
        elif isinstance(hw, dict):
            hw = base.replace(**hw)
        elif not isinstance(hw, SuspensionHardware):
            _bad("suspension_hardware", hw, "None, a dict of SuspensionHardware fields or a SuspensionHardware")
        self.hardware = hw
        self.actuator_lag = cfg["actuator"] == "lag"
        sec = vm.secondary
        self.bump_s0 = np.where(sec, hw.free_stroke_secondary, hw.free_stroke_primary)
        if not cfg["bump_stops"]:
            self.bump_s0 = np.full(vm.n_e, np.inf)
        self.bump_k = np.where(sec, hw.k_bump_secondary, hw.k_bump_primary)
        self.bump_dp = np.where(sec, hw.delta_p_secondary, hw.delta_p_primary)
        self.bump_stops = bool(np.isfinite(self.bump_s0).any())
        K = vm.B.T @ (vm.k0[:, None] * vm.B)
        f = vm.loads(vm.k0)
        ni = vm.n_i
        v_i = np.linalg.solve(K[:ni, :ni], f[:ni])
        self.q0 = f[ni:] - K[ni:, :ni] @ v_i  #: static wheel load of each axle of a car [N] (rigid support)

    def _one_span(self, cfg, train, solver, lo, hi):
        """The model of one simply supported span between two approaches (the ``bridge_*`` keys)."""
        bridge = BridgeParams(cfg["bridge_lb"], cfg["bridge_E"], cfg["bridge_I"], cfg["bridge_mass"],
                              cfg["bridge_damping"])
        probe = TrackParams(cfg["rail_EI"], cfg["rail_mass"], cfg["rail_damping"], cfg["kf"], cfg["cf"], 1e4)
        self.l0_min = probe.l0_min
        l0 = cfg["approach_length"]
        need = train.length + 2.0 * self.l0_min
        if l0 is None:
            l0 = approach_length_auto(train.length, self.l0_min)
        elif not (_real(l0) and math.isfinite(l0) and l0 >= need):
            _bad("approach_length", l0, f"[{need:.4g}, inf) [m] (train length + 2 l0_min), or None")
        track = TrackParams(cfg["rail_EI"], cfg["rail_mass"], cfg["rail_damping"], cfg["kf"], cfg["cf"], l0)
        # start: last axle l0_min from the left clamp; end: last axle l0_min past the right support
        x_start = -track.l0 + self.l0_min + train.length
        self.x_end_last = bridge.lb + self.l0_min
        self.base_scenario = Scenario(bridge, track, train, lo, x_start, solver)
        check_time_step(self.base_scenario, hi)
        self.track_model = TrackBridgeModel(bridge, track, solver.mb, solver.mr, solver.n_quad)
        self.line_keys, self.key_index = [None], {None: 0}

    def _on_line(self, cfg, train, solver, lo, hi):
        """The model of a line (ring rail, the spans near the train in the model): the train starts with its last
        axle ``l0_min`` from the line's start and the episode ends with it ``l0_min`` before the line's end."""
        line = self.line
        self.l0_min = l0_min(line.rail_EI, line.segments[0].kf)
        line.check_train(train)
        x_start = self.l0_min + train.length
        self.x_end_last = line.length - self.l0_min
        try:
            self.base_scenario = LineScenario(line, train, lo, x_start, solver, rail="ring", lead=cfg["line_lead"],
                                              trail=cfg["line_trail"], ring_length=cfg["line_ring_length"])
            self.base_scenario.replace(speed=hi)  # (the time step's checks at the top speed)
        except ValueError as exc:  # in the env's own words: its keys, not the scenario's fields
            msg = str(exc)
            for field_, key in (("LineScenario.lead", "line_lead"), ("LineScenario.trail", "line_trail"),
                                ("LineScenario.ring_length", "line_ring_length")):
                msg = msg.replace(field_, f"TrainTrackBridgeEnv: {key}")
            raise ValueError(msg) from None
        self.track_model = LineTrackModel(self.base_scenario)
        self.line_keys = line_keys(self.track_model)
        self.key_index = {k: i for i, k in enumerate(self.line_keys)}

    def check_speed(self, v):
        """Refuse a speed [m/s] whose excitation of the highest rail mode the time step cannot resolve."""
        if self.line is None:
            check_time_step(self.base_scenario, v)
        else:
            self.base_scenario.replace(speed=v)

    def deck_rows(self):
        """``(rows, row0, stride)``: rows (n_cfg, n_rows, mb) mapping the span coordinates ``q_b`` to deck
        displacements (and accelerations) in each configuration, and which rows are mid-span (``row0``,
        every ``stride``-th): one span, its quarter points (1, 3, mb); a line, every slot's mid-span
        (n_cfg, n_slots, n_slots mb; zero rows for empty slots)."""
        tm = self.track_model
        if self.line is None:
            xb = np.array([0.25, 0.5, 0.75]) * self.base_scenario.bridge.lb
            return np.ascontiguousarray(tm.shape_bridge(xb)[None, :, :tm.mb]), 1, 3
        rows = np.zeros((len(self.line_keys), tm.n_slots, tm.mb))
        for c, key in enumerate(self.line_keys):
            for j in range(*key):
                s = tm.spans[j]
                sl = tm.slot(j)
                rows[c, sl.start // tm.mb_span, sl] = s.modes(np.array(0.5 * s.bridge.lb))
        return rows, 0, 1

    def span_x(self):
        """Start and end [m] of every deck, shape (n_spans, 2) (one span: ``[[0, lb]]``)."""
        if self.line is None:
            return np.array([[0.0, self.base_scenario.bridge.lb]])
        return np.array([[p.x_start, p.x_end] for p in self.line.bridges]).reshape(-1, 2)

    # ---------------------------------------------------------------- episodes

    def episode_steps(self, v: float) -> int:
        """Control steps of an episode at speed ``v`` [m/s]."""
        return int(math.ceil(self.distance / v / (self.base_scenario.solver.dt * self.n_sub) - 1e-9))

    def draw_episode(self, rng, options):
        """Speed [m/s], irregularity name and irregularity seed of the next episode, drawn from
        ``rng`` (speed uniform in ``speed_range``, then the seed) unless ``options`` fix them."""
        options = dict(options or {})
        bad = options and set(options) - set(RESET_OPTIONS)
        if bad:
            raise ValueError(f"reset options {sorted(bad)} are invalid: valid are {', '.join(RESET_OPTIONS)}")
        v = float(rng.uniform(*self.speed_range))
        irr_seed = int(rng.integers(2**31))
        if "speed" in options:
            v = options["speed"]
            if not (_real(v) and V_MIN <= v <= V_MAX):
                _bad("options['speed']", v, f"[{V_MIN:g}, {V_MAX:g}] [m/s]")
            v = float(v)
            if v > self.speed_range[1]:
                self.check_speed(v)
        irr = options.get("irregularity", self.irr_default)
        if irr != "none" and irr not in SPECTRA:
            _bad("options['irregularity']", irr, f"'none' or one of {list(SPECTRA)}")
        if "irregularity_seed" in options:
            irr_seed = options["irregularity_seed"]
            if isinstance(irr_seed, (bool, np.bool_)) or not isinstance(irr_seed, numbers.Integral) \
                    or not 0 <= irr_seed < 2**63:
                _bad("options['irregularity_seed']", irr_seed, "an integer in [0, 2**63)")
            irr_seed = int(irr_seed)
        return v, irr, irr_seed

    def irr_range(self, v):
        """Tabulation range ``(x_lo, x_hi)`` [m] of the irregularity: from behind the train at the start
        to the end of the exact solver's look-ahead chunk at ``max(v, v_max)`` (the same grid every
        episode of the speed range, so its transform plan is reused), and at least the positions the
        axles visit (:meth:`visit_range`) with 10 m to spare: at a low ``v_max`` or a short ``dt`` the
        chunk ends before the last axle's end of the episode (a long train on a line)."""
        bs = self.base_scenario
        w_lo, w_hi = bs.axle_window
        visit_lo, visit_hi = self.visit_range(v)
        x_lo = min(w_lo - bs.train.length, visit_lo) - 10.0
        x_hi = max(w_hi + max(v, self.speed_range[1]) * CMSSolver.CHUNK * bs.solver.dt, visit_hi) + 10.0
        return x_lo, x_hi

    def sample_profile(self, irr, irr_seed, v):
        """The episode's irregularity profile (not yet tabulated), or None for a flat track."""
        if irr == "none" or self.irr_scale == 0:
            return None
        x_lo, x_hi = self.irr_range(v)
        return IrregularityProfile.sample(irr, np.random.default_rng(irr_seed), x_lo, x_hi,
                                          wavelength_band=self.irr_band, n_components=self.irr_n,
                                          scale=self.irr_scale)

    def visit_range(self, v):
        """Positions [m] the axles can reach in an episode at speed ``v`` (one env step of margin)."""
        v = max(v, self.speed_range[1])  # the same range every episode (one transform plan)
        return (self.x0 - self.d_last - 1.0,
                self.x_end_last + self.d_last + v * self.base_scenario.solver.dt * self.n_sub + 1.0)

    def visited_grid(self, profile, v):
        """The part ``(x_first, x_last, points)`` [m, m, -] of the profile's full tabulation grid
        (:meth:`IrregularityProfile.precompute`'s, ``np.linspace(x_lo, x_hi, n)``) that the axles visit,
        48 nodes added each side.  A cubic spline's dependence on data ``k`` nodes away decays like
        ``0.268^k``, so on the visited range its spline agrees with the full one to round-off."""
        om, v = profile.omega, max(v, self.speed_range[1])  # (the same grid below v_max)
        key = (id(om), v)  # (the samples of one spectrum share their components' array)
        hit = self._grids.get(key)
        if hit is not None and hit[0] is om:
            return hit[1]
        if len(self._grids) > 64:
            self._grids.clear()
        x_lo, x_hi = self.irr_range(v)
        dx = 2.0 * math.pi / float(om.max()) / 40.0  # precompute()'s default spacing
        n = max(int(math.ceil((x_hi - x_lo) / dx)) + 1, 4)
        j0, j1, x_first, x_last = linspace_part_range(x_lo, x_hi, n, *self.visit_range(v), pad=48)
        self._grids[key] = om, (x_first, x_last, j1 - j0 + 1)
        return self._grids[key][1]

    def actions(self, action, shape):
        """``action`` as a C-contiguous float64 array of ``shape``; a clear error for anything else (the
        commands' range [-1, 1] and finiteness are the transition's to check)."""
        a = np.asarray(action)
        if a.dtype.kind not in "iuf":
            raise ValueError(f"action = {action!r} is invalid: valid is an array of real commands in [-1, 1] "
                             f"of shape {shape}")
        if a.shape != shape:
            if a.size != math.prod(shape):
                raise ValueError(f"action shape {a.shape} is invalid: expected {shape}")
            a = a.reshape(shape)
        return np.ascontiguousarray(a, dtype=np.float64)

    def command_to_setting(self, u_k, u_c):
        """Commands in [-1, 1] (shape (Nv, n_ctrl)) -> stiffness [N/m] and damping [N s/m] of every element
        of every car, each (Nv, n_e) (the map :func:`~ttb_env.envs.observation.command_to_multiple`)."""
        vm, idx = self.vehicle_model, self.ctrl_idx
        k, c = np.tile(vm.k0, (self.Nv, 1)), np.tile(vm.c0, (self.Nv, 1))
        k[:, idx] = vm.k0[idx] * command_to_multiple(u_k, *self.k_range)
        c[:, idx] = vm.c0[idx] * command_to_multiple(u_c, *self.c_range)
        return k, c

    def en1990_sos(self):
        """Second-order sections of the EN 1990 A2 deck-acceleration low-pass (4th-order Butterworth at
        ``max(30 Hz, 1.5 f1, f3)``, capped at 0.45 of the sampling rate), designed once."""
        if self._en_sos is None:
            from scipy.signal import butter

            spans = [self.base_scenario.bridge] if self.line is None else [p.segment for p in self.line.bridges]
            fc = min(max([30.0] + [max(1.5 * b.frequency(1), b.frequency(3)) for b in spans]), 0.45 * self.fs)
            self._en_sos = np.ascontiguousarray(butter(4, fc, fs=self.fs, output="sos"))
        return self._en_sos


def _as_line(line):
    """The ``line`` key: None, a preset name of :data:`~ttb_env.line.LINE_PRESETS`, a TOML file or a Line."""
    if line is None or isinstance(line, Line):
        return line
    if isinstance(line, str) and line in LINE_PRESETS:
        return LINE_PRESETS[line]
    if isinstance(line, str) and line.endswith(".toml"):
        return load_line(line)
    _bad("line", line, f"None, a Line, a .toml line file or one of the presets {sorted(LINE_PRESETS)}")


def linspace_part_range(start, stop, num, lo, hi, pad=0):
    """``(j0, j1, first, last)``: the part of ``np.linspace(start, stop, num)`` from ``pad`` points before
    its first point ``>= lo`` to ``pad`` points after its first point ``>= hi`` (``np.searchsorted``
    positions) as its indices and end points, equal to the slice's bit for bit but without building the
    grid (``linspace``'s points are ``j * step + start``, the last ``stop``)."""
    step = (stop - start) / (num - 1)

    def point(j):
        return stop if j == num - 1 else float(j) * step + start

    def first_at_least(x):  # np.searchsorted(grid, x): the number of points < x
        k = min(max(int(math.ceil((x - start) / step)), 0), num)
        while k > 0 and point(k - 1) >= x:
            k -= 1
        while k < num and point(k) < x:
            k += 1
        return k

    j0, j1 = max(0, first_at_least(lo) - pad), min(num - 1, first_at_least(hi) + pad)
    return j0, j1, point(j0), point(j1)


#: the survey's stream of an episode's irregularity seed (``np.random.default_rng([irr_seed, SURVEY_STREAM])``)
SURVEY_STREAM = 13848

#: slowest train speed of an episode [m/s] (an episode at v lasts ~ distance / v: 1 m/s is ~100 s of train travel)
V_MIN = 1.0


def _real(value):
    """Whether ``value`` is a real number (numpy scalars included; bools excluded)."""
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def _bad(name, value, valid):
    raise ValueError(f"TrainTrackBridgeEnv: {name} = {value!r} is invalid: valid range is {valid}")


#: bounds of the reward's scales ``name: (low, high, unit)``: an acceleration scale of the reward from
#: 1 mm/s^2 (below any comfort threshold) to 1000 m/s^2, a stroke limit from 1 mm to 1 m; beyond them
#: the scaled terms over- or underflow (a_ref = 1e-300: an infinite reward; stroke_limit = 1e-300: an
#: infinite observation) or are a unit error
REWARD_SCALES = {"a_ref": (1e-3, 1e3, "m/s^2"), "stroke_limit": (1e-3, 1.0, "m")}
#: largest weight or penalty of the reward (and safety factor) [-]: its terms stay finite (< 1e18)
WEIGHT_MAX = 1e6
#: wavelength band [m] of the irregularity spectra; the tabulation's spacing is lambda_min / 40
IRR_WAVELENGTH = (0.1, 1000.0)
IRR_SCALE_MAX = 100.0  #: largest amplitude multiplier of the irregularity [-]
RAMP_MAX = 1e3         #: longest fade-in of the irregularity [s]


def _bounded(name, value, low, high, unit):
    """``value`` as a float in ``[low, high]`` [unit] (else a clear error naming ``name``)."""
    if not _real(value) or not math.isfinite(value) or not low <= value <= high:
        _bad(name, value, f"[{low:g}, {high:g}] [{unit}]")
    return float(value)


def _pair(name, value, low, strict_low=False, around_one=False):
    try:
        lo, hi = value
    except (TypeError, ValueError):
        _bad(name, value, "a pair (low, high) of finite numbers")
    if not (_real(lo) and _real(hi)):
        _bad(name, value, "a pair (low, high) of finite numbers")
    lo, hi = float(lo), float(hi)
    ok = math.isfinite(lo) and math.isfinite(hi) and lo <= hi and (lo > low if strict_low else lo >= low)
    if around_one:
        ok = ok and lo <= 1.0 <= hi
    if not ok:
        _bad(name, value, f"a pair {'(' if strict_low else '['}{low}, ...) with low <= high"
                          + (" and low <= 1 <= high" if around_one else ""))
    return lo, hi
