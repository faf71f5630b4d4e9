"""Evaluate any policy with the SB3 ``predict`` interface on fixed, held-out episodes."""

from __future__ import annotations

import functools

import json
import math
from pathlib import Path

import gymnasium as gym
import numpy as np

import ttb_env  # noqa: F401  (registers the ids)
from ttb_env.benchmark.runner import OPTIONAL_METRICS
from ttb_env.envs.observation import FINAL_METRIC_KEYS, METRIC_KEYS
from ttb_env.io import InputError, NotApplicable, atomic_write_text, read_json
from ttb_env.rollout import rollout, rollout_batch
from ttb_env.seeds import test_seeds, validation_seeds

#: Held-out test seeds (1000-1019, :func:`ttb_env.seeds.test_seeds`): never used for training or tuning.
HELD_OUT_SEEDS = test_seeds()
#: reset seeds of the evaluations during training (model selection, 900-909,
#: :func:`ttb_env.seeds.validation_seeds`): disjoint from the held-out test seeds above, which only
#: the final comparison uses
VALIDATION_SEEDS = validation_seeds()
#: per-episode ``info`` values that :func:`run_episode` records (the env's running and final metrics)
EPISODE_INFO_KEYS = METRIC_KEYS + FINAL_METRIC_KEYS + ("n_clipped",)
#: ``info`` values that :func:`run_episode` records where the env reports them (None where it does not):
#: EN 12299 N_MV vertical and C_Cz peak, wheel unloading Delta Q / Q0, bump-stop impacts and force peak
#: (:data:`ttb_env.benchmark.runner.OPTIONAL_METRICS`)
OPTIONAL_INFO_KEYS = tuple(k for k in OPTIONAL_METRICS if k not in EPISODE_INFO_KEYS)

METRICS = ("return", "a_w", "sperling_wz", "body_acc_peak", "body_acc_rms", "nmv_z", "max_stroke",
           "bump_stop_impacts", "wheel_unloading")


class NormalizedPolicy:
    """An SB3 model plus the VecNormalize statistics it was trained with, acting on raw observations."""

    def __init__(self, model, vecnorm=None):
        self.model, self.vecnorm = model, vecnorm

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        if self.vecnorm is not None:
            obs = self.vecnorm.normalize_obs(np.asarray(obs, np.float32))
        return self.model.predict(obs, state=state, episode_start=episode_start, deterministic=deterministic)


def _preview_sh(env):
    from agents.preview import PreviewSkyhook  # (agents.preview builds on agents.baselines: named here)

    return PreviewSkyhook.from_env(env)


def policies_by_name() -> dict:
    """Every policy that loads by name: ``{name: factory(env)}``: the baselines (:data:`agents.baselines.BASELINES`),
    the law over the surveyed track (``preview-sh``, the v2 ids; :mod:`agents.preview`) and the clairvoyant
    ceiling (:data:`agents.ceiling.NAMES`)."""
    from agents import baselines, ceiling

    return {**baselines.BASELINES, "preview-sh": _preview_sh,
            **{n: functools.partial(_ceiling, n) for n in ceiling.NAMES}}


def _ceiling(name, env):
    from agents import ceiling

    return ceiling.from_name(name)


