"""Step every registered environment and print steps per second; optionally save a rendering.

    python -m ttb_env.envs [--steps 2000] [--ids ID ...] [--render docs/img/render.png [--render-id ID]]

``--render`` draws ``--render-id`` (default ``ttb_env/TrainTrackBridge-v0``) mid-episode under random
commands: one span after 45 control steps; a line with the train on its first viaduct (else its first
span), e.g. ``--render docs/img/render_line.png --render-id ttb_env/Line-v0``.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import ttb_env  # noqa: F401
from ttb_env.envs import ENV_CONFIGS


def steps_per_second(env_id: str, n_steps: int, seed: int = 0) -> tuple[float, int]:
    env = gym.make(env_id)
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    env.step(np.zeros(env.action_space.shape))  # warm-up (loads or compiles the kernel)
    env.reset(seed=seed)
    episodes = 0
    t0 = time.perf_counter()
    for _ in range(n_steps):
        _, _, term, trunc, _ = env.step(rng.uniform(-1, 1, env.action_space.shape))
        if term or trunc:
            env.reset()
            episodes += 1
    return n_steps / (time.perf_counter() - t0), episodes


def line_render_position(line, d_last: float) -> float | None:
    """Where [m] the first axle of a train ``d_last`` [m] long (first to last axle) is drawn on ``line``: 10 m
    past the whole train being on the line's first viaduct (else its first span), or the train centred on it
    if it is shorter; None for a line without spans."""
    structures = line.viaducts() or line.bridges
    if not structures:
        return None
    a, b = structures[0].x_start, structures[0].x_end
    return min(a + d_last + 10.0, 0.5 * (a + b + d_last))


def render_frame(env_id: str, seed: int = 1) -> np.ndarray:
    """An ``rgb_array`` rendering of ``env_id`` mid-episode (random commands drawn from ``seed``)."""
    env = gym.make(env_id, render_mode="rgb_array")
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    u = env.unwrapped
    target = None if u.task.line is None else line_render_position(u.task.line, u.task.d_last)
    if target is None:
        for _ in range(45):
            env.step(rng.uniform(-1, 1, env.action_space.shape))
        return env.render()
    s = u.solver
    while s.axle_positions().max() < target:
        _, _, term, trunc, _ = env.step(rng.uniform(-1, 1, env.action_space.shape))
        if term or trunc:
            raise RuntimeError(f"{env_id}: the episode ended before the first axle reached x = {target:g} m")
    return env.render()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--ids", nargs="*", default=sorted(ENV_CONFIGS))
    ap.add_argument("--render", help="save one rendering (PNG) of --render-id mid-episode")
    ap.add_argument("--render-id", default="ttb_env/TrainTrackBridge-v0",
                    help="the env id to render (default: %(default)s); a line id is drawn with the train on its "
                         "first viaduct")
    a = ap.parse_args(argv)
    print(f"{'env id':<34}{'obs':>5}{'act':>5}{'steps/s':>10}{'episodes':>10}")
    for env_id in a.ids:
        env = gym.make(env_id)
        sps, eps = steps_per_second(env_id, a.steps)
        print(f"{env_id:<34}{env.observation_space.shape[0]:>5}"
              f"{env.action_space.shape[0]:>5}{sps:>10.0f}{eps:>10}")
    if a.render:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        plt.imsave(a.render, render_frame(a.render_id))
        print("wrote", a.render)


if __name__ == "__main__":
    main()
