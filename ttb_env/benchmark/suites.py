"""Named, versioned benchmark suites: fully specified scenarios with fixed seeds.

A scenario fixes everything an episode depends on: env id, every env keyword (vehicle
model, bridge and track parameters, solver settings), the speed, the irregularity
spectrum and its seed, and the reset seed.  Changing any of them makes a new suite
version.  Bridges: the paper's 20 m span (f1 = 7.12 Hz) and a 30 m span of the same
section (f1 = 3.16 Hz, so that the ICE3 car-length resonance v = f1 * 24.775 m = 78 m/s
falls inside the service speed range).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field


@dataclass(frozen=True)
class BenchScenario:
    """One benchmark episode (SI units)."""

    name: str
    env_id: str
    speed: float                      # [m/s]
    irregularity: str                 # spectrum name or "none"
    irregularity_seed: int
    seed: int = 0                     # reset seed
    env_kwargs: dict = field(default_factory=dict)  # every env keyword that differs from the id's config
    tags: tuple = ()

    def to_dict(self) -> dict:
        return asdict(self)

    def make_kwargs(self) -> dict:
        """The keywords that build this scenario's env: :attr:`env_kwargs` with a ``line`` given as a
        plain dict (:func:`ttb_env.line.line_to_dict`, so that the suite stays JSON / TOML data) turned
        into its :class:`~ttb_env.line.Line`."""
        kw = dict(self.env_kwargs)
        if isinstance(kw.get("line"), dict):
            from ..line import line_from_dict

            kw["line"] = line_from_dict(kw["line"])
        return kw

    def make_env(self):
        """This scenario's single env (``gymnasium.make(env_id, **make_kwargs())``)."""
        import gymnasium as gym

        from .. import envs  # noqa: F401  (registers the ids in a worker process)

        return gym.make(self.env_id, **self.make_kwargs())

    def full_config(self) -> dict:
        """Every env keyword of this scenario (id defaults + overrides), plus speed and irregularity."""
        from ..envs.config import ENV_CONFIGS, default_config

        cfg = {**default_config(), **ENV_CONFIGS[self.env_id], **self.env_kwargs}
        cfg.update(self.options, seed=self.seed, env_id=self.env_id)
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in cfg.items()}

    @property
    def options(self) -> dict:
        return {"speed": self.speed, "irregularity": self.irregularity, "irregularity_seed": self.irregularity_seed}


@dataclass(frozen=True)
class Suite:
    """A named, versioned tuple of scenarios.  ``oracle``: whether ``ttb bench`` adds the best-constant
    oracle row (:mod:`ttb_env.benchmark.oracle`) by default.  ``same_rides``: the ids of suites whose episodes are
    these rides (the same scenarios, dynamics and seeds; only the observation differs), whose planners' stored rows
    stand for this suite's (:func:`ttb_env.cli.bench.read_stored`)."""

    name: str
    version: str
    scenarios: tuple
    description: str = ""
    oracle: bool = False
    same_rides: tuple = ()

    @property
    def id(self) -> str:
        return f"{self.name}-{self.version}"


DEFAULT_ID = "ttb_env/TrainTrackBridge-v0"
LONG_SPAN = {"bridge_lb": 30.0}  # same section as the paper's: f1 = 7.12 (20/30)^2 = 3.16 Hz


def _standard():
    out = []
    grid = [
        # (bridge tag, env kwargs, speed, note)
        ("span20", {}, 50.0, "off-resonance"),
        ("span20", {}, 70.0, "off-resonance"),
        ("span20", {}, 88.0, "near the bogie-distance resonance / high speed"),
        ("span30", LONG_SPAN, 55.0, "off-resonance"),
        ("span30", LONG_SPAN, 78.0, "car-length resonance f1 * 24.775 m"),
        ("span30", LONG_SPAN, 90.0, "above resonance"),
    ]
    for tag, kw, v, note in grid:
        for spec in ("german-low", "german-high"):
            for k in range(2):
                seed = 10_000 + 100 * len(out) + k
                out.append(BenchScenario(f"{tag}-v{v:.0f}-{spec}-{k}", DEFAULT_ID, v, spec, seed, seed, dict(kw),
                                         (tag, note, spec)))
    for tag, kw, v in (("span20", {}, 70.0), ("span30", LONG_SPAN, 78.0)):
        for k in range(2):
            seed = 10_000 + 100 * len(out) + k
            out.append(BenchScenario(f"{tag}-v{v:.0f}-fra-5-{k}", DEFAULT_ID, v, "fra-5", seed, seed, dict(kw),
                                     (tag, "FRA class 5", "fra-5")))
    return tuple(out)