def load_policy(spec: str, env, device: str = "auto", allow_pickle: bool = False, any_id: bool = False):
    """A policy by name (:func:`policies_by_name`: ``passive``, ``softest``, ``skyhook``, ``sh-add``, ``preview-sh``,
    ``ceiling``, ...) or an SB3 ``.zip``.  ``softest`` holds every controlled element at its softest bound (u_k = u_c = -1),
    the constant setting any controller must beat.

    For a model, its normalisation statistics next to it are loaded too: ``vecnormalize.json``
    (:mod:`agents.normalization`, no pickle), or an older ``vecnormalize.pkl`` only with
    ``allow_pickle`` (unpickling runs code).  A model trained on another env is refused before it
    predicts: the env id of its ``run.json`` (in its folder or the one above) and its observation and
    action spaces must match ``env``'s.  A model of ``train.py --residual`` (``residual`` in its
    ``run.json``) comes as :class:`agents.residual.ResidualPolicy`: the base's action plus its correction; one of ``train.py --action force``
    as :class:`agents.force.ForcePolicy`.  ``model.zip`` itself is stable-baselines3's format, which holds
    cloudpickled objects: load only models from a trusted source.  Errors are
    :class:`~ttb_env.io.InputError` (a ``ValueError``) naming the policy; other spaces than ``env``'s:
    :class:`~ttb_env.io.NotApplicable`.  ``any_id``: accept a model of another env id whose spaces match
    (the benchmark: a policy trained on one line runs on the others).
    """
    named = policies_by_name()
    if spec.lower() in named:
        return named[spec.lower()](env)
    path = Path(spec)
    if not path.is_file():
        raise InputError(f"policy = {spec!r} is invalid: a name {list(named)} or an existing SB3 model .zip")
    from .sb3 import ALGOS, algo_class

    run = _find_run_json(path)
    algos = [run["algo"]] if run and run.get("algo") in ALGOS else list(ALGOS)
    model, err = None, None
    for algo in algos:
        try:
            model = algo_class(algo).load(path, device=device)
            break
        except Exception as e:  # noqa: BLE001 - wrong class for this file, or a corrupt file: try the next
            err = e
    if model is None:
        raise InputError(f"policy = {spec!r}: could not load it with any of {algos}: {type(err).__name__}: "
                         f"{' '.join(str(err).split())}")
    n_train_obs = model.observation_space.shape
    privileged = bool(run) and run.get("critic") == "privileged"
    if privileged:  # train.py --critic privileged: the actor's entries only
        from .privileged import VisibleModel, visible_normalization

        model = VisibleModel(model, int(run["n_visible"]))
    check_model_env(model, env, spec, run.get("env") if run and not any_id else None)
    vecnorm = _load_normalization(path, spec, n_train_obs, allow_pickle)
    if privileged:
        vecnorm = visible_normalization(vecnorm, model.observation_space.shape[0])
    if run and run.get("residual"):  # trained by train.py --residual: the base's action + the model's correction
        from .residual import ResidualPolicy

        return ResidualPolicy(model, run["residual"], run.get("residual_scale", 0.5), vecnorm, env=env)
    if run and run.get("action") == "force":  # trained by train.py --action force: its forces, realised
        from .force import ForcePolicy

        return ForcePolicy(model, vecnorm, env=env)
    return NormalizedPolicy(model, vecnorm)


def _env_id(env) -> str | None:
    spec = getattr(env, "spec", None) or getattr(getattr(env, "unwrapped", None), "spec", None)
    return spec.id if spec is not None else None


def _bare_id(env_id: str) -> str:
    """``module:ns/Name-v0`` -> ``ns/Name-v0`` (gym.make's module prefix dropped)."""
    return env_id.split(":", 1)[1] if ":" in env_id else env_id


def _space(sp, bounds: bool = False) -> str:
    out = f"{type(sp).__name__}{tuple(sp.shape) if sp.shape is not None else ''}"
    if bounds and hasattr(sp, "low"):
        out += f" in [{np.min(sp.low):g}, {np.max(sp.high):g}]"
    return out


def check_model_env(model, env, spec: str, trained_on: str | None = None) -> None:
    """Refuse a model trained on another env than ``env``: by the env id it was trained on
    (``trained_on``, from its ``run.json``) and by its saved observation and action spaces (kind, shape,
    and the action bounds), before any prediction.  Raises :class:`~ttb_env.io.InputError` naming both."""
    target = _env_id(env)
    mo, ma, eo, ea = model.observation_space, model.action_space, env.observation_space, env.action_space
    same_obs = type(mo) is type(eo) and mo.shape == eo.shape
    same_act = type(ma) is type(ea) and ma.shape == ea.shape
    if same_act and hasattr(ma, "low") and hasattr(ea, "low"):
        same_act = bool(np.array_equal(ma.low, ea.low) and np.array_equal(ma.high, ea.high))
    same_id = trained_on is None or target is None or _bare_id(trained_on) == _bare_id(target)
    if same_obs and same_act and same_id:
        return
    b = not same_act
    raise (InputError if same_obs and same_act else NotApplicable)(f"policy = {spec!r} was trained on {trained_on or 'another env'} (observation {_space(mo)}, "
                     f"action {_space(ma, b)}); the target env {target} has observation {_space(eo)}, action "
                     f"{_space(ea, b)}: evaluate it on the env (and --env-kwargs) it was trained on")


def load_benchmark_policy(spec: str, env, allow_pickle: bool = False):
    """:func:`load_policy` for the benchmark (``ttb bench``'s default loader): a model runs on every scenario
    whose observation and action spaces are those it was trained on, whatever the env id (generalisation
    across lines and speeds is what the benchmark measures); other scenarios raise
    :class:`~ttb_env.io.NotApplicable`, which the benchmark reports as skipped."""
    return load_policy(spec, env, allow_pickle=allow_pickle, any_id=True)


