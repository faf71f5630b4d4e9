"""The clairvoyant ceiling: how much better than skyhook a controller of the same dampers can ride.

:class:`CeilingPlanner` is a receding-horizon cross-entropy method (CEM) over the command sequence.  It plans on
a vector env of the episode's own configuration, from snapshots of the real env (:mod:`ttb_env.envs.snapshot`), so
it knows the exact model, the actuator lags and rate limits, the bump stops and the true track ahead.  What it
optimises is what the benchmark ranks: the worst car's ISO 2631-1 ``Wk``-weighted r.m.s. acceleration ``a_w``
of the episode (``info["a_w"]``, the episode so far plus the horizon), with a safety violation (wheel lift-off,
over-stroke) as an infinite cost.

The plan is a sequence of command *offsets* added to skyhook's commands (:class:`agents.baselines.Skyhook`, its
tuned defaults), held for ``block`` seconds each over ``horizon`` seconds, on the damping command of every
controlled element of every car (``commands="damping"``, the default; ``"all"``: the stiffness commands too, twice
the dimensions, which the same samples explored far worse), with ``controlled="all"`` the primary elements too;
after the horizon, ``tail`` seconds of skyhook alone count in the cost.  Each ``replan`` seconds the planner draws
``n_samples`` sequences around its mean (warm-started from the previous plan, shifted), keeps the ``n_elite`` best
and refits, ``n_iters`` times; the zero offset (skyhook itself) and the mean are always among the samples, so a
plan is never worse than skyhook over its own horizon.  The real env then runs the best plan's first ``replan``
seconds.  Expensive by design: ``n_samples x n_iters x horizon / replan`` sub-env steps per env step.

With ``preview`` = D [m] the planner knows the true track only D m ahead of the train's front axle: beyond,
each plan's future rides a track drawn from the same spectrum with another seed (one draw per replan, faded
in over :data:`FADE` m, smoothly), so ``preview = 0`` is the no-preview ceiling of this planner.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from ttb_env.rollout import Episode

from .baselines import Skyhook

#: fade-in length of the unknown track beyond the preview distance [m] (the planner's effective preview is
#: about ``preview + FADE / 2``)
FADE = 10.0


@dataclass(frozen=True)
class CeilingConfig:
    """The planner's settings (SI units).

    horizon [s] (planned), tail [s] (skyhook alone after the horizon, in the cost: a plan must not leave the cars
    in a state that skyhook then pays for), block [s] (offsets held), replan [s] (executed of each plan),
    n_samples, n_iters, n_elite,
    sigma (initial standard deviation of the offsets [command units]), sigma_min (its floor), preview [m] of true
    track known ahead of the front axle (``inf``: all of it), commands (``"all"``: offsets on every stiffness and
    damping command; ``"damping"``: on the damping commands only, the stiffness left to skyhook's), seed (the
    planner's own random numbers)."""

    horizon: float = 1.0
    tail: float = 0.5
    block: float = 0.1
    replan: float = 0.2
    n_samples: int = 16
    n_iters: int = 2
    n_elite: int = 4
    sigma: float = 0.3
    sigma_min: float = 0.05
    preview: float = math.inf
    commands: str = "damping"
    seed: int = 0

    def __post_init__(self):
        for name, lo in (("horizon", 0.0), ("block", 0.0), ("replan", 0.0), ("sigma", 0.0)):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > lo):
                raise ValueError(f"{name} = {v!r} is invalid: valid range is ({lo}, inf)")
        if not (math.isfinite(self.tail) and self.tail >= 0.0):
            raise ValueError(f"tail = {self.tail!r} is invalid: valid range is [0, inf) [s]")
        if not self.sigma_min >= 0.0:
            raise ValueError(f"sigma_min = {self.sigma_min!r} is invalid: valid range is [0, inf)")
        if not self.preview >= 0.0:
            raise ValueError(f"preview = {self.preview!r} is invalid: valid range is [0, inf] [m]")
        if self.commands not in ("all", "damping"):
            raise ValueError(f"commands = {self.commands!r} is invalid: valid values are 'all', 'damping'")
        if not 2 <= self.n_samples <= 4096:
            raise ValueError(f"n_samples = {self.n_samples!r} is invalid: valid range is [2, 4096]")
        if not 1 <= self.n_iters <= 100:
            raise ValueError(f"n_iters = {self.n_iters!r} is invalid: valid range is [1, 100]")
        if not 1 <= self.n_elite <= self.n_samples:
            raise ValueError(f"n_elite = {self.n_elite!r} is invalid: valid range is [1, n_samples]")


