"""The episode loop: one definition, used by the evaluation, the baselines' tuning and the benchmark;
:func:`rollout_batch` runs the same loop over the sub-envs of a natively batched vector env at once.

A policy is anything with the stable-baselines3 model interface::

    action, state = policy.predict(obs, state=None, episode_start=None, deterministic=True)

(the baselines of :mod:`agents.baselines`, an SB3 model, a model with its normalisation
statistics); the recurrent / estimator ``state`` it returns is passed back at the next step,
and ``episode_start`` is ``[True]`` at the first step of the episode only.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

__all__ = ["Episode", "rollout", "rollout_batch"]


@dataclass
class Episode:
    """What :func:`rollout` returns.

    ``ret``: sum of the rewards [-]; ``info``: the ``info`` of the last step (the env's final
    comfort and safety metrics, SI units as in :mod:`ttb_env.envs.observation`); ``steps``: the
    number of control steps; ``terminated``, ``truncated``: how it ended.
    """

    ret: float
    info: dict
    steps: int
    terminated: bool
    truncated: bool


def rollout(env, policy, seed: int | None, options: dict | None = None, *, deterministic: bool = True,
            on_step: Callable | None = None) -> Episode:
    """Run one episode of ``policy`` on ``env`` from ``env.reset(seed=seed, options=options)``.

    ``deterministic`` is passed to ``policy.predict``.  ``on_step(obs, reward, info)``, if
    given, is called after every ``env.step`` with its observation, reward and ``info`` (e.g.
    to render a frame or to track a signal).  The episode ends when the env terminates or
    truncates it.  A policy with a ``ride_episode(env, seed, options)`` method (a planner that branches from the
    env's snapshots) rides the episode itself: what it returns is the episode (``on_step`` is not called).
    """
    ride = getattr(policy, "ride_episode", None)
    if ride is not None:  # a planner that rides the env itself (agents.ceiling): its episode, by its own loop
        return ride(env, seed, options)
    obs, info = env.reset(seed=seed, options=options)
    state, start, ret, steps = None, np.array([True]), 0.0, 0
    while True:
        action, state = policy.predict(obs, state=state, episode_start=start, deterministic=deterministic)
        obs, r, term, trunc, info = env.step(action)
        ret += r
        steps += 1
        start = np.array([False])
        if on_step is not None:
            on_step(obs, r, info)
        if term or trunc:
            return Episode(ret, info, steps, bool(term), bool(trunc))


def rollout_batch(venv, policy, seeds, options: dict | None = None, *, deterministic: bool = True) -> list[Episode]:
    """One episode per seed, all at once: the loop of :func:`rollout` over the sub-envs of ``venv`` (a
    :class:`~ttb_env.envs.vector.TrainTrackBridgeVectorEnv` with ``num_envs == len(seeds)``), sub-env ``i``
    reset with ``seeds[i]`` and ``options``.  Each sub-env runs exactly the single env's episode of its seed;
    ``policy.predict`` gets the batch of observations ``(num_envs, n_obs)`` (for a batch-capable policy, e.g.
    the baselines, the same actions as row by row).  A sub-env whose episode has ended is stepped on (the
    vector env resets it) and ignored until every episode has ended (with a ``hold`` method, e.g. the package's
    vector env, it is held instead: not stepped).  Returns the episodes in seed order.
    """
    seeds = [None if s is None else int(s) for s in seeds]
    N = venv.num_envs
    if len(seeds) != N:
        raise ValueError(f"seeds: {len(seeds)} given for a vector env of num_envs = {N}: give one per sub-env")
    obs, _ = venv.reset(seed=seeds, options=options)
    hold = getattr(getattr(venv, "unwrapped", venv), "hold", None)
    state, start = None, np.ones(N, bool)
    ret, steps, done = np.zeros(N), np.zeros(N, np.int64), np.zeros(N, bool)
    out: list = [None] * N
    while not done.all():
        action, state = policy.predict(obs, state=state, episode_start=start, deterministic=deterministic)
        obs, r, term, trunc, info = venv.step(action)
        live = ~done
        ret[live] += r[live]
        steps[live] += 1
        start = np.zeros(N, bool)
        for i in np.flatnonzero(live & (term | trunc)):
            last = {k: v[i] for k, v in info.items() if not k.startswith("_") and info.get("_" + k, live)[i]}
            out[i] = Episode(float(ret[i]), last, int(steps[i]), bool(term[i]), bool(trunc[i]))
            done[i] = True
        if hold is not None and done.any():
            hold(done.copy())
    return out