def _smoke():
    kw = {"mr": 8, "irregularity_components": 200}
    return (
        BenchScenario("span20-v60-german-low", DEFAULT_ID, 60.0, "german-low", 101, 101, kw, ("span20",)),
        BenchScenario("span30-v78-german-high", DEFAULT_ID, 78.0, "german-high", 102, 102, {**kw, **LONG_SPAN},
                      ("span30", "resonance")),
    )


LINE_ID, VIADUCT_ID = "ttb_env/Line-v0", "ttb_env/Viaduct-v0"


def _lines():
    """The 3.3 km default line at three speeds and the 10 x 24 m viaduct at its resonances v = f1 L / i
    (i = 2: 72.9 m/s, i = 3: 48.6 m/s) and above, on both German spectra (one irregularity seed each)."""
    out = []
    for env_id, tag, speeds in ((LINE_ID, "line", (50.0, 70.0, 88.0)), (VIADUCT_ID, "viaduct", (48.6, 72.9, 85.0))):
        for v in speeds:
            for spec in ("german-low", "german-high"):
                seed = 20_000 + 100 * len(out)
                out.append(BenchScenario(f"{tag}-v{v:g}-{spec}", env_id, v, spec, seed, seed, {}, (tag, spec)))
    return tuple(out)


#: Env version of ``standard-v1``'s ids (the v1 ids: actuator dynamics and bump stops).
STANDARD_V1_ENV_VERSION = "v1"
LINE_V1_ID, VIADUCT_V1_ID = f"ttb_env/Line-{STANDARD_V1_ENV_VERSION}", f"ttb_env/Viaduct-{STANDARD_V1_ENV_VERSION}"
#: first seed of ``standard-v1`` (far from training < 900, validation 900-999 and the test seeds other
#: suites and evaluations use)
STANDARD_V1_SEED0 = 30_000


def mixed_line():
    """``standard-v1``'s third line (1.3 km, not a preset, so no agent has trained on it): a 20 m span, a
    6 x 35 m viaduct and a 50 m span between plain track (:func:`ttb_env.line.typical_span` decks)."""
    from ..line import Line, Track, typical_span

    return Line((Track(250.0), typical_span(20.0), Track(200.0), *(typical_span(35.0, gap=1.0),) * 6,
                 Track(300.0), typical_span(50.0), Track(250.0)), name="mixed-1.3km")


def _standard_v1():
    """Lines (v1 ids): the 3.3 km default line, the 10 x 24 m viaduct at its resonances v = f1 L / i
    (i = 3: 48.6 m/s, i = 2: 72.9 m/s) and at other speeds, and a 1.3 km line of its own
    (:func:`mixed_line`, given inline as a dict); German low interference up to 88 m/s, German high up to
    72.9 m/s and FRA class 5 at 40 and 48.6 m/s (faster, wheels lift off: a safety violation for every
    policy, so the episode would end early); two and four ICE3 cars.  Every policy of ``ttb bench`` and
    every point of the oracle's 5 x 7 grid completes every episode."""
    from ..line import line_to_dict

    mixed = {"line": line_to_dict(mixed_line())}
    four = {"n_vehicles": 4}
    grid = [
        # (seed index k: seeds 30000 + 100 k, tag, env id, env kwargs, speed [m/s], spectrum, note)
        (1, "line", LINE_V1_ID, {}, 70.0, "german-low", ""),
        (2, "line", LINE_V1_ID, {}, 88.0, "german-low", "high speed"),
        (4, "line", LINE_V1_ID, {}, 70.0, "german-high", ""),
        (6, "viaduct", VIADUCT_V1_ID, {}, 48.6, "german-low", "resonance i = 3"),
        (7, "viaduct", VIADUCT_V1_ID, {}, 72.9, "german-low", "resonance i = 2"),
        (8, "viaduct", VIADUCT_V1_ID, {}, 88.0, "german-low", "high speed"),
        (9, "viaduct", VIADUCT_V1_ID, {}, 48.6, "german-high", "resonance i = 3"),
        (10, "viaduct", VIADUCT_V1_ID, {}, 72.9, "german-high", "resonance i = 2"),
        (11, "viaduct", VIADUCT_V1_ID, {}, 60.0, "german-high", ""),
        (12, "viaduct", VIADUCT_V1_ID, {}, 48.6, "fra-5", "resonance i = 3, FRA class 5"),
        (13, "viaduct-4car", VIADUCT_V1_ID, four, 72.9, "german-high", "four cars, resonance i = 2"),
        (14, "viaduct-4car", VIADUCT_V1_ID, four, 88.0, "german-low", "four cars, high speed"),
        (15, "mixed", LINE_V1_ID, mixed, 60.0, "german-low", "a line of its own"),
        (16, "mixed", LINE_V1_ID, mixed, 88.0, "german-low", "a line of its own, high speed"),
        (17, "mixed", LINE_V1_ID, mixed, 70.0, "german-high", "a line of its own"),
        (18, "mixed", LINE_V1_ID, mixed, 40.0, "fra-5", "a line of its own, FRA class 5 at its 40 m/s (90 mph)"),
        (19, "mixed-4car", LINE_V1_ID, {**mixed, **four}, 70.0, "german-low", "a line of its own, four cars"),
    ]
    out = []
    for k, tag, env_id, kw, v, spec, note in grid:
        seed = STANDARD_V1_SEED0 + 100 * k
        out.append(BenchScenario(f"{tag}-v{v:g}-{spec}", env_id, v, spec, seed, seed, dict(kw),
                                 tuple(t for t in (tag, spec, note) if t)))
    return tuple(out)