class CeilingPlanner:
    """The planner for the episodes of ``env`` (a single env of this package, wrapped or not: it rides that env)
    with the settings ``config`` (:class:`CeilingConfig`).  Its candidates run on a vector env of ``env``'s
    configuration (every key of its config)."""

    def __init__(self, env, config: CeilingConfig = CeilingConfig()):
        from ttb_env.envs.vector import TrainTrackBridgeVectorEnv

        self.env = env.unwrapped
        self.config = config
        self.vec = TrainTrackBridgeVectorEnv(num_envs=config.n_samples, **self.env.config)
        self.sky = Skyhook.from_env(self.env)
        dt = self.env.config["control_interval"]
        self.steps = dict(block=_steps(config.block, dt, "block"), replan=_steps(config.replan, dt, "replan"),
                          horizon=_steps(config.horizon, dt, "horizon"),
                          tail=_steps(config.tail, dt, "tail") if config.tail > 0 else 0)
        self.n_blocks = -(-self.steps["horizon"] // self.steps["block"])
        self.n_act = n = self.env.action_space.shape[0]
        self.free = np.arange(n) >= (n // 2 if config.commands == "damping" else 0)  # (stiffness commands first)
        self.rng = np.random.default_rng(config.seed)
        self.sub_steps = 0  # sub-env steps of the planner so far
        self._alt = None

    # ------------------------------------------------------------ one plan

    def _rollouts(self, state, obs, sky_state, offsets, track):
        """The cost of each offset sequence (S, n_blocks, n_act) from ``state``: the worst car's episode ``a_w``
        [m/s²] at the end of the horizon and its skyhook tail (at the episode's end if sooner; inf at a safety
        violation)."""
        vec, S = self.vec, len(offsets)
        vec.set_state(state, np.arange(S))
        if track is not None:
            track.apply()
        obs = np.repeat(obs[None], S, axis=0)
        st = np.repeat(sky_state[None], S, axis=0)
        cost = np.full(S, np.nan)
        alive = np.ones(S, bool)
        b, n_plan = self.steps["block"], self.steps["horizon"]
        for k in range(n_plan + self.steps["tail"]):
            a, st = self.sky.predict(obs, state=st, episode_start=np.zeros(S, bool))
            if k < n_plan:
                a = np.clip(a + offsets[:, k // b], -1.0, 1.0).astype(np.float32)
            obs, _, term, _, info = vec.step(a)
            self.sub_steps += int(alive.sum())
            end = term & alive
            if end.any():
                cost[end] = np.where(info["safety_violation"][end], np.inf, info["a_w"][end])
                vec.hold(end)
                alive &= ~end
                if not alive.any():
                    break
        cost[alive] = info["a_w"][alive]
        if track is not None:
            track.restore()
        return cost

    def plan(self, state, obs, sky_state, mean, track=None):
        """The best offset sequence from ``state`` (CEM around ``mean``, (n_blocks, n_act)) and its cost."""
        c = self.config
        mean = np.where(self.free, mean, 0.0)
        sigma = np.where(self.free, c.sigma, 0.0) * np.ones_like(mean)
        best, best_cost = np.zeros_like(mean), math.inf
        for it in range(c.n_iters):
            offs = mean + sigma * self.rng.standard_normal((c.n_samples,) + mean.shape)
            offs[0] = mean
            if it == 0:
                offs[1] = 0.0  # skyhook itself
            offs = np.clip(offs, -2.0, 2.0)
            cost = self._rollouts(state, obs, sky_state, offs, track)
            order = np.argsort(cost, kind="stable")
            if cost[order[0]] < best_cost:
                best, best_cost = offs[order[0]].copy(), float(cost[order[0]])
            elite = offs[order[:c.n_elite]]
            mean = elite.mean(axis=0)
            sigma = np.where(self.free, np.maximum(elite.std(axis=0), c.sigma_min), 0.0)
        return best, best_cost

    def _track(self, state, seed, options, alt_seed):
        """The unknown track of a plan from ``state`` (None: all of it is known)."""
        if math.isinf(self.config.preview):
            return None
        return _UnknownTrack(self, state, seed, options, alt_seed)

    def _alt_env(self, options, alt_seed, seed):
        """A single env at the start of an episode of the real one's speed and spectrum but another track (an
        irregularity seed of its own, derived from the episode's ``seed`` and ``alt_seed``)."""
        from ttb_env.envs.ttb import TrainTrackBridgeEnv

        if self._alt is None:
            self._alt = TrainTrackBridgeEnv(**self.env.config)
        env = self.env
        irr_seed = int(np.random.SeedSequence([int(seed), int(alt_seed), 7]).generate_state(1)[0])
        self._alt.reset(seed=0, options=dict(speed=float(env.speed), irregularity=env.episode_irregularity,
                                             irregularity_seed=irr_seed))
        return self._alt

    # ------------------------------------------------------------ one episode

    def episode(self, seed: int, options: dict | None = None) -> dict:
        """Ride one episode (``reset(seed=seed, options=options)``) with the planner: its
        :class:`~ttb_env.rollout.Episode`; its cost (env steps, the planner's sub-env steps, wall time [s], the
        settings) in :attr:`last_cost`."""
        env, c = self.env, self.config
        t0, sub0 = time.perf_counter(), self.sub_steps
        obs, info = env.reset(seed=seed, options=options)
        self.sky.reset()
        sky_state = np.zeros((env.Nv, 4))
        mean = np.zeros((self.n_blocks, self.n_act))
        n_env, done, b, r = 0, False, self.steps["block"], self.steps["replan"]
        ret = 0.0
        alt_seed = 0
        while not done:
            state = env.get_state(records=False)
            alt_seed += 1
            best, _ = self.plan(state, obs, sky_state, mean, track=self._track(state, seed, options, alt_seed))
            for k in range(r):
                a, sky_state = self.sky.predict(obs, state=sky_state, episode_start=False)
                a = np.clip(a + best[k // b], -1.0, 1.0).astype(np.float32)
                obs, rew, done, _, info = env.step(a)
                ret += rew
                n_env += 1
                if done:
                    break
            shift = r // b  # (the blocks executed)
            mean = np.concatenate([best[shift:], np.zeros((shift,) + best.shape[1:])])
        self.last_cost = dict(env_steps=n_env, planner_steps=self.sub_steps - sub0,
                              wall_s=time.perf_counter() - t0, planner=asdict(c))
        return Episode(ret, info, n_env, True, False)


class CeilingPolicy:
    """The ceiling by name (:data:`NAMES`): each episode ridden by a :class:`CeilingPlanner` of the env it is given
    (:func:`ttb_env.rollout.rollout` hands it the episode: ``ride_episode``).  Its cost of the last episode is in
    :attr:`last_cost`.  It has no ``predict``: it needs the env itself, not only its observations."""

    def __init__(self, config: CeilingConfig = CeilingConfig()):
        self.config = config
        self.last_cost = None

    def ride_episode(self, env, seed, options=None):
        planner = CeilingPlanner(env, self.config)
        ep = planner.episode(seed, options)
        self.last_cost = planner.last_cost
        return ep

    def __repr__(self):
        return f"CeilingPolicy({self.config})"


#: the ceiling's names: ``ceiling`` knows the whole track ahead, ``ceiling-nopreview`` none of it (its future is
#: another draw of the spectrum); it commands what the env's ``controlled`` elements are
NAMES = {"ceiling": CeilingConfig(), "ceiling-nopreview": CeilingConfig(preview=0.0)}


def from_name(name: str) -> CeilingPolicy:
    """The ceiling policy of ``name`` (:data:`NAMES`)."""
    return CeilingPolicy(NAMES[name.lower()])


#: the ceiling's stored benchmark result, for tables that cannot afford the planner (train.py's final table):
#: skyhook's and the ceiling's a_w [m/s²] on every scenario of a suite's run (``python -m agents.ceiling --store
#: results/standard-v2``, from ``ttb bench --suite standard-v2 --policy skyhook --policy ceiling ...``)
STORED = Path(__file__).with_name("data") / "ceiling-standard-v2.json"


def store_benchmark(results_dir, path=STORED) -> Path:
    """Write :data:`STORED` from a benchmark output folder's ``episodes.json`` (skyhook and ceiling rows)."""
    from ttb_env.io import atomic_write_text, read_json

    data = read_json(Path(results_dir) / "episodes.json", "episodes.json")
    by = {}
    for e in data["episodes"]:
        by.setdefault(e["policy"], {})[e["scenario"]] = e["a_w"]
    if "ceiling" not in by or "skyhook" not in by:
        raise ValueError(f"results_dir = {str(results_dir)!r} is invalid: its episodes.json has no skyhook and "
                         f"ceiling rows (run ttb bench with --policy skyhook --policy ceiling)")
    rows = [{"scenario": s, "skyhook_a_w": by["skyhook"][s], "ceiling_a_w": a}
            for s, a in sorted(by["ceiling"].items()) if s in by["skyhook"]]
    out = {"suite": data["suite"], "planner": asdict(CeilingConfig()), "episodes": rows}
    atomic_write_text(Path(path), json.dumps(out, indent=1) + "\n")
    return Path(path)


def stored_ceiling(path=STORED) -> dict:
    """The stored result (:data:`STORED`) with ``below_skyhook_pct``: the ceiling's a_w below skyhook's, mean of the
    paired per-scenario ratios and its 95 % percentile-bootstrap CI over the scenarios ``(mean, low, high)`` [%]."""
    from ttb_env.benchmark.runner import bootstrap_ci

    data = json.loads(Path(path).read_text())
    pct = [100.0 * (1.0 - e["ceiling_a_w"] / e["skyhook_a_w"]) for e in data["episodes"]]
    return {**data, "below_skyhook_pct": bootstrap_ci(pct)}


class _UnknownTrack:
    """The planner's future beyond the preview: the candidate sub-envs ride, from ``preview`` m ahead of the
    front axle on, a track of the same spectrum drawn with another seed (faded in over :data:`FADE` m)."""

    def __init__(self, planner, state, seed, options, alt_seed):
        self.vec = planner.vec
        ref = planner._alt_env(options, alt_seed, seed)
        self.alt = ref.get_state(records=False).tables
        self.x_cut = max(_front(state) + planner.config.preview, 0.0)
        c = planner.config
        self.x_end = self.x_cut + (c.horizon + c.tail) * state.tables.speed + 2.0 * FADE  # (past the tail's reach)

    def apply(self):
        self._saved = self.vec.core.override_track(np.arange(self.vec.num_envs), self.x_cut, self.x_end,
                                                   self.alt, FADE)

    def restore(self):
        self.vec.core.restore_track(self._saved)


def _front(state) -> float:
    """The front axle's position [m] in ``state``."""
    f = state.fields
    return float(f["x0"] + f["speed"] * (f["t_start"] + f["step_index"] * state.config["dt"]))


def _steps(seconds, dt, name):
    n = int(round(seconds / dt))
    if n < 1 or abs(n * dt - seconds) > 1e-9 * max(1.0, seconds):
        raise ValueError(f"{name} = {seconds!r} is invalid: valid values are positive multiples of the control "
                         f"interval {dt!r} s")
    return n


# --------------------------------------------------------------------------- the study

#: the headroom study's variants: name -> (planner settings, env overrides); "base" is the reference planner
VARIANTS = {
    "base": ({}, {}),
    "samples-x2": ({"n_samples": 32}, {}),
    "samples-x4": ({"n_samples": 64}, {}),
    "samples-x8": ({"n_samples": 128}, {}),
    "horizon-x2": ({"horizon": 2.0, "tail": 1.0}, {}),
    "all-dampers": ({}, {"controlled": "all"}),
    **{f"preview-{d:g}m": ({"preview": float(d)}, {}) for d in (0, 25, 50, 100, 200)},
    # offsets on every command (the stiffness too): twice the dimensions, and far less found with them
    "all-commands": ({"commands": "all"}, {}),
    "all-commands-x2": ({"commands": "all", "n_samples": 32}, {}),
}
#: the scenarios of ``standard-v1`` the study rides (the shorter ones: the planner costs ~10^2 env steps a step)
STUDY_SCENARIOS = ("viaduct-v88-german-low", "viaduct-v72.9-german-high", "mixed-v88-german-low")


def skyhook_episode(env, seed, options) -> dict:
    """Skyhook's episode on ``env`` (the reference of every ceiling figure)."""
    from ttb_env.rollout import rollout

    res = rollout(env, Skyhook.from_env(env), seed=seed, options=options)
    return {"a_w": float(res.info["a_w"]), "ret": float(res.ret)}


def study_one(variant: str, scenario: str, suite: str = "standard-v1", seed: int = 0) -> dict:
    """One (variant, scenario) of the headroom study: the planner's and skyhook's episode."""
    from ttb_env.benchmark.suites import get_suite

    import gymnasium as gym

    sc = {s.name: s for s in get_suite(suite).scenarios}[scenario]
    settings, env_over = VARIANTS[variant]
    env = gym.make(sc.env_id, **{**sc.make_kwargs(), **env_over})
    ref = skyhook_episode(env, sc.seed, sc.options)
    planner = CeilingPlanner(env, CeilingConfig(**settings, seed=seed))
    ep = planner.episode(sc.seed, sc.options)
    a_w = float(ep.info["a_w"])
    return {"variant": variant, "scenario": scenario, "suite": suite, "env_id": sc.env_id, "env_overrides": env_over,
            "skyhook_a_w": ref["a_w"], "skyhook_ret": ref["ret"], "a_w": a_w, "ret": float(ep.ret),
            "safety_violation": bool(ep.info["safety_violation"]), **planner.last_cost,
            "gain_pct": 100.0 * (1.0 - a_w / ref["a_w"])}


def study_table(rows) -> str:
    """Markdown: each variant's a_w gain over skyhook [%] per scenario, their mean with a 95 % bootstrap CI over
    the scenarios (paired), and the planner's cost."""
    from ttb_env.benchmark.runner import bootstrap_ci, fmt_ci

    scen = list(dict.fromkeys(r["scenario"] for r in rows))
    by = {}
    for r in rows:
        by.setdefault(r["variant"], {})[r["scenario"]] = r
    head = "| variant | " + " | ".join(f"`{s}`" for s in scen) + " | mean [95 % CI] | sub-env steps per env step |"
    out = [head, "|---|" + "---|" * (len(scen) + 2)]
    for v in [v for v in VARIANTS if v in by]:
        d = by[v]
        gains = [d[s]["gain_pct"] for s in scen if s in d]
        ratio = sum(d[s]["planner_steps"] for s in d) / max(1, sum(d[s]["env_steps"] for s in d))
        cells = [f"{d[s]['gain_pct']:+.2f} %" if s in d else "—" for s in scen]
        out.append(f"| {v} | " + " | ".join(cells) + f" | {fmt_ci(bootstrap_ci(gains), 3)} % | {ratio:.0f} |")
    return "\n".join(out) + "\n"


def study_figures(rows, out_dir) -> list:
    """The headroom study's figures (written atomically): ``ceiling_convergence.png`` (the gain of the planner's
    settings against skyhook, per scenario) and ``ceiling_preview.png`` (the gain against the preview distance)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from pathlib import Path

    out_dir = Path(out_dir)
    scen = list(dict.fromkeys(r["scenario"] for r in rows))
    by = {(r["variant"], r["scenario"]): r["gain_pct"] for r in rows}
    files = []
    conv = [v for v in ("base", "samples-x2", "samples-x4", "samples-x8", "horizon-x2", "all-commands", "all-commands-x2",
                        "all-dampers") if any(k[0] == v for k in by)]
    fig, ax = plt.subplots(figsize=(8, 3.8))
    for j, s in enumerate(scen):
        ax.bar(np.arange(len(conv)) + 0.8 * (j / len(scen) - 0.4), [by.get((v, s), np.nan) for v in conv],
               0.8 / len(scen), label=s)
    ax.set_xticks(range(len(conv)), [_LABELS.get(v, v) for v in conv], fontsize=7)
    ax.set_title("Clairvoyant ceiling against its settings (damping offsets, 16 samples, 2 iterations,\n"
                 "1 s + 0.5 s tail unless said)", fontsize=9)
    files.append(_save(fig, ax, out_dir / "ceiling_convergence.png"))
    fams = [(prefix, full, n) for prefix, full, n in (("", "base", 16),)
            if any(k[0].startswith(prefix + "preview-") for k in by)]
    if fams:
        fig, ax = plt.subplots(figsize=(6.5, 3.8))
        for (prefix, full, n), style in zip(fams, ("o:", "s-")):
            dist = sorted({float(v[len(prefix) + 8:-1]) for v, _ in by if v.startswith(prefix + "preview-")})
            xs = dist + [400.0]
            for j, s in enumerate(scen):
                ys = [by.get((f"{prefix}preview-{d:g}m", s), np.nan) for d in dist] + [by.get((full, s), np.nan)]
                ax.plot(xs, ys, style, color=f"C{j}", label=f"{s}, {n} samples")
        ax.set_xticks([0, 50, 100, 200, 400], ["0", "50", "100", "200", "all"])
        ax.set_xlabel("track known ahead of the front axle, D [m]")
        ax.set_title("What preview is worth to the secondary dampers")
        files.append(_save(fig, ax, out_dir / "ceiling_preview.png"))
    return files


_LABELS = {"base": "16 samples", "samples-x2": "32 samples", "samples-x4": "64 samples", "samples-x8": "128 samples", "horizon-x2": "2 s + 1 s tail",
           "all-commands": "+ stiffness, 16", "all-commands-x2": "+ stiffness, 32", "all-dampers": "all dampers"}


def _save(fig, ax, path):
    """The study figures' common finish: the skyhook line, the gain's label, the legend; written atomically."""
    import matplotlib.pyplot as plt

    from ttb_env.io import atomic_save

    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_ylabel("a_w below skyhook [%]")
    ax.legend(fontsize=7)
    fig.tight_layout()
    path = atomic_save(path, lambda f: fig.savefig(f, dpi=110, format="png"))
    plt.close(fig)
    return path


def _main(argv=None):
    import argparse
    import json

    from ttb_env.io import atomic_write_text

    ap = argparse.ArgumentParser(prog="python -m agents.ceiling", description="The clairvoyant ceiling's headroom "
                                 "study: each variant on each scenario, one JSON line each (appended; done pairs "
                                 "are skipped, so a killed study resumes)")
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    ap.add_argument("--scenarios", nargs="+", default=list(STUDY_SCENARIOS))
    ap.add_argument("--out", default="results/ceiling_study.jsonl")
    ap.add_argument("--n-jobs", type=int, default=1)
    ap.add_argument("--store", default=None, metavar="RESULTS",
                    help="only store a benchmark run's skyhook and ceiling rows (RESULTS/episodes.json) as the ceiling "
                         "that train.py's table quotes, and exit")
    ap.add_argument("--figures", default=None, metavar="DIR",
                    help="afterwards, draw the study's figures into DIR and print its table")
    args = ap.parse_args(argv)
    if args.store:
        print(f"wrote {store_benchmark(args.store)}")
        return 0

    from joblib import Parallel, delayed

    path = Path(args.out)
    rows = [json.loads(s) for s in path.read_text().splitlines() if s.strip()] if path.exists() else []
    done = {(r["variant"], r["scenario"]) for r in rows}
    todo = [(v, s) for v in args.variants for s in args.scenarios if (v, s) not in done]
    for res in Parallel(n_jobs=args.n_jobs, return_as="generator_unordered")(delayed(study_one)(v, s) for v, s in todo):
        rows.append(res)
        atomic_write_text(path, "".join(json.dumps(r) + "\n" for r in rows))
        print(f"{res['variant']:>14} {res['scenario']:>28}: a_w {res['a_w']:.5f} vs skyhook {res['skyhook_a_w']:.5f} "
              f"({res['gain_pct']:+.2f} %), {res['wall_s']:.0f} s", flush=True)
    if args.figures:
        for f in study_figures(rows, args.figures):
            print(f"wrote {f}")
        print(study_table(rows))


if __name__ == "__main__":
    _main()
