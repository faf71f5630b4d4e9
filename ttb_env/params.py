"""Typed, validated parameters of the train–track–bridge model (SI units).

Every field is in SI units (m, kg, N, s) and every object is validated on
construction: a bad value raises :class:`ValueError` naming the field, its value
and the valid range.  Symbols follow Biondi, Muscolino & Sofi (2005) and
``docs/glossary.md``.

Objects
-------
``BridgeParams``     simply supported Euler–Bernoulli span (Eq. 1)
``TrackParams``      the two rails lumped into one beam on a viscoelastic rail bed (Eqs. 2–7)
``SprungMassVehicle``, ``RigidCarVehicle``, ``FullCarVehicle``  vehicle models (method.md §4)
``TrainParams``      ``n_vehicles`` identical vehicles at a uniform spacing
``SolverParams``     mode counts, time step, window function, initial state
``Scenario``         all of the above plus the speed; cross-field checks (Eq. 3, time step)

Presets: :func:`paper_sprung`, :func:`paper_car` (the paper's §5 example, Fig. 3b/3c).
Files: :func:`save_scenario` / :func:`load_scenario` (TOML).
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import os
from dataclasses import dataclass, field
from typing import Any

G_ACC = 9.81  #: gravitational acceleration [m/s²]

# --------------------------------------------------------------------------- checks


def _fail(owner: str, name: str, value: Any, valid: str) -> None:
    raise ValueError(f"{owner}.{name} = {value!r} is invalid: valid range is {valid}")


def _finite(owner, name, value):
    """``value`` as a float: a finite real number (numpy scalars included; bools, strings, complex refused)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        _fail(owner, name, value, "a finite real number")
    v = float(value)
    if not math.isfinite(v):
        _fail(owner, name, value, "a finite real number")
    return v


def _positive(obj, name, unit, hi=math.inf, why=""):
    """Field ``name`` of ``obj`` in ``(0, hi]`` [unit] (``why``: what an out-of-range value suggests)."""
    owner = type(obj).__name__
    v = _finite(owner, name, getattr(obj, name))
    if not 0.0 < v <= hi:
        _fail(owner, name, v, f"(0, {hi:g}] [{unit}]{why}")
    object.__setattr__(obj, name, v)


def _nonneg(obj, name, unit, hi=math.inf):
    owner = type(obj).__name__
    v = _finite(owner, name, getattr(obj, name))
    if not 0.0 <= v <= hi:
        _fail(owner, name, v, f"[0, {hi:g}] [{unit}]")
    object.__setattr__(obj, name, v)


def _int_at_least(obj, name, low, high=None):
    """Field ``name`` of ``obj``: an integer in ``[low, high]`` (numpy integers accepted, bools refused)."""
    owner = type(obj).__name__
    v = getattr(obj, name)
    if isinstance(v, bool) or not isinstance(v, numbers.Integral) or v < low or (high is not None and v > high):
        _fail(owner, name, v, f"an integer >= {low}" if high is None else f"an integer in [{low}, {high}]")
    object.__setattr__(obj, name, int(v))


#: Physical bounds of the parameters: beyond them a value is a unit error, not a structure or vehicle.
WRONG_UNITS = " (a value beyond it is probably in other units than SI)"
V_MAX = 300.0  #: highest train speed accepted [m/s] (1080 km/h; the wheel-rail record is 160 m/s)


