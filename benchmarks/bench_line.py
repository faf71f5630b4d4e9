"""Cost of an env step over a line against its length, and against today's default env (one span).

    python benchmarks/bench_line.py [--steps 3000] [--rounds 3] [--plot docs/img/line_cost.png]

Lines of 0.5 to 8 km are built from one 250 m block (plain track, a 25 m span, a 4 x 30 m viaduct with
1 m joints, plain track) repeated, between 125 m approaches; each is stepped as ``ttb_env/Line-v0``
(compiled, single env, random commands, resets included) with ``line`` replaced.  The default env
``ttb_env/TrainTrackBridge-v0`` and ``ttb_env/Line-v0`` itself are measured in the same run, the ids
in alternation, ``--rounds`` times (the machine's speed drifts by tens of per cent within minutes):
medians and the ratios of medians are printed, and the cost per step is plotted against the length.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import ttb_env  # noqa: F401
from ttb_env.envs.config import ENV_CONFIGS
from ttb_env.envs.ttb import TrainTrackBridgeEnv
from ttb_env.line import Line, Track, typical_span

LENGTHS = (0.5, 1.0, 2.0, 4.0, 8.0)  #: line lengths [km]


def block_line(km: float) -> Line:
    """A line of ``km`` kilometres (a multiple of 0.25): 125 m approaches around 250 m blocks (60 m of track, a
    25 m span, 40 m of track, a 4 x 30 m viaduct with 1 m joints, 1 m of track)."""
    block = (Track(60.0), typical_span(25.0), Track(40.0), *(typical_span(30.0, gap=1.0),) * 4, Track(1.0))
    n = max(1, round((km * 1000.0 - 250.0) / 250.0))
    return Line((Track(125.0), *block * n, Track(125.0)), name=f"blocks-{n}")


def steps_per_second(env, n_steps: int, seed: int) -> tuple:
    """``(steps/s with resets, steps/s of the steps alone)`` over ``n_steps`` random steps."""
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    t_reset = 0.0
    t0 = time.perf_counter()
    for _ in range(n_steps):
        _, _, term, trunc, _ = env.step(rng.uniform(-1, 1, env.action_space.shape))
        if term or trunc:
            t1 = time.perf_counter()
            env.reset()
            t_reset += time.perf_counter() - t1
    total = time.perf_counter() - t0
    return n_steps / total, n_steps / (total - t_reset)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--plot", default=None, help="write the cost-against-length figure (PNG)")
    a = ap.parse_args(argv)
    envs = {"TrainTrackBridge-v0": TrainTrackBridgeEnv(**ENV_CONFIGS["ttb_env/TrainTrackBridge-v0"]),
            "Line-v0": TrainTrackBridgeEnv(**ENV_CONFIGS["ttb_env/Line-v0"])}
    for km in LENGTHS:
        envs[f"{km:g} km"] = TrainTrackBridgeEnv(**dict(ENV_CONFIGS["ttb_env/Line-v0"], line=block_line(km)))
    for env in envs.values():  # warm-up: compile or load the kernels
        steps_per_second(env, 20, 0)
    sps = {name: [] for name in envs}
    for r in range(a.rounds):
        for name, env in envs.items():
            sps[name].append(steps_per_second(env, a.steps, r))
    med = {name: float(np.median([x[0] for x in v])) for name, v in sps.items()}
    med_step = {name: float(np.median([x[1] for x in v])) for name, v in sps.items()}
    base, base_step = med["TrainTrackBridge-v0"], med_step["TrainTrackBridge-v0"]
    print(f"{'env':<22}{'length [m]':>11}{'steps/s (median)':>18}{'us/step':>9}{'cost / default env':>20}"
          f"{'steps alone: us/step':>22}{'cost / default':>16}")
    for name, env in envs.items():
        line = env.task.line
        length = line.length if line is not None else float("nan")
        print(f"{name:<22}{length:>11.0f}{med[name]:>18.0f}{1e6 / med[name]:>9.1f}{base / med[name]:>20.2f}"
              f"{1e6 / med_step[name]:>22.1f}{base_step / med_step[name]:>16.2f}")
    out = {name: dict(length_m=env.task.line.length if env.task.line is not None else None, steps_per_s=med[name],
                      steps_alone_per_s=med_step[name], cost_ratio=base / med[name]) for name, env in envs.items()}
    if a.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        from ttb_env.io import atomic_save

        fig, ax = plt.subplots(figsize=(6, 3.6))
        L = [envs[f"{km:g} km"].task.line.length / 1000.0 for km in LENGTHS]
        cost = [1e6 / med[f"{km:g} km"] for km in LENGTHS]
        cost_step = [1e6 / med_step[f"{km:g} km"] for km in LENGTHS]
        ax.plot(L, cost, "o-", label="line (ring rail), compiled, resets included")
        ax.plot(L, cost_step, "s--", label="the steps alone")
        ax.plot([envs["Line-v0"].task.line.length / 1000.0], [1e6 / med["Line-v0"]], "*", ms=10, label="Line-v0")
        ax.axhline(1e6 / base, color="k", ls="--", label="TrainTrackBridge-v0 (one span)")
        ax.axhline(2e6 / base, color="r", ls=":", label="2 x TrainTrackBridge-v0")
        ax.set_xscale("log")
        ax.set_xlabel("line length [km]")
        ax.set_ylabel("wall time per env step [us]")
        ax.set_ylim(0, max(cost + [2e6 / base]) * 1.15)
        ax.legend(fontsize=8)
        ax.set_title("Cost of an env step against the line's length (same run)", fontsize=10)
        fig.tight_layout()
        atomic_save(a.plot, lambda tmp: fig.savefig(tmp, dpi=120, format="png"))
        print("wrote", a.plot)
    return out


if __name__ == "__main__":
    main()
