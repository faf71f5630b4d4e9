#!/usr/bin/env python3
"""Train an SB3 agent on a ttb_env environment and compare it with passive and skyhook suspensions.

    python train.py                                  # default: PPO from scratch on ttb_env/Line-v3 (force actions,
                                                     # a passive twin; 16 batched envs), ~6 min
    python train.py --residual skyhook               # PPO as a correction on skyhook
    python train.py --preset long                    # 5x the entry's budget (from scratch 1.5 M steps, ~25 min)
    python train.py --algo ppo_lstm --residual skyhook   # a policy with memory (RecurrentPPO)
    python train.py --out runs/x --resume            # continue an interrupted run from its last checkpoint
    python train.py evaluate runs/x/model.zip --episodes 20   # evaluate a saved model (see evaluate.py)

Outputs in ``--out``: ``run.json`` (settings), ``checkpoint/step-NNNNNNNNN/`` (model, replay buffer as
npz, VecNormalize statistics as JSON, the validation best so far; every ``--checkpoint-freq`` steps,
the last ``--keep-checkpoints`` kept, each with the sizes and SHA-256 of its files; see
:mod:`agents.checkpoints`), ``tb/`` (TensorBoard, incl. ``comfort/*`` from the env's ``info`` and
``eval/*`` on the validation seeds 900-909), ``eval_log.csv`` (every ``--eval-freq`` steps),
``best/`` (the model with the best validation return so far), ``model.zip`` + ``vecnormalize.json``
(final), ``evaluation.{md,json,csv}`` (final and best model against passive, softest and skyhook on
the held-out test episodes, seeds 1000+) and ``learning_curve.png``.

Runs stay whole: evaluations and checkpoints fall at multiples of their frequencies counted from
step 0 (a checkpoint at the next rollout start, with the training state of :mod:`agents.resume`), so
that a run resumed after a kill (``--resume``, from the newest checkpoint that passes its
checksums and loads, else the one before) evaluates at the same steps, keeps ``best/`` and
``eval_log.csv`` (the evaluations after its checkpoint are done again) and ends with the same files
as an uninterrupted one.  ``--out`` is locked while a run lasts (a second run on it is refused,
naming the first: pid, host, start time); a new run in a folder of an earlier one needs
``--overwrite``.  A user's error (an option, a file) is one line on stderr and exit status 2.
``model.zip`` is stable-baselines3's format, which holds cloudpickled objects: load only models from
a trusted source.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from agents.options import at_least, check_env_id, make_checked_env, parse_env_kwargs
from agents.sb3 import ALGOS
from ttb_env.envs.config import DEFAULT_ENV_ID
from ttb_env.io import InputError, check_output_folder

PRESETS = {"default": 1.0, "long": 5.0, "smoke": None}
PROG = "train.py"
#: the baselines of the final table, in its order (names of :data:`agents.baselines.NAMES`); ``softest`` is
#: taken from the oracle's grid when it is a point of it
FINAL_BASELINES = ("passive", "softest", "skyhook", "hybrid", "sh-add")


def parse_hyperparams(items):
    """``--hyperparams`` items ``key:value`` -> dict.  Values are read by :func:`agents.literals.read_value`
    (literals, lists, ``dict(...)``, torch activation names; no ``eval``); other words stay strings
    (``auto``, ``lin_1e-3``).  A malformed item raises :class:`~ttb_env.io.InputError`."""
    from agents.literals import read_value

    out = {}
    for item in items or []:
        if ":" not in item:
            raise InputError(f"--hyperparams item {item!r} is invalid: give key:value")
        k, v = item.split(":", 1)
        if not k.isidentifier():
            raise InputError(f"--hyperparams item {item!r} is invalid: {k!r} is not a parameter name")
        out[k] = read_value(v, k)
    return out


def build_parser():
    from agents.baselines import NAMES

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--algo", default="ppo", choices=ALGOS,
                   help="ppo_lstm: sb3-contrib's RecurrentPPO (an LSTM policy: memory of the ride so far)")
    p.add_argument("--env", default=DEFAULT_ENV_ID)
    p.add_argument("--preset", default="default", choices=sorted(PRESETS),
                   help="default: the YAML budget (~10 min on 2 cores); long: 5x; smoke: tiny (tests)")
    p.add_argument("--timesteps", type=int, help="total environment steps, >= 1 (overrides the preset)")
    p.add_argument("--n-envs", type=int, help="parallel environments, >= 1 (default from the YAML)")
    p.add_argument("--seed", type=int, default=0,
                   help="training seed: the training envs reset with seeds SEED .. SEED + n_envs - 1, which must be "
                        "training seeds (< 900; ttb_env.seeds)")
    p.add_argument("--env-kwargs", nargs="*", help="env keywords as JSON or key=value pairs")
    p.add_argument("--hyperparams", nargs="*", metavar="KEY:VALUE",
                   help="override YAML hyperparameters, rl-zoo3 style (values: literals, lists, dict(...), "
                        "nn.ReLU-style activation names; no code is run), "
                        "e.g. --hyperparams use_sde:True learning_rate:3e-4")
    p.add_argument("--out", help="output folder (default runs/<algo>-<env>-s<seed>); locked while the run lasts")
    p.add_argument("--resume", action="store_true",
                   help="continue from the newest good checkpoint in --out (a bad one falls back to the one before)")
    p.add_argument("--overwrite", action="store_true",
                   help="start a new run in an --out that holds an earlier run's checkpoints (they, best/ and "
                        "eval_log.csv are removed)")
    p.add_argument("--allow-pickle", action="store_true",
                   help="resume from a checkpoint of the older pickle format (vecnormalize.pkl, "
                        "replay_buffer.pkl): unpickling runs code, so only for trusted files")
    p.add_argument("--device", default="cpu", help="torch device (cpu, cuda, auto)")
    p.add_argument("--checkpoint-freq", type=int, default=10000,
                   help="environment steps between checkpoints, >= 1 (at multiples of it, counted from 0)")
    p.add_argument("--keep-checkpoints", type=int, default=2, help="checkpoints kept, >= 2 (default %(default)s)")
    p.add_argument("--eval-freq", type=int, default=40000,
                   help="environment steps between evaluations on the validation seeds 900-909, at multiples of it "
                        "counted from 0 (0 = off)")
    p.add_argument("--eval-episodes", type=int, default=20,
                   help="held-out test episodes of the final comparison, >= 1 (seeds 1000, 1001, ...)")
    p.add_argument("--oracle-grid", default="soft",
                   help="the best-constant oracle of the final table: 'soft' (u_k = -1, the softest stiffness, x 7 "
                        "damping commands: where the full grid's best lay on every line scenario of standard-v1), "
                        "NKxNC (e.g. 5x7, the benchmark's: 5x the cost) or 'none'")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--residual", metavar="BASE",
                   help="train a residual policy: the env gets BASE's action + SCALE x the agent's (agents.residual; "
                        f"BASE: {', '.join(NAMES)})")
    p.add_argument("--residual-scale", type=float, metavar="S",
                   help="bound of the residual correction, in (0, 2] (default 0.5; needs --residual)")
    p.add_argument("--action", default=None, metavar="A",
                   help="what the agent's damping actions are: 'setting' (the env's commands) or 'force' (a desired "
                        "force per damper, realised where the damper can dissipate it: agents.force); default: force "
                        "from scratch, setting with --residual")
    p.add_argument("--critic", default="observation", metavar="C",
                   help="what the value function sees in training: 'observation' (the policy's) or 'privileged' "
                        "(also the solver state and the exact track ahead; the policy sees its observation only: "
                        "agents.privileged)")
    p.add_argument("--reward-baseline", default=None, metavar="B",
                   help="the training reward: 'none' (the env's), 'passive' (the env's minus that of a passive "
                        "twin on the same track, agents.twin: a control variate), 'passive-fit' (minus beta x the "
                        "twin's, beta fitted to the rewards) or 'policy' (minus that of a twin riding the policy's "
                        "deterministic action); evaluations unchanged; default: passive-fit from scratch, none with "
                        "--residual")
    return p


def prepare(a) -> SimpleNamespace:
    """Every check of the options ``a`` before any work (one ``ValueError`` naming the option for the first
    bad one); returns the run's plan: env keywords, hyperparameters, budget, output folder."""
    from agents.sb3 import load_hyperparams, split_hyperparams
    from ttb_env.seeds import check_training_seed

    at_least(a.timesteps, "--timesteps", 1)
    at_least(a.n_envs, "--n-envs", 1)
    at_least(a.checkpoint_freq, "--checkpoint-freq", 1)
    at_least(a.keep_checkpoints, "--keep-checkpoints", 2)
    at_least(a.eval_freq, "--eval-freq", 0)
    at_least(a.eval_episodes, "--eval-episodes", 1)
    if a.resume and a.overwrite:
        raise InputError("--resume and --overwrite exclude each other: continue the run, or start again")
    env_kwargs = parse_env_kwargs(a.env_kwargs)
    if env_kwargs.get("render_mode") is not None:
        raise InputError(f"--env-kwargs render_mode = {env_kwargs['render_mode']!r} is invalid: the training envs "
                         f"render nothing (valid: None; frames of a trained model: evaluate.py --frames)")
    residual = _residual_option(a)
    from agents.twin import check_reward_baseline

    # from scratch the recipe that learns (docs/training.md, "Force actions"); a residual corrects the base's commands
    reward_baseline = check_reward_baseline(a.reward_baseline or ("none" if residual else "passive-fit"))
    action = _action_option(a, residual)
    critic = str(a.critic).lower()
    if critic not in ("observation", "privileged"):
        raise InputError(f"--critic = {a.critic!r} is invalid: valid values are ['observation', 'privileged']")
    if critic == "privileged" and a.algo not in ("ppo", "sac"):
        raise InputError(f"--critic = 'privileged' is invalid with --algo {a.algo}: valid with ppo, sac")
    a.action, a.reward_baseline, a.critic = action, reward_baseline, critic  # the defaults resolved, for the run
    oracle_grid(a.oracle_grid)
    hp, n_envs, n_timesteps, norm_kwargs, noise = split_hyperparams(
        {**load_hyperparams(a.algo, a.env, residual is not None, reward_baseline != "none", action == "force"),
         **parse_hyperparams(a.hyperparams)})
    if a.preset == "smoke":
        n_timesteps = 600
        hp.update({k: v for k, v in {"n_steps": 64, "batch_size": 32, "learning_starts": 100,
                                     "buffer_size": 5000}.items() if k in hp})
    else:
        n_timesteps = int(n_timesteps * PRESETS[a.preset])
    if a.timesteps is not None:
        n_timesteps = a.timesteps
    if a.n_envs is not None:
        n_envs = a.n_envs
    check_training_seed(a.seed, "--seed")
    check_training_seed(a.seed + n_envs - 1, f"--seed + n_envs - 1 (n_envs = {n_envs})")
    out = check_output_folder(a.out or f"runs/{a.algo}-{a.env.split('/')[-1]}-s{a.seed}", "--out")
    return SimpleNamespace(env_kwargs=env_kwargs, hp=hp, n_envs=n_envs, n_timesteps=n_timesteps,
                           norm_kwargs=norm_kwargs, noise=noise, out=out, residual=residual,
                           reward_baseline=reward_baseline, action=action, critic=critic)