#: Bounds ``(low, high, unit)`` [SI] that a real railway cannot be outside of (issue 34, point 9): a value
#: beyond one is a unit error (e.g. rail EI = 8600, kN m^2 given as N m^2; a car mass of 43.9, tonnes
#: given as kg), refused with :data:`WRONG_UNITS`.  Track and bed values are of both rails together.
PLAUSIBLE = {
    "rail_EI": (1e5, 1e10, "N m^2"),        # two rails of 30-75 kg/m: 2e6-1.3e7
    "rail_mass": (10.0, 1e5, "kg/m"),       # two rails: 60-150 (with sleepers lumped: ~1e3)
    "rail_damping": (0.0, 1e9, "N s/m^2"),
    "kf": (1e6, 1e12, "N/m^2"),             # rail pads and ballast: 2e7-1e9
    "cf": (0.0, 1e9, "N s/m^2"),            # 1e4-1e6
    "bridge_lb": (1.0, 500.0, "m"),         # culverts to the longest simply supported spans (~100 m)
    "bridge_E": (1e8, 1e13, "Pa"),          # timber 1e10, concrete 3e10, steel 2.1e11
    "bridge_I": (1e-4, 1e3, "m^4"),
    "bridge_mass": (1e3, 1e7, "kg/m"),      # 5-50 t/m
    "bridge_damping": (0.0, 1e9, "N s/m^2"),
    "car_mass": (1e3, 2e5, "kg"),           # a car body (or the sprung mass over an axle): 10-90 t
    "car_pitch_inertia": (1e4, 1e8, "kg m^2"),  # 1e6-4e6
    "bogie_mass": (100.0, 5e4, "kg"),       # 2-8 t
    "bogie_pitch_inertia": (10.0, 1e5, "kg m^2"),  # 1e3-5e3
    "axle_mass": (0.0, 1e4, "kg"),          # a wheelset: 1-2.5 t (0: massless)
    "car_length": (0.5, 50.0, "m"),         # bogie distance, axle spacing: 2-20 m
    "wheelbase": (0.5, 10.0, "m"),          # 1.8-3 m
    "stiffness": (1e3, 1e9, "N/m"),         # suspension stages: 1e5-1e7
    "damping": (0.0, 1e8, "N s/m"),         # 1e3-1e5
}


def _plausible(obj, name, key=None):
    """Field ``name`` of ``obj`` in the bounds ``PLAUSIBLE[key or name]``, else a "probably in other units" error."""
    lo, hi, unit = PLAUSIBLE[key or name]
    owner = type(obj).__name__
    v = _finite(owner, name, getattr(obj, name))
    if not lo <= v <= hi:
        _fail(owner, name, v, f"[{lo:g}, {hi:g}] [{unit}]{WRONG_UNITS}")
    object.__setattr__(obj, name, v)


def check_memory(what: str, n_bytes: float) -> None:
    """Refuse, before allocating, a model whose arrays would need more than half this machine's memory."""
    try:
        total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):  # pragma: no cover - not POSIX
        return
    if n_bytes > 0.5 * total:
        raise ValueError(f"{what} needs about {n_bytes / 2**30:.3g} GiB, more than half of this machine's "
                         f"{total / 2**30:.3g} GiB: reduce it")


def _choice(obj, name, choices):
    v = getattr(obj, name)
    if v not in choices:
        _fail(type(obj).__name__, name, v, f"one of {sorted(choices)}")


# --------------------------------------------------------------------------- track & bridge


@dataclass(frozen=True)
class BridgeParams:
    """Simply supported uniform Euler–Bernoulli bridge span (paper Eq. 1).

    Attributes
    ----------
    lb : float
        Span length ``l_b`` [m].
    E : float
        Young's modulus ``E_b`` [Pa].
    I : float
        Second moment of area ``I_b`` [m⁴].
    mass : float
        Mass per unit length ``rho_b A_b`` [kg/m].
    damping : float
        Viscous damping per unit length ``c_b A_b`` [N s/m²] (0 in the paper).
    """

    lb: float = 20.0
    E: float = 29.43e9
    I: float = 3.81
    mass: float = 34088.0
    damping: float = 0.0

    def __post_init__(self):
        for name in ("lb", "E", "I", "mass", "damping"):
            _plausible(self, name, "bridge_" + name)

    @property
    def EI(self) -> float:
        """Flexural rigidity ``E_b I_b`` [N m²]."""
        return self.E * self.I

    def frequency(self, i: int = 1) -> float:
        """Natural frequency of mode ``i`` [Hz]: ``(i pi / lb)² sqrt(EI / m) / 2 pi``."""
        return (i * math.pi / self.lb) ** 2 * math.sqrt(self.EI / self.mass) / (2 * math.pi)


