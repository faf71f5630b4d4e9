"""One flat, documented configuration per environment id (highway-env's ``default_config`` pattern).

Every key is a constructor keyword of :class:`~ttb_env.envs.ttb.TrainTrackBridgeEnv`;
units are in the comments.  ``ENV_CONFIGS[id]`` holds the overrides of each registered id.
"""

from __future__ import annotations

import math


def default_config() -> dict:
    """The default configuration (that of ``ttb_env/TrainTrackBridge-v0``)."""
    return {
        # ---- train
        "vehicle": "ice3",             # preset name in ttb_env.params.VEHICLE_PRESETS, or a vehicle params object
        "n_vehicles": 2,               # number of identical vehicles [-]
        "vehicle_spacing": None,       # front axle to front axle [m]; None = the preset's car length
        "speed_range": (40.0, 90.0),   # speed drawn uniformly per episode [m/s]
        # ---- bridge (simply supported) and track (both rails together)
        "bridge_lb": 20.0,             # span [m]
        "bridge_E": 29.43e9,           # Young's modulus [Pa]
        "bridge_I": 3.81,              # second moment of area [m^4]
        "bridge_mass": 34088.0,        # mass per length [kg/m]
        "bridge_damping": 0.0,         # viscous damping per length c_b A_b [N s/m^2]
        "rail_EI": 2 * 4.3e6,          # rail flexural rigidity [N m^2]
        "rail_mass": 2 * 51.5,         # rail mass per length [kg/m]
        "rail_damping": 0.0,           # rail damping per length [N s/m^2]
        "kf": 2 * 65.8e6,              # rail-bed stiffness per length [N/m^2]
        "cf": 2 * 32100.0,             # rail-bed damping per length [N s/m^2]
        "approach_length": None,       # modelled rail beyond each support l0 [m]; None = long enough
                                       # for the whole train plus two decay lengths (no entry transient)
        # ---- line (several spans; replaces the bridge, the rail and bed keys above and approach_length)
        "line": None,                  # None: the one span above; a preset of ttb_env.line.LINE_PRESETS ("default",
                                       # "viaduct-10x24", "paper"), a .toml line file or a ttb_env.line.Line
        "line_lead": 10.0,             # a span enters the model this far ahead of the first axle [m] (its psi support)
        "line_trail": 10.0,            # and leaves it this far behind the last axle [m]
        "line_info": True,             # over a line, observe the next span's distances, on-span flag and length
        "line_ring_length": None,      # circumference of the rail ring [m]; None = the shortest that fits (rounded to 10 m)
        # ---- solver
        "mb": 5,                       # bridge modes [-]
        "mr": 32,                      # rail modes [-]
        "dt": 2e-3,                    # Newmark time step [s]
        "control_interval": 0.01,      # action hold time [s]; a multiple of dt
        # ---- irregularity
        "irregularity": "german-low",  # "none", "german-low", "german-high", "fra-1" .. "fra-6"
        "irregularity_scale": 1.0,     # amplitude multiplier [-]
        "irregularity_band": (1.0, 120.0),  # wavelength band [m]
        "irregularity_components": 2000,    # spectral-representation terms [-]
        "irregularity_ramp": 0.5,      # fade-in time of the irregularity at the start [s]
        # ---- actuation
        "controlled": "secondary",     # "secondary" (body-bogie / the paper's suspensions) or "all"
        "k_range": (0.5, 1.5),         # stiffness bounds as multiples of the passive value [-]
        "c_range": (0.2, 3.0),         # damping bounds as multiples of the passive value [-]
        # ---- suspension as built (method.md §10; data and sources in docs/vehicles.md)
        "actuator": "ideal",           # "ideal": the setting is the command at once; "lag": first-order lag of time
                                       # constant tau_k / tau_c [s] and rate limits rate_k / rate_c [1/s]
        "bump_stops": False,           # progressive bump stops beyond the free strokes
        "suspension_hardware": None,   # None: the vehicle preset's (ttb_env.params.HARDWARE_PRESETS); a dict of
                                       # SuspensionHardware fields [SI] overriding it, or a SuspensionHardware
        # ---- reward
        "reward_weighting": "Wk",      # "Wk" (ISO 2631-1), "Wb" (EN 12299 vertical) (discretised filters) or "none"
        "a_ref": 0.1,                  # acceleration scale of the reward [m/s^2]
        "w_pitch": 0.5,                # weight of the pitch acceleration at the bogie pivots [-]
        "stroke_limit": 0.03,          # dynamic stroke beyond which a penalty applies [m]
        "w_stroke": 1.0,               # weight of the stroke penalty [-]
        "w_effort": 0.0,               # weight of the control-effort penalty mean(action^2) [-]
        # ---- safety
        "safety_stroke_factor": 3.0,   # terminate when |stroke| > factor * stroke_limit [-]
        "safety_penalty": 100.0,       # reward added (negative) at a safety termination [-]
        # ---- observation
        "velocity_estimates": True,    # append on-board estimates of car-body velocity and pitch rate
        "full_state": False,           # append the solver state [q, q'] (unscaled) to the observation
        "preview": 0,                  # preview samples per bogie (0: none): the first car's front-bogie vertical
                                       # acceleration where each other bogie will be, 0 .. preview_horizon ahead
        "preview_horizon": 10.0,       # [m] ahead of each bogie; at most the bogie distance (a full car only)
        # ---- track preview (the v2 ids; estimates and sources in docs/environments.md, "Track preview")
        "track_preview_points": 0,     # points per car of the surveyed vertical track profile (longitudinal level,
                                       # positive downwards) ahead of the car's leading wheelset (0: none) [-]
        "track_preview_distance": 50.0,  # the points lie 0 .. this far ahead of the leading wheelset [m]
        "track_preview_spacing": 0.25,   # sampling interval of the survey (linear between its points) [m]
        "track_preview_noise": 0.5e-3,   # r.m.s. survey error, independent at every survey point [m]
        "track_preview_position_error": 1.0,  # r.m.s. of the train's position error along the track, one draw
                                       # per episode (odometry between balises) [m]
    }