def oracle_grid(text: str):
    """``--oracle-grid`` -> an :class:`~ttb_env.benchmark.oracle.OracleGrid` (None for ``none``)."""
    from ttb_env.benchmark.oracle import OracleGrid

    t = str(text).lower()
    if t == "none":
        return None
    if t == "soft":
        return OracleGrid(u_k=(-1.0,), u_c=OracleGrid.regular(1, 7).u_c)
    try:
        return OracleGrid.parse(t)
    except ValueError:
        raise InputError(f"--oracle-grid = {text!r} is invalid: give soft, none or NKxNC (e.g. 5x7)") from None


def _residual_option(a):
    """``--residual BASE`` / ``--residual-scale S`` -> ``(base, scale)`` or None (checked, naming the option)."""
    from agents.residual import DEFAULT_SCALE, check_base, check_scale

    if a.residual is None:
        if a.residual_scale is not None:
            raise InputError(f"--residual-scale = {a.residual_scale:g} is invalid without --residual BASE")
        return None
    base = check_base(a.residual, "--residual")
    scale = check_scale(DEFAULT_SCALE if a.residual_scale is None else a.residual_scale, "--residual-scale")
    return base, scale


def _action_option(a, residual) -> str:
    """``--action setting|force`` (checked, naming the option; ``force`` excludes ``--residual``)."""
    from agents.force import ACTIONS

    action = str(a.action or ("setting" if residual else "force")).lower()
    if action not in ACTIONS:
        raise InputError(f"--action = {a.action!r} is invalid: valid values are {list(ACTIONS)}")
    if action == "force" and residual is not None:
        raise InputError("--action = 'force' is invalid with --residual: a residual corrects the base's commands")
    return action