@dataclass(frozen=True)
class TrackParams:
    """The two rails lumped into one beam on a viscoelastic rail bed (Eqs. 2–7).

    All values are for the lumped beam, i.e. **both rails together** (the paper's
    per-rail values doubled).

    Attributes
    ----------
    EI : float
        Flexural rigidity ``E_r I_r`` [N m²].
    mass : float
        Mass per unit length ``rho_r A_r`` [kg/m].
    damping : float
        Rail viscous damping per unit length ``c_r A_r`` [N s/m²].
    kf : float
        Rail-bed stiffness per unit length [N/m²].
    cf : float
        Rail-bed damping per unit length [N s/m²].
    l0 : float
        Length of modelled rail on each side of the bridge [m]; the rail spans
        ``[-l0, lb + l0]`` and is clamped at both ends.  Must satisfy Eq. (3),
        ``l0 >= 2 pi (4 EI / kf)^(1/4)``.
    """

    EI: float = 2 * 4.3e6
    mass: float = 2 * 51.5
    damping: float = 0.0
    kf: float = 2 * 65.8e6
    cf: float = 2 * 32100.0
    l0: float = 40.0

    def __post_init__(self):
        for name, key in (("EI", "rail_EI"), ("mass", "rail_mass"), ("damping", "rail_damping"), ("kf", "kf"),
                          ("cf", "cf")):
            _plausible(self, name, key)
        _positive(self, "l0", "m", 1e4, WRONG_UNITS)
        if self.l0 < self.l0_min:
            _fail("TrackParams", "l0", self.l0,
                  f"[{self.l0_min:.4g}, inf) [m] (Eq. 3: l0 >= 2 pi (4 EI / kf)^(1/4))")

    @property
    def l0_min(self) -> float:
        """Shortest admissible ``l0`` by Eq. (3) [m]."""
        return 2 * math.pi * (4 * self.EI / self.kf) ** 0.25

    @property
    def lam(self) -> float:
        """Hetényi's characteristic wavenumber ``(kf / 4 EI)^(1/4)`` [1/m]."""
        return (self.kf / (4 * self.EI)) ** 0.25


# --------------------------------------------------------------------------- vehicles


@dataclass(frozen=True)
class SprungMassVehicle:
    """Vehicle made of independent sprung masses, one over each axle (Fig. 3b).

    Attributes
    ----------
    mv : float
        Sprung mass over each axle [kg].
    kv, cv : float
        Suspension stiffness [N/m] and damping [N s/m] of each mass.
    axle_offsets : tuple of float
        Distance of each axle behind the vehicle's front axle [m]; the first must be 0.
    axle_mass : float
        Unsprung (wheelset) mass per axle [kg]; 0 = massless axle as in the paper.
    """

    mv: float = 22000.0
    kv: float = 9.12e6
    cv: float = 8.6e4
    axle_offsets: tuple = (0.0, 18.0)
    axle_mass: float = 0.0
    kind: str = field(default="sprung", init=False)

    def __post_init__(self):
        for name, key in (("mv", "car_mass"), ("kv", "stiffness"), ("cv", "damping"), ("axle_mass", "axle_mass")):
            _plausible(self, name, key)
        _check_offsets(self)

    @property
    def length(self) -> float:
        """Distance from the first to the last axle [m]."""
        return max(self.axle_offsets)


def _check_offsets(obj):
    offs = tuple(float(o) for o in obj.axle_offsets)
    if len(offs) < 1 or not all(math.isfinite(o) for o in offs):
        _fail(type(obj).__name__, "axle_offsets", obj.axle_offsets, "a non-empty tuple of finite numbers [m]")
    if offs[0] != 0.0 or any(b <= a for a, b in zip(offs, offs[1:])):
        _fail(type(obj).__name__, "axle_offsets", obj.axle_offsets,
              "strictly increasing distances behind the front axle, starting at 0 [m]")
    object.__setattr__(obj, "axle_offsets", offs)