def _standard_on(version):
    """``standard-v1``'s scenarios on the ids of ``version`` (``"v2"``, ``"v3"``: the same dynamics; the observation
    adds the surveyed track ahead, 50 m and 100 m of it, so that laws and agents that read it run; policies of
    other spaces do not): the suites whose boards have the clairvoyant ceiling (``ceiling``, ``ceiling-nopreview``
    of :mod:`agents.ceiling`) and every policy's gap closed between skyhook and it."""
    return tuple(BenchScenario(sc.name, sc.env_id.replace("-v1", f"-{version}"), sc.speed, sc.irregularity,
                               sc.irregularity_seed, sc.seed, dict(sc.env_kwargs), sc.tags)
                 for sc in _standard_v1())


SUITES = {
    "smoke": Suite("smoke", "v0", _smoke(), "two short scenarios for CI (coarse rail: mr = 8)"),
    "standard": Suite("standard", "v0", _standard(),
                      "28 episodes: two bridges (20 m, 30 m), three speeds each (incl. the 30 m span's "
                      "resonance), German low and high interference spectra with two irregularity seeds, "
                      "and FRA class 5 at one speed per bridge"),
    "lines": Suite("lines", "v0", _lines(),
                   "12 episodes over lines of bridges: the 3.3 km default line (Line-v0) at 50, 70, 88 m/s and the "
                   "10 x 24 m viaduct (Viaduct-v0) at its resonances 48.6, 72.9 m/s and at 85 m/s, German low and "
                   "high interference"),
    "standard-v1": Suite("standard", "v1", _standard_v1(),
                         "17 episodes over lines (v1 ids: actuator dynamics, bump stops): the 3.3 km default line "
                         "at 70 and 88 m/s, the 10 x 24 m viaduct at its resonances 48.6 and 72.9 m/s and at 60 and "
                         "88 m/s, a 1.3 km line of its own (20 m span, 6 x 35 m viaduct, 50 m span) at 40-88 m/s; "
                         "German low and high interference and FRA class 5; two and four ICE3 cars; seeds 30100+; "
                         "with the best-constant oracle",
                         oracle=True),
    "standard-v2": Suite("standard", "v2", _standard_on("v2"),
                         "standard-v1's 17 episodes on the v2 ids (the same dynamics; the surveyed track ahead in "
                         "the observation); with the best-constant oracle; its board adds the clairvoyant ceiling "
                         "and every policy's gap closed between skyhook and the ceiling", oracle=True),
    "standard-v3": Suite("standard", "v3", _standard_on("v3"),
                         "standard-v1's 17 episodes on the v3 ids (the same dynamics; 100 m of the surveyed track "
                         "ahead in the observation); with the best-constant oracle, the clairvoyant ceiling and "
                         "every policy's gap closed", oracle=True, same_rides=("standard-v2",)),
}


def suite_names() -> list:
    """Every name :func:`get_suite` accepts: the keys of :data:`SUITES` and every suite's id (``name-version``)."""
    return sorted(set(SUITES) | {s.id for s in SUITES.values()})


def get_suite(name: str) -> Suite:
    """The suite ``name``: a key of :data:`SUITES` (``smoke``, ``standard`` = ``standard-v0``, ``lines``,
    ``standard-v1``, ``standard-v2``, ``standard-v3``) or a suite id (``smoke-v0``, ``standard-v0``, ``lines-v0``, ...)."""
    if name in SUITES:
        return SUITES[name]
    for s in SUITES.values():
        if s.id == name:
            return s
    raise ValueError(f"suite = {name!r} is invalid: valid suites are {suite_names()}")
