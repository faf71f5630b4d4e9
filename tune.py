#!/usr/bin/env python3
"""Tune an agent's hyperparameters with optuna on training and validation seeds only (issue 18).

    python tune.py --algo sac --residual skyhook --trials 16 --timesteps 30000 --n-jobs 2
    python tune.py --algo ppo --residual skyhook --trials 24 --dask local          # trials on a local Dask cluster
    python tune.py --algo tqc --dask tcp://scheduler:8786 --storage /shared/tqc.journal   # a cluster's workers

Each trial is a ``train.py`` run (the same code: batched env, residual wrapper, VecNormalize) with the
hyperparameters a TPE sampler draws from :data:`SPACES`, trained on the training seeds (``--seed`` ..
``--seed + n_envs - 1``, all < 900) and scored by the car-body ``a_w`` [m/s²] of its policy on the
validation seeds 900-909 (:data:`agents.evaluation.VALIDATION_SEEDS`) at the end of the trial.  The
held-out test seeds (>= 1000) are never run: a tuned configuration is judged on them only afterwards, by
``train.py``.  Each validation also goes to optuna's median pruner (``--no-prune``: off), which stops a
trial below the median of earlier trials at the same step.

Trials run in ``--n-jobs`` processes (joblib) or on a Dask cluster (``--dask local|ADDRESS``, the
``dask`` extra, the cluster ``ttb bench --backend dask`` uses), all on one optuna storage: a journal
file (``--storage``, default ``OUT/study.journal``; optuna's file lock makes it safe for processes on
one machine and, on a shared file system, for a cluster's workers); the trials still to run are split
evenly over the workers.  A study can be continued: a second run with the same ``--out`` adds trials
until ``--trials`` are finished (complete or pruned).

Outputs in ``--out`` (atomic): ``trial-NNNN/`` (each trial's run folder: ``run.json``, ``eval_log.csv``,
``learning_curve.png``), ``trials.csv`` (every trial: its parameters, validation a_w, a_w against
skyhook's on the same seeds [%], wall time, state) and ``best.yml``: the best trial's hyperparameters in
rl-zoo3's format, for ``agents/hyperparams/<algo>.yml`` or ``train.py --hyperparams``.
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import sys
import time
from pathlib import Path

from agents.options import at_least
from agents.sb3 import ALGOS
from ttb_env.envs.config import DEFAULT_ENV_ID
from ttb_env.io import InputError, check_output_file, check_output_folder

PROG = "tune.py"
#: train.py's file of the baselines on the validation seeds (computed by the first trial, copied to the others)
REFS = "validation_baselines.json"

#: the search space of each algorithm: name -> ("log", lo, hi) | ("float", lo, hi) | ("cat", choices).
#: ``net`` (hidden width, 2 layers) and ``log_std_init`` go into ``policy_kwargs``; ``residual_scale`` is
#: ``train.py --residual-scale`` (drawn only for a residual policy); the rest are the algorithm's keywords.
SPACES = {
    "ppo": {"learning_rate": ("log", 3e-5, 1e-3), "n_steps": ("cat", [64, 128, 256, 512]),
            "batch_size": ("cat", [256, 512, 1024]), "n_epochs": ("cat", [5, 10, 20]),
            "gamma": ("cat", [0.9, 0.95, 0.98, 0.99]), "gae_lambda": ("cat", [0.8, 0.9, 0.95]),
            "clip_range": ("cat", [0.1, 0.2, 0.3]), "log_std_init": ("float", -3.5, -0.5),
            "net": ("cat", [64, 128]), "residual_scale": ("cat", [0.2, 0.5, 1.0])},
    "sac": {"learning_rate": ("log", 1e-4, 2e-3), "batch_size": ("cat", [128, 256, 512]),
            "gamma": ("cat", [0.9, 0.95, 0.98, 0.99]), "tau": ("cat", [0.005, 0.01, 0.02, 0.05]),
            "gradient_steps": ("cat", [1, 2, 4, 8]), "learning_starts": ("cat", [1000, 5000]),
            "log_std_init": ("float", -4.0, -1.0), "net": ("cat", [64, 128, 256]),
            "residual_scale": ("cat", [0.2, 0.5, 1.0])},
}
SPACES["tqc"] = {**SPACES["sac"], "top_quantiles_to_drop_per_net": ("cat", [0, 2, 5])}
SPACES["ppo_lstm"] = {k: v for k, v in SPACES["ppo"].items() if k != "net"}


def sample(trial, algo: str, residual: bool, n_envs: int) -> tuple[dict, float | None]:
    """``(hyperparameters, residual_scale)`` of ``trial`` drawn from :data:`SPACES` (``--hyperparams`` values
    for train.py: PPO's learning rate as a linear schedule ``lin_X``, as in ``agents/hyperparams``; PPO's
    minibatch at most one rollout of the ``n_envs`` sub-envs)."""
    space, hp, scale, policy_kw = SPACES[algo], {}, None, {}
    for name, spec in space.items():
        if name == "residual_scale" and not residual:
            continue
        kind = spec[0]
        if kind == "log":
            v = trial.suggest_float(name, spec[1], spec[2], log=True)
        elif kind == "float":
            v = trial.suggest_float(name, spec[1], spec[2])
        else:
            v = trial.suggest_categorical(name, spec[1])
        if name == "residual_scale":
            scale = float(v)
        elif name == "net":
            policy_kw["net_arch"] = (f"dict(pi=[{v}, {v}], vf=[{v}, {v}])" if algo.startswith("ppo") else f"[{v}, {v}]")
        elif name == "log_std_init":
            policy_kw["log_std_init"] = f"{v:.3f}"
        elif name == "learning_rate" and algo.startswith("ppo"):
            hp[name] = f"lin_{v:.3g}"
        else:
            hp[name] = v
    if algo.startswith("ppo") and hp["batch_size"] > hp["n_steps"] * n_envs:
        hp["batch_size"] = hp["n_steps"] * n_envs
    if algo in ("sac", "tqc"):
        hp["train_freq"] = 1  # per vector step (n_envs env steps): gradient_steps per n_envs env steps
    if policy_kw:
        inner = ", ".join(f"{k}={v}" for k, v in policy_kw.items())
        hp["policy_kwargs"] = f"dict({inner})"
    return hp, scale


def build_parser():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--algo", default="sac", choices=[a for a in ALGOS if a in SPACES])
    p.add_argument("--env", default=DEFAULT_ENV_ID)
    p.add_argument("--residual", metavar="BASE", help="tune a residual policy on BASE (train.py --residual)")
    p.add_argument("--trials", type=int, default=16, help="finished trials the study should have, >= 1")
    p.add_argument("--timesteps", type=int, default=30000, help="environment steps of each trial, >= 1")
    p.add_argument("--eval-freq", type=int, help="steps between a trial's validations (default: timesteps / 3)")
    p.add_argument("--n-envs", type=int, help="parallel environments of a trial (default from the YAML)")
    p.add_argument("--seed", type=int, default=0, help="training seed of every trial (< 900)")
    p.add_argument("--sampler-seed", type=int, default=0, help="seed of the TPE sampler (worker i: + i)")
    p.add_argument("--n-jobs", type=int, default=1, help="worker processes, >= 1 (or Dask workers with --dask local)")
    p.add_argument("--dask", metavar="ADDRESS", help="run the workers on a Dask cluster: 'local' or a scheduler address")
    p.add_argument("--out", help="output folder (default runs/tune-<algo>-<env>)")
    p.add_argument("--storage", help="optuna journal file (default OUT/study.journal)")
    p.add_argument("--study-name", help="default <algo>-<env>[-residual-BASE]")
    p.add_argument("--no-prune", action="store_true", help="no median pruning")
    p.add_argument("--env-kwargs", nargs="*", help="env keywords as JSON or key=value pairs (train.py)")
    return p


def prepare(a) -> dict:
    """The checked options as a plain (picklable) dict for the workers; one ``InputError`` naming the first
    bad option."""
    from agents.options import check_env_id
    from agents.residual import check_base
    from ttb_env.seeds import check_training_seed

    at_least(a.trials, "--trials", 1)
    at_least(a.timesteps, "--timesteps", 1)
    at_least(a.n_jobs, "--n-jobs", 1)
    at_least(a.n_envs, "--n-envs", 1)
    check_training_seed(a.seed, "--seed")
    eval_freq = a.eval_freq if a.eval_freq is not None else max(1, a.timesteps // 3)
    at_least(eval_freq, "--eval-freq", 1)
    if eval_freq > a.timesteps:
        raise InputError(f"--eval-freq = {eval_freq} is invalid: valid range is [1, --timesteps = {a.timesteps}] "
                         f"(a trial is scored by its validations)")
    check_env_id(a.env)
    residual = None if a.residual is None else check_base(a.residual, "--residual")
    env = a.env.split("/")[-1]
    out = check_output_folder(a.out or f"runs/tune-{a.algo}-{env}", "--out")
    if a.storage is not None:  # (the default, OUT/study.journal, is in the folder just checked)
        check_output_file(a.storage, "--storage")
    name = a.study_name or f"{a.algo}-{env}" + (f"-residual-{residual}" if residual else "")
    return {"algo": a.algo, "env": a.env, "residual": residual, "trials": a.trials, "timesteps": a.timesteps,
            "eval_freq": eval_freq, "n_envs": a.n_envs, "seed": a.seed, "sampler_seed": a.sampler_seed,
            "out": str(out), "storage": str(a.storage or out / "study.journal"), "study": name,
            "prune": not a.no_prune, "env_kwargs": a.env_kwargs}


def _storage(path: str):
    import optuna

    return optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(path))


def _study(cfg: dict, worker: int = 0):
    import optuna

    sampler = optuna.samplers.TPESampler(seed=cfg["sampler_seed"] + worker, n_startup_trials=5)
    pruner = (optuna.pruners.MedianPruner(n_startup_trials=4, n_warmup_steps=0) if cfg["prune"]
              else optuna.pruners.NopPruner())
    return optuna.create_study(study_name=cfg["study"], storage=_storage(cfg["storage"]), direction="minimize",
                               sampler=sampler, pruner=pruner, load_if_exists=True)


def _train_args(cfg: dict, hp: dict, scale, folder: Path) -> list[str]:
    args = ["--algo", cfg["algo"], "--env", cfg["env"], "--timesteps", str(cfg["timesteps"]), "--seed",
            str(cfg["seed"]), "--eval-freq", str(cfg["eval_freq"]), "--checkpoint-freq", str(cfg["timesteps"]),
            "--out", str(folder), "--overwrite", "--no-progress",
            "--hyperparams", *[f"{k}:{v}" for k, v in hp.items()]]
    if cfg["n_envs"] is not None:
        args += ["--n-envs", str(cfg["n_envs"])]
    if cfg["residual"] is not None:
        args += ["--residual", cfg["residual"]] + (["--residual-scale", str(scale)] if scale is not None else [])
    if cfg["env_kwargs"]:
        args += ["--env-kwargs", *cfg["env_kwargs"]]
    return args


def objective(trial, cfg: dict) -> float:
    """Train one trial (train.py's :func:`train.train`, without the test-seed comparison) and return its last
    validation a_w [m/s²]; each validation is reported to the pruner."""
    import optuna

    import train
    from agents.sb3 import load_hyperparams
    from ttb_env.io import atomic_write_text

    entry = load_hyperparams(cfg["algo"], cfg["env"], cfg["residual"] is not None)
    n_envs = cfg["n_envs"] or int(entry.get("n_envs", 1))
    hp, scale = sample(trial, cfg["algo"], cfg["residual"] is not None, n_envs)
    folder = Path(cfg["out"]) / f"trial-{trial.number:04d}"
    a = train.build_parser().parse_args(_train_args(cfg, hp, scale, folder))
    last = {}

    def on_eval(steps, stats):
        last.update(stats, timesteps=steps)
        trial.report(stats["a_w"], steps)
        if trial.should_prune():
            raise optuna.TrialPruned(f"validation a_w {stats['a_w']:.4g} m/s² at {steps} steps")

    shared = Path(cfg["out"]) / REFS  # the baselines on the validation seeds: the same for every trial
    if shared.exists():
        folder.mkdir(parents=True, exist_ok=True)
        atomic_write_text(folder / REFS, shared.read_text())
    t0 = time.time()
    try:
        train.train(a, on_eval=on_eval, final=False)
        if not shared.exists() and (folder / REFS).exists():
            atomic_write_text(shared, (folder / REFS).read_text())
    finally:
        shutil.rmtree(folder / "checkpoint", ignore_errors=True)  # each trial's run stays, without the bulk
        shutil.rmtree(folder / "tb", ignore_errors=True)
        refs = folder / REFS
        sky = json.loads(refs.read_text()).get("skyhook", {}).get("a_w") if refs.exists() else None
        trial.set_user_attr("wall_s", time.time() - t0)
        trial.set_user_attr("hyperparams", {k: str(v) for k, v in hp.items()})
        if scale is not None:
            trial.set_user_attr("residual_scale", scale)
        if sky is not None and "a_w" in last:
            trial.set_user_attr("vs_skyhook_pct", 100.0 * (1.0 - last["a_w"] / sky))
    return float(last["a_w"])


def worker(cfg: dict, n_trials: int, index: int = 0) -> int:
    """One worker: ``n_trials`` trials of the shared study (its TPE sampler seeded ``sampler_seed + index``);
    returns how many it ran."""
    import optuna

    import ttb_env  # noqa: F401  (registers the ids in this process)

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = _study(cfg, index)
    before = len(study.trials)
    study.optimize(lambda t: objective(t, cfg), n_trials=n_trials, catch=(FloatingPointError,))
    return len(study.trials) - before


def remaining_trials(cfg: dict) -> int:
    """Trials still to run for the study to have ``cfg['trials']`` finished (complete or pruned) ones."""
    from optuna.trial import TrialState

    done = _study(cfg).get_trials(deepcopy=False, states=(TrialState.COMPLETE, TrialState.PRUNED))
    return max(0, cfg["trials"] - len(done))


def run_workers(cfg: dict, n_jobs: int, dask: str | None) -> None:
    """The remaining trials, split evenly over ``n_jobs`` workers: this process (``n_jobs = 1``), joblib's
    processes, or a Dask cluster's workers (``dask``: ``"local"`` or a scheduler's address)."""
    n = remaining_trials(cfg)
    if n == 0:
        return
    if dask is None and n_jobs == 1:
        worker(cfg, n)
        return
    client = None
    if dask is not None:
        try:
            from dask.distributed import Client
        except ImportError:
            raise InputError("--dask needs the optional extra: pip install 'ttb_env[dask]'") from None
        client = Client(processes=True, n_workers=n_jobs, threads_per_worker=1) if dask == "local" else Client(dask)
        if dask != "local":
            n_jobs = max(1, len(client.scheduler_info()["workers"]))
    shares = [n // n_jobs + (i < n % n_jobs) for i in range(min(n_jobs, n))]
    if client is None:
        from joblib import Parallel, delayed

        Parallel(n_jobs=len(shares), backend="loky")(delayed(worker)(cfg, k, i) for i, k in enumerate(shares))
        return
    try:
        client.gather([client.submit(worker, cfg, k, i, pure=False) for i, k in enumerate(shares)])
    finally:
        client.close()


def report(cfg: dict) -> str:
    """Write ``trials.csv`` and ``best.yml`` (atomically) and return a summary table of the best trials."""
    from optuna.trial import TrialState

    from agents.sb3 import RESIDUAL_KEY, load_hyperparams
    from ttb_env.io import atomic_write_text

    study = _study(cfg)
    out = Path(cfg["out"])
    trials = study.get_trials(deepcopy=False)
    names = sorted({k for t in trials for k in t.params})
    rows = [["number", "state", "a_w", "vs_skyhook_pct", "wall_s", *names]]
    for t in trials:
        ua = t.user_attrs
        rows.append([str(t.number), t.state.name, "" if t.value is None else f"{t.value:.6g}",
                     _fmt(ua.get("vs_skyhook_pct")), _fmt(ua.get("wall_s")),
                     *[str(t.params.get(k, "")) for k in names]])
    atomic_write_text(out / "trials.csv", "\n".join(",".join(r) for r in rows) + "\n")
    complete = sorted((t for t in trials if t.state == TrialState.COMPLETE), key=lambda t: t.value)
    if not complete:
        return f"{PROG}: no trial of {cfg['study']} has completed yet"
    best = complete[0]
    import yaml

    entry = dict(load_hyperparams(cfg["algo"], cfg["env"], cfg["residual"] is not None))
    entry.update({k: _plain(v) for k, v in best.user_attrs["hyperparams"].items()})
    entry["n_timesteps"] = float(cfg["timesteps"])
    head = (f"# tune.py: study {cfg['study']}, trial {best.number} of {len(trials)}: validation a_w "
            f"{best.value:.4g} m/s²" + (f", {best.user_attrs['vs_skyhook_pct']:+.1f} % vs skyhook"
                                         if "vs_skyhook_pct" in best.user_attrs else "")
            + (f"; train.py --residual {cfg['residual']} --residual-scale {best.user_attrs['residual_scale']}"
               if "residual_scale" in best.user_attrs else "") + "\n")
    atomic_write_text(out / "best.yml", head + yaml.safe_dump({cfg["env"] + (RESIDUAL_KEY if cfg["residual"] else ""): entry},
                                                             sort_keys=False))
    lines = [f"study {cfg['study']}: {len(complete)} complete, "
             f"{sum(t.state == TrialState.PRUNED for t in trials)} pruned; best (validation seeds 900-909):",
             "| trial | a_w [m/s²] | vs skyhook | wall [s] | parameters |", "|---|---|---|---|---|"]
    for t in complete[:5]:
        ua = t.user_attrs
        lines.append(f"| {t.number} | {t.value:.4f} | {_fmt(ua.get('vs_skyhook_pct'), '+.1f')} % | "
                     f"{_fmt(ua.get('wall_s'), '.0f')} | {json.dumps(t.params)} |")
    return "\n".join(lines)


def _fmt(v, spec=".6g"):
    return "" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, spec)


def _plain(v: str):
    """A hyperparameter's string (as train.py takes it) back as a YAML value: numbers as numbers."""
    try:
        f = float(v)
    except ValueError:
        return v
    return int(f) if f.is_integer() and "." not in v and "e" not in v.lower() else f


def main(argv=None) -> int:
    a = build_parser().parse_args(sys.argv[1:] if argv is None else argv)
    try:
        try:
            import optuna  # noqa: F401
        except ImportError:
            raise InputError("tune.py needs optuna: pip install -e '.[tune]' -c constraints.txt") from None
        cfg = prepare(a)
        Path(cfg["out"]).mkdir(parents=True, exist_ok=True)
        run_workers(cfg, a.n_jobs, a.dask)
        print(report(cfg))
    except ValueError as e:  # InputError: the user's options
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