@dataclass(frozen=True)
class RigidCarVehicle:
    """Rigid car body, bounce and pitch, on two suspensions at ``±lv/2`` (Fig. 3c).

    Attributes
    ----------
    mass : float
        Car-body mass ``m_v`` [kg].
    pitch_inertia : float
        Car-body pitch moment of inertia ``J_phi,v`` [kg m²].
    kv, cv : float
        Stiffness [N/m] and damping [N s/m] of each of the two suspensions.
    lv : float
        Axle spacing [m] (suspensions at ``±lv/2`` from the body centre).
    axle_mass : float
        Unsprung mass per axle [kg]; 0 = massless (paper).
    """

    mass: float = 43900.0
    pitch_inertia: float = 1690.2e3
    kv: float = 9.12e6
    cv: float = 8.6e4
    lv: float = 18.0
    axle_mass: float = 0.0
    kind: str = field(default="car2", init=False)

    def __post_init__(self):
        for name, key in (("mass", "car_mass"), ("pitch_inertia", "car_pitch_inertia"), ("kv", "stiffness"),
                          ("cv", "damping"), ("lv", "car_length"), ("axle_mass", "axle_mass")):
            _plausible(self, name, key)

    @property
    def axle_offsets(self) -> tuple:
        return (0.0, self.lv)

    @property
    def length(self) -> float:
        return self.lv


@dataclass(frozen=True)
class FullCarVehicle:
    """Car body (bounce, pitch) on two bogies (bounce, pitch) on four wheelsets (Fig. 1).

    Default values: ICE3 / AVE S103 intermediate coach, 2-D model (both sides
    together), as tabulated in ``docs/vehicles.md`` (Goicolea et al.).

    Attributes
    ----------
    body_mass, body_pitch_inertia : float
        Car body [kg], [kg m²].
    bogie_mass, bogie_pitch_inertia : float
        Each bogie [kg], [kg m²].
    bogie_distance : float
        Distance between bogie centres ``2 L`` [m].
    wheelbase : float
        Axle spacing within a bogie ``2 a`` [m].
    axle_mass : float
        Wheelset mass [kg] (0 = massless).
    kp, cp : float
        Primary suspension per wheelset [N/m], [N s/m].
    ks, cs : float
        Secondary suspension per bogie [N/m], [N s/m].
    """

    body_mass: float = 47800.0
    body_pitch_inertia: float = 1.958e6
    bogie_mass: float = 3500.0
    bogie_pitch_inertia: float = 1715.0
    bogie_distance: float = 17.375
    wheelbase: float = 2.5
    axle_mass: float = 1800.0
    kp: float = 2.4e6
    cp: float = 2.0e4
    ks: float = 7.0e5
    cs: float = 4.0e4
    kind: str = field(default="full", init=False)

    def __post_init__(self):
        for name, key in (("body_mass", "car_mass"), ("body_pitch_inertia", "car_pitch_inertia"),
                          ("bogie_mass", "bogie_mass"), ("bogie_pitch_inertia", "bogie_pitch_inertia"),
                          ("bogie_distance", "car_length"), ("wheelbase", "wheelbase"), ("axle_mass", "axle_mass"),
                          ("kp", "stiffness"), ("ks", "stiffness"), ("cp", "damping"), ("cs", "damping")):
            _plausible(self, name, key)
        if self.wheelbase >= self.bogie_distance:
            _fail("FullCarVehicle", "wheelbase", self.wheelbase, f"(0, bogie_distance={self.bogie_distance}) [m]")

    @property
    def axle_offsets(self) -> tuple:
        a2, L2 = self.wheelbase, self.bogie_distance
        return (0.0, a2, L2, L2 + a2)

    @property
    def length(self) -> float:
        return self.bogie_distance + self.wheelbase


VEHICLE_TYPES = {"sprung": SprungMassVehicle, "car2": RigidCarVehicle, "full": FullCarVehicle}


