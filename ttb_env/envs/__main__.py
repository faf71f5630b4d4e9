"""Step every registered environment and print steps per second; optionally save a rendering.

    python -m ttb_env.envs [--steps 2000] [--render docs/img/render.png] [--ids ID ...]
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


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--ids", nargs="*", default=sorted(ENV_CONFIGS))
    ap.add_argument("--render", help="save one rendering (PNG) of the default env mid-episode")
    a = ap.parse_args(argv)
    print(f"{'env id':<34}{'backend':>9}{'obs':>5}{'act':>5}{'steps/s':>10}{'episodes':>10}")
    for env_id in a.ids:
        env = gym.make(env_id)
        sps, eps = steps_per_second(env_id, a.steps)
        print(f"{env_id:<34}{env.unwrapped.backend:>9}{env.observation_space.shape[0]:>5}"
              f"{env.action_space.shape[0]:>5}{sps:>10.0f}{eps:>10}")
    if a.render:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        env = gym.make("ttb_env/TrainTrackBridge-v0", render_mode="rgb_array")
        env.reset(seed=1)
        rng = np.random.default_rng(1)
        for _ in range(45):
            env.step(rng.uniform(-1, 1, env.action_space.shape))
        plt.imsave(a.render, env.render())
        print("wrote", a.render)


if __name__ == "__main__":
    main()