def check_heavy(a, plan) -> None:
    """The checks that import torch and build an env (after the lock is taken): algorithm keywords,
    VecNormalize keywords, device, env id and configuration (in this process, before any worker)."""
    import torch

    from agents.sb3 import algo_class, check_algo_kwargs, check_normalize_kwargs

    check_env_id(a.env)
    check_algo_kwargs(algo_class(a.algo), plan.hp)
    check_normalize_kwargs(plan.norm_kwargs)
    try:
        dev = torch.device(a.device) if a.device != "auto" else None
    except RuntimeError as e:
        raise InputError(f"--device = {a.device!r} is invalid: {e}") from None
    if dev is not None and dev.type == "cuda" and not torch.cuda.is_available():
        raise InputError(f"--device = {a.device!r} is invalid: CUDA is not available here (use cpu or auto)")
    noise_type, std = plan.noise
    if noise_type is not None:
        try:
            ok = float(std) > 0 and np.isfinite(float(std))
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise InputError(f"noise_std = {std!r} is invalid: valid range is (0, inf)")
    env = make_checked_env(a.env, plan.env_kwargs)
    check_buffer_memory(plan.hp, env.observation_space.shape[0], env.action_space.shape[0])
    env.close()


def check_buffer_memory(hp, n_obs, n_act) -> None:
    """Refuse a replay buffer that cannot be allocated (``buffer_size`` transitions of float32 observations,
    next observations, actions, reward, done and timeout), before the model is built."""
    from ttb_env.params import check_memory

    n = hp.get("buffer_size")
    if n is not None:
        try:
            check_memory(f"--hyperparams buffer_size = {n!r}", float(n) * (2 * n_obs + n_act + 3) * 4.0)
        except ValueError as e:
            raise InputError(str(e)) from None