@dataclass(frozen=True)
class TrainParams:
    """``n_vehicles`` identical vehicles at a uniform spacing (paper Fig. 3a).

    Attributes
    ----------
    vehicle : SprungMassVehicle | RigidCarVehicle | FullCarVehicle
        The vehicle model.
    n_vehicles : int
        Number of vehicles ``N_v`` (>= 1).
    spacing : float
        Distance from the front axle of one vehicle to the front axle of the next [m];
        must exceed the vehicle's own axle span.  Paper: ``lv + ld = 24 m``.
    """

    vehicle: Any = field(default_factory=SprungMassVehicle)
    n_vehicles: int = 5
    spacing: float = 24.0

    def __post_init__(self):
        if not isinstance(self.vehicle, tuple(VEHICLE_TYPES.values())):
            _fail("TrainParams", "vehicle", self.vehicle, f"an instance of one of {list(VEHICLE_TYPES)}")
        _int_at_least(self, "n_vehicles", 1, 100)
        _positive(self, "spacing", "m", 1e3, WRONG_UNITS)
        if self.n_vehicles > 1 and self.spacing <= self.vehicle.length:
            _fail("TrainParams", "spacing", self.spacing, f"({self.vehicle.length}, inf) [m] (longer than a vehicle)")

    @property
    def axle_distances(self) -> list:
        """Distances ``d_jk`` of every axle behind the first axle [m], vehicle by vehicle."""
        return [j * self.spacing + o for j in range(self.n_vehicles) for o in self.vehicle.axle_offsets]

    @property
    def length(self) -> float:
        """First to last axle [m]."""
        return (self.n_vehicles - 1) * self.spacing + self.vehicle.length


# --------------------------------------------------------------------------- solver & scenario


@dataclass(frozen=True)
class SolverParams:
    """Settings of the substructure solver.

    Attributes
    ----------
    mb : int
        Number of bridge modes (>= 1).
    mr : int
        Number of clamped–clamped rail modes (>= 1).
    dt : float
        Newmark time step [s].  Halving the default 1e-3 s changes every peak
        output of ``ttb simulate`` for the paper cases by < 0.1 % (measured in
        ``docs/convergence.md``; ``tests/solver/test_convergence.py``).
    window : str
        ``"rail"``: Eq. (6), an axle loads the model while on ``[-l0, lb + l0]``
        (default); ``"bridge"``: Eq. (32), only while on ``[0, lb]`` and the
        run starts at ``t0 = l0 / v`` (bridge-only speed-up; it changes vehicle
        responses, so never use it for comfort).
    initial : str
        ``"rigid"``: track at rest, vehicles in static equilibrium on rigid
        support (paper); ``"static"``: the whole coupled system in static
        equilibrium at the start position.
    n_quad : int
        Gauss–Legendre points per 0.5 m panel for the track integrals.
    """

    mb: int = 8
    mr: int = 8
    dt: float = 1e-3
    window: str = "rail"
    initial: str = "rigid"
    n_quad: int = 12

    def __post_init__(self):
        _int_at_least(self, "mb", 1, 1000)
        _int_at_least(self, "mr", 1, 20000)
        _positive(self, "dt", "s", 1.0)
        _choice(self, "window", {"rail", "bridge"})
        _choice(self, "initial", {"rigid", "static"})
        _int_at_least(self, "n_quad", 4, 64)


#: Newmark's time step must not exceed this fraction of the period of the highest retained bridge mode.
DT_MAX_FRACTION_OF_PERIOD = 0.5
#: Newmark steps at least per period ``2 (lb + 2 l0) / (v (mr + 1/2))`` with which an axle at speed ``v``
#: excites the highest retained rail mode (clamped-clamped, wavenumber ``(mr + 1/2) pi / (lb + 2 l0)``).
#: Measured on the default env at 90 m/s on a flat track: 3.3 steps per period (mr = 450) ride as mr = 32
#: (a_w within 1 %), 2.1 (mr = 700) end in a spurious wheel lift-off within 8 steps.
DT_MIN_STEPS_PER_RAIL_EXCITATION = 2.5


def check_time_step(sc: "Scenario", v: float) -> None:
    """Refuse a time step that cannot resolve how an axle at speed ``v`` [m/s] excites the highest rail mode."""
    sp, L = sc.solver, sc.bridge.lb + 2.0 * sc.track.l0
    if v <= 0.0 or sp.window != "rail":
        return
    f_ex = v * (sp.mr + 0.5) / (2.0 * L)
    dt_max = 1.0 / (DT_MIN_STEPS_PER_RAIL_EXCITATION * f_ex)
    if sp.dt > dt_max:
        _fail("SolverParams", "dt", sp.dt,
              f"(0, {dt_max:.4g}] [s] at v = {v:g} m/s ({DT_MIN_STEPS_PER_RAIL_EXCITATION} steps per period of "
              f"the {f_ex:.4g} Hz at which an axle excites rail mode mr={sp.mr} on the {L:g} m rail; lower mr or dt)")


