#!/usr/bin/env python3
"""End-to-end training throughput: SB3 PPO on the natively batched env against DummyVecEnv copies (issue 18).

    python benchmarks/bench_training.py                        # Line-v1, n_envs 16 32 64, 2 rounds each
    python benchmarks/bench_training.py --n-envs 16 --rounds 3 --rollouts 2

For each ``n_envs`` two PPO models with the ``ppo.yml`` hyperparameters of the id (``n_steps``,
``batch_size``, gSDE, the network, VecNormalize; one torch thread) learn on

* **batched**: the id's natively batched vector env through :class:`agents.vecenv.SB3VecEnvAdapter`
  (what ``train.py`` trains on: one process, all sub-envs stepped by one compiled call), and
* **dummy**: ``n_envs`` copies of the single env in SB3's ``DummyVecEnv`` (``make_vec_env``, what
  rl-zoo3 and a plain SB3 script use; each copy steps the same compiled physics, one call per env),

each first for one warm-up rollout (compilation, first resets), then alternately (batched, dummy,
batched, ...) for ``--rounds`` timed ``learn()`` calls of ``--rollouts`` rollouts each, so that both see
the same machine load.  Reported: env steps per second end to end (collection + PPO update), of the
collection alone (the rollout phase: policy forward passes and env steps) and the update's seconds per
rollout; the medians over the rounds and the ratio batched / dummy.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def _timer_callback():
    from stable_baselines3.common.callbacks import BaseCallback

    class RolloutTimer(BaseCallback):
        """Seconds spent collecting rollouts (between rollout start and end)."""

        def __init__(self):
            super().__init__()
            self.collect, self._t0 = 0.0, None

        def _on_rollout_start(self) -> None:
            self._t0 = time.perf_counter()

        def _on_rollout_end(self) -> None:
            self.collect += time.perf_counter() - self._t0

        def _on_step(self) -> bool:
            return True

    return RolloutTimer


def make_venv(kind: str, env_id: str, n_envs: int, seed: int, norm_kwargs):
    import gymnasium as gym
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    import ttb_env  # noqa: F401
    from agents.vecenv import SB3VecEnvAdapter

    if kind == "batched":
        vec = gym.make_vec(env_id, num_envs=n_envs, vectorization_mode="vector_entry_point")
        venv = SB3VecEnvAdapter(vec.unwrapped)
        venv.seed(seed)
    else:
        venv = make_vec_env(env_id, n_envs=n_envs, seed=seed)
    return venv if norm_kwargs is None else VecNormalize(venv, **norm_kwargs)


def make_model(kind, env_id, n_envs, seed=0):
    from stable_baselines3 import PPO

    from agents.sb3 import load_hyperparams, split_hyperparams

    hp, _, _, norm_kwargs, _ = split_hyperparams(load_hyperparams("ppo", env_id))
    policy = hp.pop("policy", "MlpPolicy")
    venv = make_venv(kind, env_id, n_envs, seed, norm_kwargs)
    return PPO(policy, venv, seed=seed, device="cpu", verbose=0, **hp), hp


def timed_learn(model, rollouts: int):
    """``learn()`` for ``rollouts`` rollouts; returns (env steps, total s, collection s)."""
    steps = rollouts * model.n_steps * model.n_envs
    cb = _timer_callback()()
    t0 = time.perf_counter()
    model.learn(total_timesteps=steps, callback=cb, reset_num_timesteps=False, progress_bar=False)
    return steps, time.perf_counter() - t0, cb.collect


def _fail(msg: str):
    print(f"bench_training.py: error: {msg}", file=sys.stderr)
    raise SystemExit(2)


def check_args(a):
    for name, v, low in (("--rounds", a.rounds, 1), ("--rollouts", a.rollouts, 1)):
        if v < low:
            _fail(f"{name} = {v} is invalid: valid range is an integer >= {low}")
    for n in a.n_envs:
        if n < 1:
            _fail(f"--n-envs = {n} is invalid: valid range is an integer >= 1")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env", default="ttb_env/Line-v1")
    p.add_argument("--n-envs", type=int, nargs="+", default=[16, 32, 64])
    p.add_argument("--rounds", type=int, default=2, help="timed learn() calls per env kind and n_envs (>= 1)")
    p.add_argument("--rollouts", type=int, default=1, help="rollouts per timed learn() call (>= 1)")
    a = p.parse_args(argv)
    check_args(a)
    import torch

    torch.set_num_threads(1)
    from agents.options import check_env_id

    try:
        check_env_id(a.env)
    except ValueError as e:
        _fail(str(e))
    rows = []
    for n in a.n_envs:
        models = {}
        for kind in ("batched", "dummy"):
            models[kind], hp = make_model(kind, a.env, n)
            timed_learn(models[kind], 1)                                     # warm-up
        res = {k: [] for k in models}
        for _ in range(a.rounds):
            for kind, m in models.items():
                steps, total, collect = timed_learn(m, a.rollouts)
                res[kind].append((steps / total, steps / collect, (total - collect) / a.rollouts))
                print(f"  n_envs {n:3d} {kind:7s}: {steps / total:8.0f} steps/s end to end, collection "
                      f"{steps / collect:8.0f} steps/s, update {(total - collect) / a.rollouts:.2f} s/rollout",
                      file=sys.stderr, flush=True)
        med = {k: [statistics.median(x[j] for x in v) for j in range(3)] for k, v in res.items()}
        rows.append((n, hp["n_steps"] * n, med))
        for m in models.values():
            m.get_env().close()
    print(f"\nSB3 PPO on {a.env} (ppo.yml: n_steps {hp['n_steps']} per env, batch_size {hp['batch_size']}, "
          f"n_epochs {hp['n_epochs']}, gSDE, VecNormalize; 1 torch thread, "
          f"{platform.processor() or platform.machine()}); "
          f"medians of {a.rounds} alternating rounds of {a.rollouts} rollout(s) each after a warm-up rollout\n")
    print("| n_envs | rollout [steps] | batched: end to end [steps/s] | DummyVecEnv: end to end [steps/s] | ratio "
          "| batched: collection [steps/s] | DummyVecEnv: collection [steps/s] | ratio | update [s/rollout] "
          "batched / dummy |")
    print("|---|---|---|---|---|---|---|---|---|")
    for n, roll, med in rows:
        b, d = med["batched"], med["dummy"]
        print(f"| {n} | {roll} | {b[0]:.0f} | {d[0]:.0f} | {b[0] / d[0]:.2f} | {b[1]:.0f} | {d[1]:.0f} | "
              f"{b[1] / d[1]:.2f} | {b[2]:.2f} / {d[2]:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