def make_env(env_id, n_envs, seed, env_kwargs, norm_kwargs, residual=None, reward_baseline="none", action="setting"):
    """The training vector env and its VecNormalize (or None): the id's natively batched vector env in this
    process (:class:`agents.vecenv.SB3VecEnvAdapter`; sub-env ``i`` resets with seed ``seed + i``, as SB3's
    ``make_vec_env`` would seed ``n_envs`` copies of the single env, with the same episodes).  ``residual``
    ``(base, scale)``: wrapped in :class:`agents.residual.ResidualVecEnv` (under the VecNormalize).
    ``reward_baseline="passive"``: the reward relative to a passive twin (:class:`agents.twin.PassiveTwinVecEnv`,
    on the adapter).  ``action="force"``: force actions (:class:`agents.force.ForceVecEnv`, under the VecNormalize)."""
    import gymnasium as gym
    from stable_baselines3.common.vec_env import VecNormalize

    import ttb_env  # noqa: F401
    from agents.vecenv import SB3VecEnvAdapter

    env_id = env_id.split(":", 1)[-1]
    def vector_env():
        return gym.make_vec(env_id, num_envs=n_envs, vectorization_mode="vector_entry_point", **env_kwargs).unwrapped

    venv = SB3VecEnvAdapter(vector_env())
    venv.seed(seed)
    if reward_baseline != "none":
        from agents.twin import PassiveTwinVecEnv

        venv = PassiveTwinVecEnv(venv, vector_env(), fit=reward_baseline == "passive-fit")  # policy: _run sets it
    if residual is not None:
        from agents.residual import ResidualVecEnv

        probe = gym.make(env_id, **env_kwargs)
        venv = ResidualVecEnv(venv, residual[0], residual[1], env=probe)
        probe.close()
    if action == "force":
        from agents.force import ForceVecEnv

        probe = gym.make(env_id, **env_kwargs)
        venv = ForceVecEnv(venv, env=probe)
        probe.close()
    vecnorm = None if norm_kwargs is None else VecNormalize(venv, **norm_kwargs)
    return (venv if vecnorm is None else vecnorm), vecnorm


#: what a run writes in ``--out`` besides ``run.json`` (removed by ``--overwrite``)
RUN_OUTPUTS = ("checkpoint", "best", "eval_log.csv", "validation_baselines.json", "model.zip", "vecnormalize.json",
               "vecnormalize.pkl", "evaluation.md", "evaluation.json", "evaluation.csv", "learning_curve.png")


def _earlier_run(out: Path, a) -> None:
    """A new run (no ``--resume``) in a folder with an earlier run's checkpoints: refused unless
    ``--overwrite`` (then the earlier run's outputs are removed), so that no folder mixes two runs."""
    from agents.checkpoints import find_checkpoints

    cps = find_checkpoints(out / "checkpoint")
    if not cps and not (out / "eval_log.csv").exists() and not (out / "best").exists():
        return
    if not a.overwrite:
        what = f"{len(cps)} checkpoint(s)" if cps else "the evaluations of an earlier run"
        raise InputError(f"--out = {str(out)!r} holds {what}: pass --resume to continue that run, or --overwrite "
                         f"to start a new one (its checkpoints, best/ and eval_log.csv are removed)")
    _clear_outputs(out, "--overwrite: the earlier run's outputs removed")


def _same_run(a, plan) -> None:
    """``--resume`` with other settings than the run's ``run.json`` (algorithm, env, n_envs, env keywords)
    is refused, naming the option."""
    from ttb_env.io import read_json

    out, n_envs, env_kwargs = plan.out, plan.n_envs, plan.env_kwargs
    if not (out / "run.json").exists():
        return
    prev = read_json(out / "run.json", "run.json")
    res = plan.residual or (None, None)
    for key, val in (("algo", a.algo), ("env", a.env), ("n_envs", n_envs), ("env_kwargs", env_kwargs),
                     ("residual", res[0]), ("residual_scale", res[1]), ("reward_baseline", plan.reward_baseline),
                     ("action", plan.action)):
        if isinstance(prev, dict) and prev.get(key, val) != val:
            raise InputError(f"--resume: {out / 'run.json'} is a run of {key} = {prev[key]!r}, not {val!r}: "
                             f"give the same --{key.replace('_', '-')} (or another --out)")


def _check_records(out: Path) -> None:
    """``--resume``: the run folder's ``eval_log.csv`` and ``best/best.json`` readable, before any work (one
    line naming the bad file and line; a corrupt ``validation_baselines.json`` is computed again)."""
    from agents.checkpoints import read_eval_log
    from ttb_env.io import read_json

    read_eval_log(out / "eval_log.csv")
    best = out / "best" / "best.json"
    if best.exists():
        rec = read_json(best, "best.json")
        if not (isinstance(rec, dict) and isinstance(rec.get("timesteps"), int)
                and isinstance(rec.get("mean_return"), (int, float))):
            raise InputError(f"best.json {str(best)!r} is corrupt: no timesteps and mean_return; fix or remove "
                             f"best/ (the checkpoint's copy is restored)")


def _clear_outputs(out: Path, why: str) -> None:
    """Remove what an earlier run wrote in ``out`` (:data:`RUN_OUTPUTS`; not its TensorBoard logs)."""
    removed = False
    for name in RUN_OUTPUTS:
        p = out / name
        if p.is_dir():
            shutil.rmtree(p)
        elif p.exists():
            p.unlink()
        else:
            continue
        removed = True
    if removed:
        print(f"{PROG}: {out}: {why}", file=sys.stderr)