def _load_normalization(path: Path, spec: str, obs_shape, allow_pickle: bool):
    """The normalisation statistics next to the model ``path`` (None if there are none), of observations of
    ``obs_shape`` (the model's)."""
    from . import normalization

    js, pkl = path.with_name(normalization.FILE), path.with_name(normalization.LEGACY_FILE)
    if js.exists():
        vn = normalization.load_stats(js)
    elif pkl.exists():
        if not allow_pickle:
            raise InputError(f"policy = {spec!r}: its normalisation statistics {str(pkl)!r} are a pickle (an older "
                             f"format), which can run code when loaded: pass --allow-pickle if it comes from a "
                             f"trusted source, or convert it once: python -m agents.normalization {pkl}")
        vn = normalization.load_legacy_pickle(pkl)
    else:
        return None
    shape = tuple(np.shape(vn.obs_rms.mean))
    if vn.norm_obs and shape != tuple(obs_shape):
        raise InputError(f"policy = {spec!r}: its normalisation statistics are of observations of shape {shape}, the "
                         f"model's are {tuple(obs_shape)}")
    return vn


def _find_run_json(path: Path):
    """``run.json`` written by train.py in the model's folder or its parent (names the algorithm and env)."""
    for folder in (path.parent, path.parent.parent):
        p = folder / "run.json"
        if p.exists():
            run = read_json(p, "run.json")
            return run if isinstance(run, dict) else None
    return None


def run_episode(policy, env, seed: int, options=None, frames: list | None = None) -> dict:
    """One episode with ``policy`` (:func:`ttb_env.rollout.rollout`); returns its seed, return, speed
    [m/s], number of steps and the env's final metrics (:data:`EPISODE_INFO_KEYS`, SI units).

    With ``frames`` (a list), ``env.render()`` is appended after every step.
    """
    on_step = None if frames is None else (lambda obs, r, info: frames.append(env.render()))
    return _result(seed, rollout(env, policy, seed, options, on_step=on_step))


def _result(seed, ep) -> dict:
    """The record of :func:`run_episode` of an :class:`~ttb_env.rollout.Episode`."""
    info = ep.info
    out = {"seed": seed, "return": float(ep.ret), "speed": float(info["speed"]), "steps": ep.steps}
    for k in EPISODE_INFO_KEYS:
        out[k] = float(info[k])
    for k in OPTIONAL_INFO_KEYS:
        out[k] = float(info[k]) if info.get(k) is not None else None
    out["safety_violation"] = bool(info.get("safety_violation", False))
    return out


#: sub-envs of one batched evaluation (:func:`evaluate`)
BATCH = 32


def evaluate(policy, env_id: str, seeds=HELD_OUT_SEEDS, env_kwargs=None, options=None, batch: int = BATCH) -> list[dict]:
    """Per-episode results of ``policy`` on ``env_id`` for each seed (the same seeds give the same episodes).

    With ``batch > 1`` and an id with a natively batched vector env, up to ``batch`` episodes run at once
    (:func:`ttb_env.rollout.rollout_batch`: each sub-env runs its seed's single-env episode, ``policy.predict``
    gets the batch of observations); ``batch = 1``: one episode after the other on the single env.
    """
    seeds = [int(s) for s in seeds]
    kw = env_kwargs or {}
    if getattr(policy, "ride_episode", None) is not None:  # a planner (agents.ceiling) rides single envs
        batch = 1
    if batch > 1 and len(seeds) > 1 and gym.spec(env_id).vector_entry_point is not None:
        out = []
        for i in range(0, len(seeds), batch):
            chunk = seeds[i:i + batch]
            venv = gym.make_vec(env_id, num_envs=len(chunk), vectorization_mode="vector_entry_point", **kw)
            out += [_result(s, ep) for s, ep in zip(chunk, rollout_batch(venv, policy, chunk, options))]
            venv.close()
        return out
    env = gym.make(env_id, **kw)
    return [run_episode(policy, env, s, options) for s in seeds]


