"""Random-configuration stress of the environments: internal errors, non-finite values, contract violations.

    python benchmarks/stress_envs.py [--configs 450] [--steps 200] [--seed 0]

Draws ``--configs`` configurations over (and a little beyond) the documented ranges of
:func:`ttb_env.envs.config.default_config`, cycling over every registered id:

* the keys: vehicle presets, 1-4 cars, speed ranges in 1-300 m/s, every spectrum, amplitude scales and
  wavelength bands, controlled elements, command bounds, reward weighting and weights, observation options
  (velocity estimates, full state, preview), mode counts, bridge spans and track data, time steps and
  control intervals, suspensions as built;
* lines with random spans (``line``: 1-8 groups of spans of 10-60 m, plain track and joints between them, sometimes a
  viaduct, sometimes a deck whose bed differs), on the line ids and on a quarter of the others;
* in one configuration of three, one key set to an extreme value (log-uniform over 1e-300 to 1e300, a bool,
  a string, a NaN): the validation must refuse it clearly or the env must run.

Each configuration is built (a refusal counts apart: a ``ValueError`` that names the parameter,
``"... is invalid"``, or the memory check); then ``--steps`` steps of random actions in [-1.2, 1.2]
(clipping included) from a fixed seed, again from the same seed (determinism), and from a reset at a random
speed of the range (the ``speed`` option).  One configuration in ten also runs a 4-env vector env with
autoresets.  Counts:

* internal errors: any exception at construction that is not such a refusal, and any exception after it
  (reset, step, close);
* problems: non-finite observations, rewards or info values; an observation outside its space (shape,
  dtype), a reward not a finite Python float, flags not Python bools, a missing info key;
* nondeterminism: the same seed giving different rewards.

Prints the counts and exits 1 if any is non-zero (docs/environments.md gives the last run's counts).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
import traceback

import gymnasium as gym
import numpy as np

import ttb_env  # noqa: F401
from ttb_env.envs import ENV_CONFIGS
from ttb_env.envs.observation import FINAL_INFO_KEYS, INFO_FLAG_KEYS, INFO_KEYS
from ttb_env.line import Bridge, Line, Track, typical_span
from ttb_env.physics.irregularity import SPECTRA

#: keys a configuration may set to an extreme value
EXTREME_KEYS = ("n_vehicles", "vehicle_spacing", "speed_range", "bridge_lb", "bridge_E", "bridge_I", "bridge_mass",
                "bridge_damping", "rail_EI", "rail_mass", "rail_damping", "kf", "cf", "approach_length", "line_lead",
                "line_trail", "line_ring_length", "mb", "mr", "dt", "control_interval", "irregularity_scale",
                "irregularity_band", "irregularity_components", "irregularity_ramp", "k_range", "c_range", "a_ref",
                "w_pitch", "stroke_limit", "w_stroke", "w_effort", "safety_stroke_factor", "safety_penalty",
                "preview", "preview_horizon")


def random_line(rng):
    """A line of 1-8 spans (typical spans, a viaduct, or spans of random data) between plain track."""
    segs = [Track(float(rng.uniform(110.0, 300.0)))]  # (the ends: the whole train fits on them)
    for _ in range(int(rng.integers(1, 9))):
        kind = rng.integers(4)
        if kind == 0:  # a viaduct of a few equal spans
            span = typical_span(float(rng.uniform(10.0, 60.0)), gap=float(rng.choice([0.0, 1.0])))
            segs += [span] * int(rng.integers(2, 6))
        elif kind == 1:  # a span of random data (concrete or steel, light or heavy)
            segs.append(Bridge(lb=float(rng.uniform(5.0, 60.0)), E=float(rng.choice([3e10, 2.1e11])),
                               I=float(10 ** rng.uniform(-1.0, 1.0)), mass=float(10 ** rng.uniform(3.5, 4.8)),
                               damping=float(rng.choice([0.0, 2e4])), gap=float(rng.uniform(0.0, 3.0))))
        else:
            segs.append(typical_span(float(rng.uniform(10.0, 60.0)), gap=float(rng.uniform(0.0, 2.0))))
        if rng.random() < 0.5:
            segs.append(Track(float(rng.uniform(5.0, 300.0))))
    if rng.random() < 0.05:  # a deck on another bed: refused by the line solver, naming the segment
        i = next(k for k, sg in enumerate(segs) if isinstance(sg, Bridge))
        b = segs[i]
        segs[i] = Bridge(lb=b.lb, E=b.E, I=b.I, mass=b.mass, damping=b.damping, gap=b.gap, kf=1e8)
    segs.append(Track(float(rng.uniform(110.0, 300.0))))
    return Line(tuple(segs), name="random")


def extreme(rng, key):
    """An extreme or ill-typed value for ``key``."""
    k = rng.integers(6)
    if k == 0:
        return float(10 ** rng.uniform(-300.0, 300.0))
    if k == 1:
        return float(10 ** rng.uniform(-12.0, 12.0))
    if k == 2:
        return (float(10 ** rng.uniform(-12.0, 12.0)), float(10 ** rng.uniform(-12.0, 12.0)))
    if k == 3:
        return int(rng.choice([0, -1, 10**9]))
    return [math.nan, True, "x", None, -0.0, math.inf][int(rng.integers(6))]


def random_config(env_id, rng):
    """A configuration of ``env_id`` drawn over the documented ranges (see the module docstring), and the key set
    to an extreme value (None: none)."""
    lo = float(10 ** rng.uniform(math.log10(5.0), math.log10(150.0)))
    dt = float(rng.choice([5e-4, 1e-3, 2e-3]))
    cfg = {
        "vehicle": str(rng.choice(["ice3", "s300", "manchester", "paper-car"])),
        "n_vehicles": int(rng.integers(1, 5)),
        "speed_range": (lo, float(min(150.0, lo + rng.uniform(0.0, 40.0)))),
        "irregularity": str(rng.choice(["none"] + list(SPECTRA))),
        "irregularity_scale": float(rng.choice([0.0, 0.5, 1.0, 2.0])),
        "irregularity_band": (float(rng.uniform(0.5, 3.0)), float(rng.uniform(30.0, 200.0))),
        "irregularity_components": int(rng.choice([50, 500, 2000])),
        "controlled": str(rng.choice(["secondary", "all"])),
        "k_range": (float(rng.uniform(0.2, 1.0)), float(rng.uniform(1.0, 2.0))),
        "c_range": (float(rng.uniform(0.05, 1.0)), float(rng.uniform(1.0, 5.0))),
        "reward_weighting": str(rng.choice(["Wk", "Wb", "none"])),
        "a_ref": float(rng.choice([0.05, 0.1, 1.0])),
        "stroke_limit": float(rng.choice([0.01, 0.03, 0.1])),
        "w_effort": float(rng.choice([0.0, 0.1])),
        "velocity_estimates": bool(rng.integers(2)),
        "full_state": bool(rng.integers(2)),
        "mb": int(rng.integers(1, 6)),
        "mr": int(rng.integers(8, 48)),
        "dt": dt,
        "control_interval": dt * int(rng.integers(1, 11)),
    }
    if rng.random() < 0.3:
        cfg.update(actuator=str(rng.choice(["ideal", "lag"])), bump_stops=bool(rng.integers(2)))
    if cfg["vehicle"] != "paper-car" and rng.random() < 0.2:
        cfg.update(preview=int(rng.integers(1, 6)), preview_horizon=float(rng.uniform(1.0, 10.0)))
    on_line = ENV_CONFIGS[env_id].get("line") is not None or rng.random() < 0.25
    if on_line:
        cfg["line"] = random_line(rng) if rng.random() < 0.8 else str(rng.choice(["paper", "viaduct-10x24"]))
        cfg["mr"] = int(rng.integers(15, 40))
    else:
        cfg.update(bridge_lb=float(rng.uniform(5.0, 60.0)), kf=float(10 ** rng.uniform(7.5, 9.0)),
                   rail_EI=float(rng.choice([2 * 3.0e6, 2 * 4.3e6, 2 * 6.4e6])))
    key = None
    if rng.random() < 1 / 3:
        key = str(rng.choice(EXTREME_KEYS))
        cfg[key] = extreme(rng, key)
    return cfg, key


def check_step(env, obs, reward, term, trunc, info, final, problems, where):
    space = env.observation_space
    if obs.shape != space.shape or obs.dtype != space.dtype:
        problems.append(f"{where}: observation shape/dtype {obs.shape} {obs.dtype} != {space.shape} {space.dtype}")
    if not np.all(np.isfinite(obs)):
        problems.append(f"{where}: non-finite observation")
    if reward is not None and (type(reward) is not float or not np.isfinite(reward)):
        problems.append(f"{where}: reward {reward!r} is not a finite Python float")
    if not (type(term) is bool and type(trunc) is bool):
        problems.append(f"{where}: flags {type(term).__name__}, {type(trunc).__name__} are not Python bools")
    keys = INFO_KEYS + (INFO_FLAG_KEYS if reward is not None else ()) + (FINAL_INFO_KEYS if final else ())
    for k in keys:
        if k not in info:
            problems.append(f"{where}: info key {k!r} missing")
        elif k != "en1990_level" and not np.isfinite(info[k]) and not (k == "min_contact_force" and info[k] == np.inf):
            problems.append(f"{where}: info[{k!r}] = {info[k]!r} is not finite")


def steps(env, seed, rng, n, problems, where, options=None):
    """``n`` steps of random actions (resets at an episode's end); returns the rewards."""
    obs, info = env.reset(seed=seed, options=options)
    check_step(env, obs, None, False, False, info, False, problems, where)
    rewards = []
    for t in range(n):
        obs, r, term, trunc, info = env.step(rng.uniform(-1.2, 1.2, env.action_space.shape))
        check_step(env, obs, r, term, trunc, info, term or trunc, problems, f"{where} step {t}")
        rewards.append(r)
        if term or trunc:
            obs, info = env.reset()
    return rewards


def vector_steps(env_id, cfg, problems, where, n_steps=60):
    venv = gym.make_vec(env_id, num_envs=4, vectorization_mode="vector_entry_point", **cfg)
    venv.reset(seed=0)
    rng = np.random.default_rng(0)
    for t in range(n_steps):
        obs, r, term, trunc, info = venv.step(rng.uniform(-1.2, 1.2, venv.action_space.shape))
        if obs.shape != venv.observation_space.shape or not np.all(np.isfinite(obs)) or not np.all(np.isfinite(r)):
            problems.append(f"{where} vector step {t}: non-finite or misshaped observation/reward")
            break
    venv.close()
    return n_steps


def clear_refusal(exc):
    """Whether ``exc`` is a refusal by the validation: a ValueError naming the parameter (or the memory check)."""
    return isinstance(exc, ValueError) and (" is invalid" in str(exc) or "needs about" in str(exc))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--configs", type=int, default=450, help="random configurations [-]")
    ap.add_argument("--steps", type=int, default=200, help="env steps per run [-]")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    rng = np.random.default_rng(a.seed)
    ids = list(ENV_CONFIGS)
    counts = {"configs": 0, "ran": 0, "refused": 0, "lines": 0, "extreme": 0, "steps": 0, "internal errors": 0,
              "problems": 0, "nondeterministic": 0}
    per_id = {i: [0, 0, 0] for i in ids}  # ran, refused, internal errors
    messages, refusals, t0 = [], {}, time.perf_counter()
    for c in range(a.configs):
        env_id = ids[c % len(ids)]
        cfg, key = random_config(env_id, rng)
        counts["configs"] += 1
        counts["lines"] += isinstance(cfg.get("line"), Line)
        counts["extreme"] += key is not None
        where = f"config {c} ({env_id}, {cfg})"
        problems = []
        try:
            try:
                env = gym.make(env_id, **cfg)
            except Exception as exc:  # noqa: BLE001 - a refusal, or an internal error
                if clear_refusal(exc):
                    counts["refused"] += 1
                    per_id[env_id][1] += 1
                    name = str(exc).split(" = ")[0].split(": ")[-1]
                    refusals[name] = refusals.get(name, 0) + 1
                    continue
                raise
            crng = np.random.default_rng(c)
            first = steps(env, 1000 + c, np.random.default_rng(c), a.steps, problems, where)
            again = steps(env, 1000 + c, np.random.default_rng(c), a.steps, problems, where)
            if first != again:
                counts["nondeterministic"] += 1
                problems.append(f"{where}: the same seed gave different rewards")
            lo, hi = env.unwrapped.speed_range
            steps(env, None, crng, a.steps, problems, where + " speed option", {"speed": float(crng.uniform(lo, hi))})
            counts["steps"] += 3 * a.steps
            if c % 10 == 0:
                counts["steps"] += 4 * vector_steps(env_id, cfg, problems, where)
            env.close()
            counts["ran"] += 1
            per_id[env_id][0] += 1
        except Exception:  # noqa: BLE001 - counted and printed
            counts["internal errors"] += 1
            per_id[env_id][2] += 1
            messages.append(f"{where}: internal error\n{traceback.format_exc()}")
        counts["problems"] += len(problems)
        messages += problems[:3]
    dt = time.perf_counter() - t0
    print(", ".join(f"{k}: {v}" for k, v in counts.items()) + f" ({dt:.0f} s)")
    print("per id (ran, refused, internal errors):")
    for i, v in per_id.items():
        print(f"  {i}: {v[0]}, {v[1]}, {v[2]}")
    print("refusals by parameter:", dict(sorted(refusals.items(), key=lambda kv: -kv[1])))
    for m in messages[:20]:
        print(" ", m)
    return 1 if counts["internal errors"] or counts["problems"] or counts["nondeterministic"] else 0


if __name__ == "__main__":
    sys.exit(main())