def _load_checkpoint(cp, Algo, venv, vecnorm, device, allow_pickle, on_model=None):
    """Load the verified checkpoint ``cp`` into a model on ``venv`` (and ``vecnorm``); any failure raises.
    ``on_model(model)`` runs once the model and its statistics are loaded, before the envs are replayed."""
    from agents import normalization, resume
    from agents.checkpoints import LEGACY_REPLAY, load_replay_buffer

    # force_reset=False: the zip's _last_obs is the replayed envs' (SB3 would reset them with the first seeds)
    model = Algo.load(cp.file("model"), env=venv, device=device, force_reset=False)
    rb = cp.file("replay_buffer")
    if rb is not None:
        if rb.name == LEGACY_REPLAY or rb.suffix == ".pkl":
            model.load_replay_buffer(rb)  # verify() admitted it only with --allow-pickle
        else:
            load_replay_buffer(model.replay_buffer, rb)
    vn = cp.file("vecnormalize")
    if (vn is None) != (vecnorm is None):
        raise InputError(f"normalisation statistics {'missing' if vn is None else 'present'} in {cp.path}, but the "
                         f"run's normalize setting says {'yes' if vecnorm is not None else 'no'}")
    if vn is not None:
        if vn.suffix == ".pkl":  # verify() admitted it only with --allow-pickle
            normalization.restore_stats(vecnorm, normalization.stats_dict(normalization.load_legacy_pickle(vn)), vn)
        else:
            normalization.restore(vecnorm, vn)
        vecnorm.training = True
    if int(model.num_timesteps) != cp.steps:
        raise InputError(f"{cp.file('model')} holds {model.num_timesteps} steps, its state.json {cp.steps}")
    ts = cp.file("train_state")
    if ts is None:  # a checkpoint of an earlier version: the envs start new episodes, the generators as seeded
        print(f"{PROG}: {cp.path} holds no training state ({resume.FILE}): the resumed run continues from the "
              f"model but is not the uninterrupted run", file=sys.stderr)
        return model, None
    state = resume.load(ts)
    if on_model is not None:
        on_model(model)
    resume.restore_envs(model, state)
    return model, state


def resume(ckpt: Path, Algo, venv, vecnorm, device, allow_pickle, on_model=None):
    """``(model, checkpoint, training state)`` of the newest good checkpoint under ``ckpt`` (the training envs
    replayed to its state: :mod:`agents.resume`), or ``(None, None, None)`` when there is none; a bad one
    (state, checksum, load, replay) falls back to the one before, with a one-line message.  All bad:
    :class:`~ttb_env.io.InputError` naming each.  ``on_model``: :func:`_load_checkpoint`'s."""
    from agents.checkpoints import find_checkpoints, verify

    cps = find_checkpoints(ckpt)
    if not cps:
        print(f"{PROG}: no checkpoint in {ckpt}; starting from scratch", file=sys.stderr)
        return None, None, None
    bad = []
    for i, cp in enumerate(cps):
        try:
            verify(cp, allow_pickle)
            model, state = _load_checkpoint(cp, Algo, venv, vecnorm, device, allow_pickle, on_model)
        except Exception as e:  # noqa: BLE001 - any failure to load makes the checkpoint unusable
            reason = f"{type(e).__name__}: {e}" if not isinstance(e, InputError) else str(e)
            reason = " ".join(reason.split())
            bad.append(f"{cp.path.name}: {reason}")
            nxt = f"falling back to {cps[i + 1].path.name}" if i + 1 < len(cps) else "none left"
            print(f"{PROG}: checkpoint {cp.path} is unusable ({reason}); {nxt}", file=sys.stderr)
            continue
        return model, cp, state
    raise InputError(f"--resume: no usable checkpoint in {str(ckpt)!r} ({'; '.join(bad)}); "
                     f"start again with --overwrite")


def train(a, on_eval=None, final: bool = True) -> Path:
    """Train as the parsed options ``a`` say; returns the output folder.  A user's error raises
    :class:`~ttb_env.io.InputError` (checked before any work where it can be).

    ``on_eval(steps, stats)`` is called after each validation (``stats``: the row of ``eval_log.csv``; it
    may raise to stop the run, e.g. optuna's ``TrialPruned`` in ``tune.py``); ``final=False`` skips the
    comparison on the held-out test seeds (tuning sees training and validation seeds only)."""
    plan = prepare(a)
    from ttb_env.io import FolderLock

    plan.out.mkdir(parents=True, exist_ok=True)
    lock = FolderLock(plan.out, "--out").acquire()
    try:
        if lock.took_over:
            print(f"{PROG}: took over the lock of {plan.out} left by pid {lock.took_over.get('pid')} "
                  f"(started {lock.took_over.get('started')}; not running)", file=sys.stderr)
        if a.resume:
            _same_run(a, plan)
            _check_records(plan.out)
        else:
            _earlier_run(plan.out, a)
        check_heavy(a, plan)
        return _run(a, plan, on_eval, final)
    finally:
        lock.release()


