#!/usr/bin/env python3
"""Evaluate saved models and baselines on chosen scenarios.

    python evaluate.py passive skyhook runs/ppo-Line-v3-s0/model.zip --episodes 20     # default id: ttb_env/Line-v3
    python evaluate.py skyhook --env ttb_env/PaperCar-v0 --speed 170 --irregularity none --episodes 3
    python evaluate.py runs/x/model.zip --frames out/frames --episodes 1     # PNG frames of the renderer
    python evaluate.py runs/x/model.zip --video out/episode.gif --episodes 1 # animated GIF (matplotlib/Pillow)

Episodes use the held-out seeds 1000, 1001, ... (``--seed0`` to change); the same seeds give the
same episodes for every policy, so the comparison is paired.  Writes ``evaluation.{md,json,csv}``
to ``--out`` when given.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ttb_env.envs.config import DEFAULT_ENV_ID


PROG = "evaluate.py"


def build_parser() -> argparse.ArgumentParser:
    from agents.evaluation import policies_by_name

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("policies", nargs="+", help=f"policy names ({', '.join(policies_by_name())}) or SB3 model .zip files "
                                                "(trusted files only: SB3 model files hold cloudpickled objects)")
    p.add_argument("--env", default=DEFAULT_ENV_ID)
    p.add_argument("--env-kwargs", nargs="*", help="env keywords as JSON or key=value pairs")
    p.add_argument("--episodes", type=int,
                   help="episodes per policy, >= 1 (default: ttb_env.seeds.TEST_EPISODES, 20: the held-out test "
                        "seeds 1000-1019)")
    p.add_argument("--seed0", type=int,
                   help="first seed, >= 0 (default: ttb_env.seeds.TEST_START, 1000; held-out test seeds are >= 1000)")
    p.add_argument("--speed", type=float, help="fix the speed [m/s] (reset option)")
    p.add_argument("--irregularity", help="fix the irregularity spectrum (reset option), e.g. none, fra-4")
    p.add_argument("--out", help="folder for evaluation.{md,json,csv}")
    p.add_argument("--frames", help="folder for PNG frames of the first episode of each policy")
    p.add_argument("--video", help="animated GIF of the first episode of the first policy")
    p.add_argument("--allow-pickle", action="store_true",
                   help="read a model's normalisation statistics from an older vecnormalize.pkl (unpickling runs "
                        "code: trusted files only)")
    return p


def main(argv=None) -> int:
    """``evaluate.py``: 0 if every return is finite, 1 if not; a user's error is one line on stderr, status 2."""
    a = build_parser().parse_args(argv)
    try:
        plan = prepare(a)
    except ValueError as e:
        return _error(e)
    from ttb_env.io import InputError

    try:
        return run(a, *plan)
    except InputError as e:
        return _error(e)


def _error(e) -> int:
    print(f"{PROG}: error: {e}", file=sys.stderr)
    return 2


def prepare(a):
    """Every check before an episode runs: counts, paths, env id and keywords, reset options (one reset
    of the first episode), every policy loaded.  Returns ``(env, policies, seeds, options)``."""
    import math

    from agents.evaluation import load_policy
    from agents.options import at_least, check_env_id, make_checked_env, parse_env_kwargs
    from ttb_env.io import InputError, check_output_file, check_output_folder
    from ttb_env.seeds import TEST_EPISODES, TEST_START

    at_least(a.episodes, "--episodes", 1)
    at_least(a.seed0, "--seed0", 0)
    if a.speed is not None and not (math.isfinite(a.speed) and a.speed > 0):
        raise InputError(f"--speed = {a.speed:g} is invalid: valid range is (0, inf) [m/s]")
    for opt, folder in (("--out", a.out), ("--frames", a.frames)):
        if folder is not None:
            check_output_folder(folder, opt)
    if a.video is not None:
        check_output_file(a.video, "--video")
        if Path(a.video).suffix.lower() != ".gif":
            raise InputError(f"--video = {a.video!r} is invalid: valid is a file name ending in .gif (an animated "
                             f"GIF; other formats: --frames DIR)")
    env_kwargs = parse_env_kwargs(a.env_kwargs)
    check_env_id(a.env)
    render = bool(a.frames or a.video)
    env = make_checked_env(a.env, env_kwargs, render_mode="rgb_array" if render else None)
    options = {k: v for k, v in (("speed", a.speed), ("irregularity", a.irregularity)) if v is not None}
    seed0 = TEST_START if a.seed0 is None else a.seed0
    seeds = range(seed0, seed0 + (TEST_EPISODES if a.episodes is None else a.episodes))
    try:
        env.reset(seed=seeds[0], options=options or None)
    except ValueError as e:
        raise InputError(f"--speed / --irregularity (reset options {options}): {e}") from None
    policies = {spec: load_policy(spec, env, allow_pickle=a.allow_pickle) for spec in a.policies}
    return env, policies, seeds, options


def run(a, env, policies, seeds, options) -> int:
    """Run every policy on the same episodes; print (and save) the comparison table."""
    import numpy as np

    from agents.evaluation import comparison_table, run_episode, save_results

    render = bool(a.frames or a.video)
    results = {}
    for i, (spec, policy) in enumerate(policies.items()):
        eps = []
        for j, s in enumerate(seeds):
            frames = [] if render and j == 0 else None
            eps.append(run_episode(policy, env, s, options or None, frames))
            if frames:
                _write_frames(frames, a, spec, first=(i == 0))
        results[Path(spec).stem if spec.endswith(".zip") else spec] = eps
    ref = "passive" if "passive" in results else next(iter(results))
    table = comparison_table(results, ref)
    print(table)
    if a.out:
        save_results(results, a.out, table)
    return 0 if all(np.isfinite(e["return"]) for eps in results.values() for e in eps) else 1


def _write_frames(frames, a, spec, first):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if a.frames:
        folder = Path(a.frames) / (Path(spec).stem if spec.endswith(".zip") else spec)
        folder.mkdir(parents=True, exist_ok=True)
        for k, f in enumerate(frames):
            plt.imsave(folder / f"frame_{k:04d}.png", f)
        print(f"wrote {len(frames)} frames to {folder}", file=sys.stderr)
    if a.video and first:
        from matplotlib.animation import FuncAnimation, PillowWriter

        fig = plt.figure(figsize=(frames[0].shape[1] / 100, frames[0].shape[0] / 100), dpi=100)
        ax = fig.add_axes([0, 0, 1, 1])
        ax.axis("off")
        im = ax.imshow(frames[0])
        anim = FuncAnimation(fig, lambda k: (im.set_data(frames[k]),), frames=len(frames))
        from ttb_env.io import atomic_save

        atomic_save(a.video, lambda tmp: anim.save(tmp, writer=PillowWriter(fps=25)))
        print(f"wrote {a.video}", file=sys.stderr)


if __name__ == "__main__":
    sys.exit(main())