def best_constant(env_id: str, seeds, grid=None, env_kwargs=None, batch: int = 2 * BATCH, return_grid: bool = False):
    """The best-constant oracle per seed (:mod:`ttb_env.benchmark.oracle`): every constant command ``(u_k, u_c)``
    of ``grid`` (an :class:`~ttb_env.benchmark.oracle.OracleGrid`; default 5 x 7) held on the body-carrying
    elements for the seed's whole episode, and the best one kept (:func:`~ttb_env.benchmark.oracle.pick_best`:
    lowest ``a_w`` without a safety violation), chosen *after* the episode.  Records as :func:`evaluate`'s,
    with the chosen ``u_k`` and ``u_c``; the (seed, point) episodes run ``batch`` at a time in vector envs.
    ``return_grid``: also every grid point's records, ``{(u_k, u_c): [record per seed]}``."""
    from ttb_env.benchmark.oracle import OracleGrid, constant_episodes, pick_best

    pts = (grid or OracleGrid()).points
    jobs = [(int(s), p) for s in seeds for p in pts]
    rows = []
    for i in range(0, len(jobs), batch):
        chunk = jobs[i:i + batch]
        eps = constant_episodes(env_id, [p for _, p in chunk], [s for s, _ in chunk], env_kwargs=env_kwargs)
        rows += [dict(_result(s, ep), u_k=k, u_c=c) for (s, (k, c)), ep in zip(chunk, eps)]
    per_seed = [rows[j:j + len(pts)] for j in range(0, len(rows), len(pts))]
    best = [r[pick_best(r)] for r in per_seed]
    if return_grid:  # every point's records, per point (grid order), each over the seeds
        return best, {p: [r[i] for r in per_seed] for i, p in enumerate(pts)}
    return best


def evaluate_task(task, env_id: str, env_kwargs=None, device: str = "cpu") -> list[dict] | tuple:
    """One task of a table (picklable, for worker processes): ``("policy", spec, seeds)``, a baseline name or a
    model file (:func:`load_policy`) evaluated on ``seeds`` (:func:`evaluate`); ``("oracle", grid, seeds)``:
    :func:`best_constant` with its grid's records."""
    kind, spec, seeds = task
    try:  # one torch thread per worker process
        import torch

        torch.set_num_threads(1)
    except ImportError:  # pragma: no cover - baselines need no torch
        pass
    if kind == "oracle":
        return best_constant(env_id, seeds, spec, env_kwargs, return_grid=True)
    env = gym.make(env_id, **(env_kwargs or {}))
    return evaluate(load_policy(spec, env, device=device), env_id, seeds, env_kwargs)


def summarize(episodes: list[dict]) -> dict:
    """Mean and standard deviation of each metric over episodes (NaN for a metric an episode lacks: the
    optional ones, :data:`OPTIONAL_INFO_KEYS`, of an env that does not report them)."""
    out = {}
    for k in METRICS:
        v = np.array([math.nan if e.get(k) is None else e[k] for e in episodes], float)
        out[k] = (float(v.mean()), float(v.std(ddof=1)) if len(v) > 1 else 0.0)
    return out


def _pm(m, s, fmt):
    return f"{m:{fmt}} ± {s:{fmt}}" if math.isfinite(m) else "—"


def paired_improvement(eps, ref_eps, metric: str = "a_w") -> tuple[float, float, float]:
    """Paired improvement ``100 (1 - m / m_ref)`` [%] of ``metric`` over the episodes of the same seeds (positive
    = better): mean and 95 % percentile-bootstrap CI (:func:`ttb_env.benchmark.runner.bootstrap_ci`)."""
    from ttb_env.benchmark.runner import bootstrap_ci

    ref = {e["seed"]: e[metric] for e in ref_eps}
    return bootstrap_ci([100 * (1 - e[metric] / ref[e["seed"]]) for e in eps if e["seed"] in ref])


def fmt_pct_ci(t) -> str:
    m, lo, hi = t
    return f"{m:+.1f} % [{lo:+.1f}, {hi:+.1f}]" if math.isfinite(m) else "—"