def _run(a, plan, on_eval=None, final=True) -> Path:
    import torch

    from agents.checkpoints import prepare_resume, read_eval_log, save_checkpoint
    from agents.evaluation import VALIDATION_SEEDS, evaluate, summarize
    from agents.normalization import FILE as VECNORM_FILE
    from agents.normalization import save_stats
    from agents.sb3 import action_noise, algo_class, make_callbacks
    from ttb_env.io import atomic_save, atomic_write_text

    torch.set_num_threads(1)
    out, env_kwargs, n_envs, n_timesteps = plan.out, plan.env_kwargs, plan.n_envs, plan.n_timesteps
    ckpt = out / "checkpoint"
    train_kwargs = env_kwargs
    if plan.critic == "privileged":  # the training env shows the critic more; the policy sees env_kwargs' entries
        from agents.privileged import asymmetric_policy, privileged_env_kwargs

        train_kwargs = privileged_env_kwargs(env_kwargs)
    venv, vecnorm = make_env(a.env, n_envs, a.seed, train_kwargs, plan.norm_kwargs, plan.residual,
                             plan.reward_baseline, plan.action)
    Algo = algo_class(a.algo)
    def ride_twin(m):  # agents.twin, --reward-baseline policy: the twin rides the model's deterministic action
        from agents.vecenv import find_wrapper

        find_wrapper(venv, "PassiveTwinVecEnv").set_policy(_policy(m, vecnorm, a, train_kwargs, visible=False))

    if a.resume and plan.reward_baseline == "policy":
        print(f"{PROG}: --reward-baseline policy: the twin's current episodes are replayed with the checkpoint's "
              f"policy (not those that rode them): the resumed run is close to, not bit for bit, the "
              f"uninterrupted one", file=sys.stderr)
    model, cp, resumed = (resume(ckpt, Algo, venv, vecnorm, a.device, a.allow_pickle,
                                 ride_twin if plan.reward_baseline == "policy" else None) if a.resume
                          else (None, None, None))
    if a.resume and cp is None:  # killed before its first checkpoint: its evaluations are done again
        _clear_outputs(out, "the evaluations of the run killed before its first checkpoint removed")
    run = {"algo": a.algo, "env": a.env, "env_kwargs": env_kwargs, "seed": a.seed, "n_envs": n_envs,
           "n_timesteps": n_timesteps, "hyperparams": {k: str(v) for k, v in plan.hp.items()},
           "normalize": plan.norm_kwargs, "preset": a.preset, "reward_baseline": plan.reward_baseline,
           "action": plan.action, "critic": plan.critic}
    if plan.critic == "privileged":  # agents.evaluation.load_policy: the actor's entries of the observation
        run.update(n_visible=_n_obs(a.env, env_kwargs), train_env_kwargs=train_kwargs)
    if plan.residual is not None:  # agents.evaluation.load_policy reads them back
        run.update(residual=plan.residual[0], residual_scale=plan.residual[1])
    atomic_write_text(out / "run.json", json.dumps(run, indent=1))
    best = None
    if cp is not None:
        best = prepare_resume(out, cp)
        done = model.num_timesteps
        print(f"resuming from {cp.path} at {done} steps", file=sys.stderr)
    else:
        kw = dict(plan.hp)
        policy = kw.pop("policy", "MlpPolicy")
        if plan.critic == "privileged":
            policy = asymmetric_policy(a.algo)
            kw["policy_kwargs"] = {**kw.get("policy_kwargs", {}), "n_visible": run["n_visible"]}
        noise_obj = action_noise(plan.noise, venv.action_space.shape[0])
        if noise_obj is not None:
            kw["action_noise"] = noise_obj
        try:
            model = Algo(policy, venv, seed=a.seed, device=a.device, verbose=0, tensorboard_log=str(out / "tb"), **kw)
        except (ValueError, AssertionError) as e:  # SB3 checks the hyperparameters' values here
            raise InputError(f"--hyperparams: {Algo.__name__} refuses them: {e}") from None
        done = 0
    if plan.reward_baseline == "policy":
        ride_twin(model)

    clock = {"t0": time.time(), "offset": _wall_offset(read_eval_log(out / "eval_log.csv"))}

    def eval_fn(m):  # validation episodes (seeds 900..909), not the held-out test seeds
        eps = evaluate(_policy(m, _frozen(vecnorm), a, env_kwargs), a.env, VALIDATION_SEEDS, env_kwargs)
        s = summarize(eps)
        # wall_s: seconds of training (this process's and the resumed runs' before it) at this evaluation
        return {"mean_return": s["return"][0], "a_w": s["a_w"][0], "sperling_wz": s["sperling_wz"][0],
                "wall_s": clock["offset"] + time.time() - clock["t0"]}

    callbacks = make_callbacks(ckpt, a.checkpoint_freq, vecnorm, eval_fn, a.eval_freq, out / "eval_log.csv",
                               best_dir=out / "best", best=best, keep=a.keep_checkpoints, on_eval=on_eval,
                               resumed=resumed)
    if a.eval_freq > 0 and not _have_validation_baselines(out):
        validation_baselines(a, env_kwargs, out)
    remaining = max(0, n_timesteps - done)
    t0 = clock["t0"] = time.time()
    if remaining > 0:
        model.learn(total_timesteps=remaining, callback=callbacks, progress_bar=not a.no_progress,
                    reset_num_timesteps=cp is None, tb_log_name="run")
    train_time = time.time() - t0
    save_checkpoint(model, ckpt, vecnorm, out / "best", a.keep_checkpoints)
    # final model next to its normalisation statistics
    atomic_save(out / "model.zip", model.save)
    if vecnorm is not None:
        save_stats(vecnorm, out / VECNORM_FILE)
    venv.close()
    print(f"trained {a.algo} on {a.env}: {model.num_timesteps} steps in {train_time:.0f} s", file=sys.stderr)
    if final:
        final_comparison(model, vecnorm, a, env_kwargs, out, train_time)
    else:
        plot_learning_curve(out)
    return out