@dataclass(frozen=True)
class Scenario:
    """A complete simulation case: bridge, track, train, speed and solver settings.

    Attributes
    ----------
    bridge : BridgeParams
    track : TrackParams
    train : TrainParams
    speed : float
        Train speed ``v`` [m/s], >= 0 (0 = train at rest at ``x_start``).
    x_start : float or None
        Position of the first axle at ``t = 0`` [m]; ``None`` = ``-l0`` (paper, Eq. 5).
    solver : SolverParams
    """

    bridge: BridgeParams = field(default_factory=BridgeParams)
    track: TrackParams = field(default_factory=TrackParams)
    train: TrainParams = field(default_factory=TrainParams)
    speed: float = 20.0
    x_start: Any = None
    solver: SolverParams = field(default_factory=SolverParams)

    def __post_init__(self):
        for name, typ in (("bridge", BridgeParams), ("track", TrackParams), ("train", TrainParams),
                          ("solver", SolverParams)):
            if not isinstance(getattr(self, name), typ):
                _fail("Scenario", name, getattr(self, name), f"a {typ.__name__}")
        _nonneg(self, "speed", "m/s", V_MAX)
        if self.x_start is not None:
            v = _finite("Scenario", "x_start", self.x_start)
            lo, hi = -self.track.l0, self.bridge.lb + self.track.l0
            if not lo - 1e3 <= v <= hi:
                _fail("Scenario", "x_start", v, f"[{lo - 1e3}, {hi}] [m]")
            object.__setattr__(self, "x_start", v)
        f_top = self.bridge.frequency(self.solver.mb)
        dt_max = DT_MAX_FRACTION_OF_PERIOD / f_top
        if self.solver.dt > dt_max:
            _fail("SolverParams", "dt", self.solver.dt,
                  f"(0, {dt_max:.4g}] [s] (half the period of bridge mode mb={self.solver.mb}, "
                  f"{f_top:.4g} Hz; lower mb or dt)")
        check_time_step(self, self.speed)
        nB = self.solver.mb + self.solver.mr
        check_memory(f"SolverParams mb + mr = {nB} modes (dense {nB} x {nB} track matrices)", 16 * 8.0 * nB * nB)

    @property
    def x0(self) -> float:
        """Position of the first axle at ``t = 0`` [m]."""
        return -self.track.l0 if self.x_start is None else self.x_start

    @property
    def axle_window(self) -> tuple:
        """``(lo, hi)`` [m]: an axle loads the model while ``lo <= x <= hi`` (Eq. 6, or Eq. 32's bridge window)."""
        lb, l0 = self.bridge.lb, self.track.l0
        return (0.0, lb) if self.solver.window == "bridge" else (-l0, lb + l0)

    def replace(self, **changes) -> "Scenario":
        """Copy with top-level fields replaced (validated again)."""
        return dataclasses.replace(self, **changes)


# --------------------------------------------------------------------------- presets


def paper_sprung(**solver) -> Scenario:
    """Paper §5, Fig. 3b: five vehicles, a 22 t sprung mass over each of their two axles."""
    return Scenario(train=TrainParams(SprungMassVehicle(), 5, 24.0), solver=SolverParams(**solver))


def paper_car(**solver) -> Scenario:
    """Paper §5, Fig. 3c: five 2-DOF rigid cars (43.9 t, 1690.2e3 kg m²) on suspensions at ±9 m."""
    return Scenario(train=TrainParams(RigidCarVehicle(), 5, 24.0), solver=SolverParams(**solver))


PRESETS = {"paper-sprung": paper_sprung, "paper-car": paper_car}


# --------------------------------------------------------------------------- TOML files