def comparison_table(results: dict[str, list[dict]], reference: str = "passive", second: str = "skyhook") -> str:
    """Markdown table: mean ± std per policy, the improvement of ``a_w`` over ``reference`` and over ``second``
    (when it is in ``results``) [%], paired on the same seeds, with 95 % bootstrap CIs, that of ``Wz`` over
    ``reference``, and EN 12299 N_MV vertical, the largest stroke [m], bump-stop impacts and the wheel
    unloading Delta Q / Q0 (— where the env does not report them)."""
    has_ref, has_2nd = reference in results, second in results and second != reference
    head = (f"| policy | a_w [m/s²] | Sperling Wz | peak acc [m/s²] | return | a_w vs {reference} [95 % CI] | "
            + (f"a_w vs {second} [95 % CI] | " if has_2nd else "")
            + f"Wz vs {reference} | N_MV z | max stroke [m] | bump-stop impacts | ΔQ/Q0 |")
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for name, eps in results.items():
        s = summarize(eps)
        ref = f"{fmt_pct_ci(paired_improvement(eps, results[reference]))} |" if has_ref else " |"
        ref += f" {fmt_pct_ci(paired_improvement(eps, results[second]))} |" if has_2nd else ""
        wz = f" {paired_improvement(eps, results[reference], 'sperling_wz')[0]:+.1f} % |" if has_ref else " |"
        lines.append(f"| {name} | {s['a_w'][0]:.4f} ± {s['a_w'][1]:.4f} | {s['sperling_wz'][0]:.3f} ± "
                     f"{s['sperling_wz'][1]:.3f} | {s['body_acc_peak'][0]:.3f} ± {s['body_acc_peak'][1]:.3f} | "
                     f"{s['return'][0]:.1f} ± {s['return'][1]:.1f} | " + ref + wz
                     + f" {_pm(*s['nmv_z'], '.3f')} | {_pm(*s['max_stroke'], '.4f')} | "
                       f"{_pm(*s['bump_stop_impacts'], '.2f')} | {_pm(*s['wheel_unloading'], '.3f')} |")
    return "\n".join(lines)


def stored_ceiling_lines(table: str, results: dict[str, list[dict]], agents, stored: dict,
                         second: str = "skyhook") -> list:
    """What a table without the planner says of the ceiling: a row of ``table``'s columns (a
    :func:`comparison_table` of ``results``) with the stored ceiling's a_w below ``second`` (skyhook;
    :func:`agents.ceiling.stored_ceiling`, other episodes, labelled so) in its column, and for each name of
    ``agents`` its gap closed between skyhook and the ceiling, estimated as its paired a_w improvement over skyhook
    on these episodes divided by the stored ceiling's (1: the ceiling's level, 0: skyhook's, < 0: worse)."""
    m, lo, hi = stored["below_skyhook_pct"]
    columns = [c.strip() for c in table.splitlines()[0].strip().strip("|").split("|")]
    cells = ["—"] * (len(columns) - 1)
    vs_second = f"a_w vs {second} [95 % CI]"
    if vs_second in columns:
        cells[columns.index(vs_second) - 1] = f"+{m:.1f} % [{lo:.1f}, {hi:.1f}]"
    label = (f"ceiling (stored: `{stored['suite']}`, {len(stored['episodes'])} other episodes, "
             f"{stored['planner']['n_samples']} samples)")
    lines = [f"| {label} | " + " | ".join(cells) + " |"]
    if second not in results:
        return lines
    gaps = []
    for name in agents:
        if name in results:
            g = paired_improvement(results[name], results[second])
            gaps.append(f"{name}: {g[0] / m:+.2f} [{g[1] / m:+.2f}, {g[2] / m:+.2f}]")
    if gaps:
        lines += ["", f"Gap closed between {second} and the ceiling (the a_w improvement over {second} on these "
                      f"episodes / the stored ceiling's {m:.1f} %; an estimate: the ceiling did not ride these "
                      f"episodes): " + "; ".join(gaps)]
    return lines


def save_results(results: dict[str, list[dict]], folder, table: str) -> None:
    """Write ``evaluation.json``, ``evaluation.csv`` and ``evaluation.md`` atomically."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    atomic_write_text(folder / "evaluation.json", json.dumps(results, indent=1))
    keys = ["policy"] + list(next(iter(results.values()))[0])
    rows = [",".join(keys)] + [",".join([name] + ["" if e.get(k) is None else str(e[k]) for k in keys[1:]])
                               for name, eps in results.items() for e in eps]
    atomic_write_text(folder / "evaluation.csv", "\n".join(rows) + "\n")
    atomic_write_text(folder / "evaluation.md", table + "\n")


def improvement(results, name, reference="passive", metric="a_w") -> float:
    """Mean paired improvement of ``metric`` of ``name`` over ``reference`` [%] (positive = better)."""
    r = np.array([e[metric] for e in results[name]]) / np.array([e[metric] for e in results[reference]])
    return float(100 * (1 - r.mean())) if len(r) else math.nan