def _wall_offset(log) -> float:
    """The training wall time already spent by the run a resumed run continues: the ``wall_s`` of the last
    kept row of ``eval_log.csv`` (0 for a new run or a log without the column)."""
    header, rows = log
    if "wall_s" not in header or not rows:
        return 0.0
    try:
        return float(rows[-1][header.index("wall_s")])
    except (ValueError, IndexError):
        return 0.0


def _n_obs(env_id, env_kwargs) -> int:
    import gymnasium as gym

    env = gym.make(env_id, **env_kwargs)
    n = int(env.observation_space.shape[0])
    env.close()
    return n


def _policy(model, vecnorm, a, env_kwargs, visible=True):
    """The trained model as a policy of the plain env: with ``--residual``, the base's action plus the
    model's scaled correction (:class:`agents.residual.ResidualPolicy`)."""
    import gymnasium as gym

    from agents.evaluation import NormalizedPolicy

    if visible and a.critic == "privileged":  # on the plain env: the actor's entries (agents.privileged)
        from agents.privileged import VisibleModel, visible_normalization

        n = model.policy.n_visible
        model, vecnorm = VisibleModel(model, n), visible_normalization(vecnorm, n)
    if a.action == "force":
        from agents.force import ForcePolicy

        return ForcePolicy(model, vecnorm, env=gym.make(a.env, **env_kwargs))
    if a.residual is None:
        return NormalizedPolicy(model, vecnorm)

    from agents.residual import ResidualPolicy

    base, scale = _residual_option(a)
    return ResidualPolicy(model, base, scale, vecnorm, env=gym.make(a.env, **env_kwargs))


def _have_validation_baselines(out: Path) -> bool:
    """Whether ``out`` holds a good ``validation_baselines.json`` (a corrupt one is reported: computed again)."""
    from agents.checkpoints import VALIDATION_BASELINES, read_validation_baselines

    path = out / VALIDATION_BASELINES
    if not path.exists():
        return False
    try:
        read_validation_baselines(path)
    except InputError as e:
        print(f"{PROG}: {e}; computed again", file=sys.stderr)
        return False
    return True


def validation_baselines(a, env_kwargs, out: Path) -> None:
    """Passive, softest and skyhook on the validation seeds: the reference lines of the learning curve."""
    import gymnasium as gym

    from agents import baselines
    from agents.evaluation import VALIDATION_SEEDS, evaluate, summarize
    from ttb_env.io import atomic_write_text

    env = gym.make(a.env, **env_kwargs)
    refs = {name: baselines.from_name(name, env) for name in ("passive", "softest", "skyhook")}
    table = {}
    for name, pol in refs.items():
        s = summarize(evaluate(pol, a.env, VALIDATION_SEEDS, env_kwargs))
        table[name] = {"mean_return": s["return"][0], "a_w": s["a_w"][0]}
    atomic_write_text(out / "validation_baselines.json", json.dumps(table, indent=1))


def _frozen(vecnorm):
    """A copy of the VecNormalize statistics for evaluation (no updates, no reward scaling)."""
    if vecnorm is None:
        return None
    import copy

    v = copy.copy(vecnorm)
    v.obs_rms = copy.deepcopy(vecnorm.obs_rms)
    v.training = False
    return v