def scenario_to_dict(s: Scenario) -> dict:
    """Plain nested dict of a scenario (TOML-ready; ``x_start = None`` is omitted)."""
    d = dataclasses.asdict(s)
    if d["x_start"] is None:
        del d["x_start"]
    veh = d["train"]["vehicle"]
    veh["kind"] = s.train.vehicle.kind
    if "axle_offsets" in veh:
        veh["axle_offsets"] = list(veh["axle_offsets"])
    return d


def scenario_from_dict(d: dict) -> Scenario:
    """Inverse of :func:`scenario_to_dict`; unknown keys raise ``ValueError``."""
    top = {"bridge", "track", "train", "speed", "x_start", "solver"}
    if not d:
        raise ValueError(f"scenario: no content; valid keys are {sorted(top)}")
    unknown = set(d) - top
    if unknown:
        raise ValueError(f"scenario: unknown key(s) {sorted(unknown)}; valid keys are {sorted(top)}")
    for name in ("bridge", "track", "train", "solver"):
        if name in d and not isinstance(d[name], dict):
            raise ValueError(f"scenario: {name} = {d[name]!r} is invalid: valid is a table of {name} keys")
    d = {k: (dict(v) if isinstance(v, dict) else v) for k, v in d.items()}
    train = dict(d.get("train", {}))
    if not isinstance(train.get("vehicle", {}), dict):
        raise ValueError(f"scenario: train.vehicle = {train['vehicle']!r} is invalid: valid is a table of vehicle keys")
    veh = dict(train.get("vehicle", {}))
    kind = veh.pop("kind", "sprung")
    if kind not in VEHICLE_TYPES:
        _fail("TrainParams.vehicle", "kind", kind, f"one of {list(VEHICLE_TYPES)}")
    if "axle_offsets" in veh:
        veh["axle_offsets"] = tuple(veh["axle_offsets"])
    train["vehicle"] = _build(VEHICLE_TYPES[kind], veh)
    return Scenario(
        bridge=_build(BridgeParams, d.get("bridge", {})),
        track=_build(TrackParams, d.get("track", {})),
        train=_build(TrainParams, train),
        speed=d.get("speed", 20.0),
        x_start=d.get("x_start"),
        solver=_build(SolverParams, d.get("solver", {})),
    )


def _build(cls, kw):
    names = {f.name for f in dataclasses.fields(cls) if f.init}
    unknown = set(kw) - names
    if unknown:
        raise ValueError(f"{cls.__name__}: unknown key(s) {sorted(unknown)}; valid keys are {sorted(names)}")
    return cls(**kw)


def save_scenario(s: Scenario, path) -> None:
    """Write a scenario to a TOML file atomically (temporary file + rename)."""
    import tomli_w

    from .io import atomic_write_text

    atomic_write_text(path, tomli_w.dumps(scenario_to_dict(s)))


SCENARIO_FILE_MAX_BYTES = 2**20  #: largest scenario file read [bytes] (a few tables of numbers: ~1 kB)


def load_scenario(path) -> Scenario:
    """Read a scenario from a TOML file written by :func:`save_scenario` (or by hand); a missing, unreadable,
    malformed or invalid file raises ``ValueError`` (:class:`ttb_env.io.InputError`) naming the file."""
    from .io import read_toml

    d = read_toml(path, "scenario file", max_bytes=SCENARIO_FILE_MAX_BYTES)
    try:
        return scenario_from_dict(d)
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None


# --------------------------------------------------------------------------- suspension hardware


