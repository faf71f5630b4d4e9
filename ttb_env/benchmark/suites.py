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
    name: str
    version: str
    scenarios: tuple
    description: str = ""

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
}


def get_suite(name: str) -> Suite:
    if name not in SUITES:
        raise ValueError(f"suite = {name!r} is invalid: valid suites are {sorted(SUITES)}")
    return SUITES[name]