def final_comparison(model, vecnorm, a, env_kwargs, out: Path, train_time: float) -> None:
    """The final table on the held-out test seeds: the baselines, the best-constant oracle (``--oracle-grid``;
    softest, a point of its grid, is taken from it), the final model (``out/model.zip``, saved) and the best on
    validation; the tasks run in two worker processes (one with fewer than 8 episodes)."""
    import os

    from agents.evaluation import comparison_table, evaluate_task, save_results, stored_ceiling_lines
    from ttb_env.io import read_json
    from ttb_env.seeds import test_seeds

    seeds = list(test_seeds(a.eval_episodes))
    grid = oracle_grid(a.oracle_grid)
    label = a.algo if a.residual is None else f"{a.algo} + {a.residual} residual"
    if a.action == "force":
        label += " (force actions)"
    tasks = {}  # name -> task, longest first (the oracle's grid split over the workers)
    if grid is not None:
        half = (len(seeds) + 1) // 2
        tasks.update({("oracle", 0): ("oracle", grid, seeds[:half]), ("oracle", 1): ("oracle", grid, seeds[half:])})
    softest_on_grid = grid is not None and (-1.0, -1.0) in grid.points
    names = [n for n in FINAL_BASELINES if not (n == "softest" and softest_on_grid)]
    if a.residual is not None and a.residual not in names + ["softest"]:
        names.append(a.residual)
    tasks.update({n: ("policy", n, seeds) for n in names})
    tasks[f"{label} (trained)"] = ("policy", str(out / "model.zip"), seeds)
    best = out / "best" / "best.json"
    if best.exists():  # the model with the best validation return during training (its own record)
        step = read_json(best, "best.json")["timesteps"]
        tasks[f"{label} (best on validation, {step} steps)"] = ("policy", str(out / "best" / "model.zip"), seeds)
    if len(seeds) < 8 or (os.cpu_count() or 1) < 2:
        done = [evaluate_task(t, a.env, env_kwargs, a.device) for t in tasks.values()]
    else:
        from joblib import Parallel, delayed

        done = Parallel(n_jobs=2, backend="loky")(delayed(evaluate_task)(t, a.env, env_kwargs, a.device)
                                                  for t in tasks.values())
    got = dict(zip(tasks, done))
    results = {"passive": got["passive"]}
    oracle = None
    if grid is not None:
        parts = [got[("oracle", 0)], got[("oracle", 1)]]
        oracle = parts[0][0] + parts[1][0]
        if softest_on_grid:  # the grid's (-1, -1) episodes: softest itself
            results["softest (constant)"] = [{k: v for k, v in r.items() if k not in ("u_k", "u_c")}
                                             for part in parts for r in part[1][(-1.0, -1.0)]]
    if "softest" in got:
        results["softest (constant)"] = got.pop("softest")
    results.update({n: got[n] for n in FINAL_BASELINES if n not in ("passive", "softest")})
    if oracle is not None:  # chosen per episode after it: no causal constant setting beats it
        results["best constant (oracle, u_k = -1 x 7 u_c)" if a.oracle_grid == "soft"
                else f"best constant (oracle, {grid.label} grid)"] = oracle
    # the residual's base (when not a row already), the final and the best-on-validation model
    results.update({k: v for k, v in got.items() if isinstance(k, str) and k not in results})
    table = comparison_table(results, "passive")
    from agents.ceiling import STORED, stored_ceiling

    if STORED.exists():  # the planner costs ~10^2 env steps a step: its stored benchmark result, labelled so
        trained = [k for k in results if k.startswith(label)]
        table = "\n".join([table, *stored_ceiling_lines(table, results, trained, stored_ceiling())])
    header = (f"{a.algo} on {a.env}, {model.num_timesteps} training steps ({train_time / 60:.1f} min), "
              f"{len(seeds)} held-out episodes (seeds {seeds[0]}..{seeds[-1]}); mean ± std, "
              f"improvements are paired means on the same episodes")
    save_results(results, out, header + "\n\n" + table)
    print(header)
    print(table)
    plot_learning_curve(out)


def plot_learning_curve(out: Path) -> None:
    """``learning_curve.png`` from ``eval_log.csv`` and ``validation_baselines.json`` (both checked: a bad file
    raises :class:`~ttb_env.io.InputError`, whose line names it)."""
    from agents.checkpoints import VALIDATION_BASELINES, eval_log_columns, read_validation_baselines
    from ttb_env.io import read_json

    log = out / "eval_log.csv"
    if not log.exists():
        return
    data = eval_log_columns(log)
    if not data:
        return
    refs = out / VALIDATION_BASELINES
    refs = read_validation_baselines(refs) if refs.exists() else None
    run = out / "run.json"
    algo = str(read_json(run, "run.json").get("algo", "agent")).upper() if run.exists() else "AGENT"
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(9, 3.2), constrained_layout=True)
    ax[0].plot(data["timesteps"], data["mean_return"], "o-")
    ax[0].set_xlabel("environment steps")
    ax[0].set_ylabel("mean return (validation seeds)")
    ax[1].plot(data["timesteps"], data.get("a_w", np.full(len(data["timesteps"]), np.nan)), "o-", color="tab:red",
               label=f"{algo} (validation seeds)")
    if refs is not None:
        styles = {"passive": ("0.4", "--"), "softest": ("tab:green", ":"), "skyhook": ("tab:purple", "-.")}
        for name, r in refs.items():
            c, ls = styles.get(name, ("k", "--"))
            ax[0].axhline(r["mean_return"], color=c, ls=ls, lw=1, label=name)
            ax[1].axhline(r["a_w"], color=c, ls=ls, lw=1, label=name)
        ax[1].legend(fontsize=8)
    ax[1].set_xlabel("environment steps")
    ax[1].set_ylabel("a_w [m/s²] (worst car)")
    for a in ax:
        a.ticklabel_format(axis="x", style="sci", scilimits=(3, 3))
        a.grid(alpha=0.3)
    from ttb_env.io import atomic_save

    atomic_save(out / "learning_curve.png", lambda tmp: fig.savefig(tmp, dpi=110))


def main(argv=None) -> int:
    """``train.py``: 0 on success; a user's error is one line on stderr and exit status 2."""
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] == "evaluate":
        import evaluate as ev

        return ev.main(argv[1:])
    a = build_parser().parse_args(argv)
    try:
        prepare(a)  # the options alone, before any import of torch or any file is touched
    except ValueError as e:
        return _error(e)
    try:
        train(a)
    except InputError as e:
        return _error(e)
    return 0


def _error(e: Exception) -> int:
    print(f"{PROG}: error: {e}", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