_PAPER = {
    "vehicle": "paper-car", "n_vehicles": 5, "speed_range": (20.0, 180.0), "mb": 8, "mr": 24, "dt": 1e-3,
    "irregularity": "none", "c_range": (0.2, 3.0),
}

#: suspensions as built (new in the v1 ids): actuator lags and rate limits, bump stops
_AS_BUILT = {"actuator": "lag", "bump_stops": True}
_LINE = {"line": "default", "mb": 5, "mr": 31}
_VIADUCT = {"line": "viaduct-10x24", "mb": 5, "mr": 31}
#: the surveyed track ahead in the observation (new in the v2 ids): K points per car over
#: track_preview_distance (the survey's defaults in default_config)
_TRACK_PREVIEW = {"track_preview_points": 10}
#: 100 m of the survey (new in the v3 ids): where the clairvoyant ceiling stops gaining (docs/benchmark.md,
#: "What preview is worth"), at about the same spacing as v2's 10 points over 50 m
_TRACK_PREVIEW_100 = {"track_preview_points": 20, "track_preview_distance": 100.0}
_FULLCAR = {"n_vehicles": 4, "irregularity": "german-high", "speed_range": (40.0, 100.0)}

ENV_CONFIGS = {
    # one 20 m span and its approaches, two ICE3 coaches, German low-interference track (1-3 s episodes)
    "ttb_env/TrainTrackBridge-v0": {},
    # the paper's example as a control task: five 2-DOF cars, no irregularity, 20-180 m/s
    "ttb_env/PaperCar-v0": _PAPER,
    # realistic comfort task: four ICE3 coaches, German high-interference track, 40-100 m/s
    "ttb_env/FullCarComfort-v0": dict(_FULLCAR),
    # a 3.3 km line (three single spans of 15-40 m and a 12 x 30 m viaduct), two ICE3 coaches, 40-90 m/s:
    # episodes of 36-82 s over the whole line
    "ttb_env/Line-v0": dict(_LINE),
    # a 10 x 24 m viaduct (650 m) around its resonance speeds v = f1 L / i (72.9, 48.6 m/s)
    "ttb_env/Viaduct-v0": dict(_VIADUCT),
    # ---- v1: the same tasks with suspensions as built (actuator lags and rate limits, bump stops) and the
    # actual settings in the observation
    "ttb_env/Line-v1": {**_LINE, **_AS_BUILT},
    "ttb_env/Viaduct-v1": {**_VIADUCT, **_AS_BUILT},
    "ttb_env/TrainTrackBridge-v1": dict(_AS_BUILT),
    "ttb_env/FullCarComfort-v1": {**_FULLCAR, **_AS_BUILT},
    # ---- v2: the v1 tasks with the surveyed track ahead of every car in the observation (a survey with errors:
    # noise and a position error per episode; not the ridden rail, no deck deflection); Line-v2 was the default for
    # training and benchmarks until v3 (the clairvoyant ceiling: with the track ahead 3-13 % below skyhook, without
    # <= 1.6 %)
    "ttb_env/Line-v2": {**_LINE, **_AS_BUILT, **_TRACK_PREVIEW},
    "ttb_env/Viaduct-v2": {**_VIADUCT, **_AS_BUILT, **_TRACK_PREVIEW},
    "ttb_env/TrainTrackBridge-v2": {**_AS_BUILT, **_TRACK_PREVIEW},
    # ---- v3: the v2 line tasks with 100 m of the survey ahead instead of 50 m (the ceiling's preview figure: 100 m
    # carries all that the clairvoyant planner uses, 50 m about half); Line-v3 is the default for training and
    # benchmarks
    "ttb_env/Line-v3": {**_LINE, **_AS_BUILT, **_TRACK_PREVIEW_100},
    "ttb_env/Viaduct-v3": {**_VIADUCT, **_AS_BUILT, **_TRACK_PREVIEW_100},
}

#: the id that training, the benchmark and the README use by default
DEFAULT_ENV_ID = "ttb_env/Line-v3"


def approach_length_auto(train_length: float, l0_min: float) -> float:
    """Rail beyond each support so the whole train fits on the approach with ``l0_min`` to spare at each end [m]."""
    return max(40.0, math.ceil(train_length + 2.0 * l0_min + 1.0))