@dataclass(frozen=True)
class SuspensionHardware:
    """What an adjustable suspension is built of (method.md §10, data and sources in ``docs/vehicles.md``).

    The defaults are those of the high-speed coach presets: an MR / valve damper's lag (published), an air
    spring with switchable volumes (estimated), a secondary vertical bump stop 40 mm beyond the static
    position (estimated; 25 / 80 / 195 kN at 10 / 20 / 30 mm into the stop), no primary stop.

    Attributes
    ----------
    tau_k, tau_c : float
        First-order time constants [s] of the stiffness and damping actuators (0: ideal).
    rate_k, rate_c : float
        Rate limits of the stiffness and damping [passive values per second, 1/s] (0: none).
    free_stroke_secondary, free_stroke_primary : float
        Dynamic stroke [m] at which a secondary / primary element meets its bump stop (``inf``: no stop).
    k_bump_secondary, k_bump_primary : float
        Bump-stop stiffness at first contact [N/m] (both sides of the car together).
    delta_p_secondary, delta_p_primary : float
        Compression [m] of the stop at which its cubic term equals the linear one (progressive stop).
    """

    tau_k: float = 0.2
    tau_c: float = 0.015
    rate_k: float = 2.0
    rate_c: float = 50.0
    free_stroke_secondary: float = 0.04
    k_bump_secondary: float = 2.0e6
    delta_p_secondary: float = 0.02
    free_stroke_primary: float = math.inf
    k_bump_primary: float = 5.0e6
    delta_p_primary: float = 0.01

    def __post_init__(self):
        for name in ("tau_k", "tau_c"):
            _nonneg(self, name, "s")
        for name in ("rate_k", "rate_c"):
            _nonneg(self, name, "1/s")
        for name in ("free_stroke_secondary", "free_stroke_primary"):  # inf: no stop
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, numbers.Real) or not v > 0.0:
                _fail("SuspensionHardware", name, v, "(0, inf] [m]")
            object.__setattr__(self, name, float(v))
        for name, unit in (("k_bump_secondary", "N/m"), ("k_bump_primary", "N/m"), ("delta_p_secondary", "m"),
                           ("delta_p_primary", "m")):
            _positive(self, name, unit)

    def replace(self, **changes) -> "SuspensionHardware":
        """A copy with ``changes`` (unknown names raise, naming the valid ones)."""
        names = {f.name for f in dataclasses.fields(self)}
        bad = set(changes) - names
        if bad:
            raise ValueError(f"SuspensionHardware: unknown field(s) {sorted(bad)}; valid: {sorted(names)}")
        return dataclasses.replace(self, **changes)


# --------------------------------------------------------------------------- published vehicles

#: Full-car 2-D models of real coaches (both sides together) and their coupled length
#: (front axle to front axle of the next car) [m].  Sources in ``docs/vehicles.md``.
VEHICLE_PRESETS = {
    # ICE3 / AVE S103 intermediate coach (Goicolea & Antolín 2014 data); length over couplers 24.775 m
    "ice3": (FullCarVehicle(), 24.775),
    # Shinkansen series 300 (Wu & Yang 2003); car length 25 m
    "s300": (FullCarVehicle(body_mass=41750.0, body_pitch_inertia=2.08e6, bogie_mass=3040.0,
                            bogie_pitch_inertia=3930.0, bogie_distance=17.5, wheelbase=2.5, axle_mass=1780.0,
                            kp=1.18e6, cp=3.92e4, ks=5.3e5, cs=9.02e4), 25.0),
    # Manchester benchmark coach (Iwnicki 1998); length 25 m assumed (not part of the benchmark data)
    "manchester": (FullCarVehicle(body_mass=32000.0, body_pitch_inertia=1.97e6, bogie_mass=2615.0,
                                  bogie_pitch_inertia=1476.0, bogie_distance=19.0, wheelbase=2.56,
                                  axle_mass=1813.0, kp=2.4e6, cp=8.0e3, ks=8.6e5, cs=4.0e4), 25.0),
    # the paper's vehicles (§5), 24 m pattern
    "paper-car": (RigidCarVehicle(), 24.0),
    "paper-sprung": (SprungMassVehicle(), 24.0),
}

#: The suspension hardware of each vehicle preset (``docs/vehicles.md``: sources, and which values are estimates).
HARDWARE_PRESETS = {
    "ice3": SuspensionHardware(),
    "s300": SuspensionHardware(),
    "manchester": SuspensionHardware(),
    # the paper's vehicles: ideal actuators, no bump stops
    "paper-car": SuspensionHardware(tau_k=0.0, tau_c=0.0, rate_k=0.0, rate_c=0.0, free_stroke_secondary=math.inf),
    "paper-sprung": SuspensionHardware(tau_k=0.0, tau_c=0.0, rate_k=0.0, rate_c=0.0,
                                       free_stroke_secondary=math.inf),
}
