"""stable-baselines3 glue: hyperparameters (rl-zoo3 YAML), model factory, callbacks.

Checkpoints and the run folder they keep whole: :mod:`agents.checkpoints`.  ``policy_kwargs`` and
``normalize`` are read by :func:`agents.literals.read_expression` (literals, ``dict(...)`` and
torch's activation and optimizer names; no ``eval``).
"""

from __future__ import annotations

import inspect
from pathlib import Path

import numpy as np
import yaml

from ttb_env.envs.observation import FINAL_METRIC_KEYS, METRIC_KEYS
from ttb_env.io import InputError

from . import checkpoints
from .literals import read_expression

HYPERPARAMS_DIR = Path(__file__).parent / "hyperparams"
#: the algorithms (rl-zoo3's names): ``ppo_lstm`` is sb3-contrib's RecurrentPPO, a policy with memory
ALGOS = ("ppo", "sac", "td3", "tqc", "ppo_lstm")


def algo_class(algo: str):
    """The SB3 (or sb3-contrib) class of ``algo``."""
    algo = algo.lower()
    if algo == "tqc":
        from sb3_contrib import TQC

        return TQC
    if algo == "ppo_lstm":
        from sb3_contrib import RecurrentPPO

        return RecurrentPPO
    import stable_baselines3 as sb3

    if algo not in ALGOS:
        raise InputError(f"algo = {algo!r} is invalid: valid values are {list(ALGOS)}")
    return {"ppo": sb3.PPO, "sac": sb3.SAC, "td3": sb3.TD3}[algo]


#: the suffix of a YAML key whose entry is for a residual policy (``train.py --residual``): ``<env id>:residual``.
#: The env id's own key is the entry for training from scratch (and rl-zoo3's, which reads only that key).
RESIDUAL_KEY = ":residual"
#: the suffix of the entries for a run from scratch on the reward relative to a passive twin (``--reward-baseline``)
TWIN_KEY = ":twin"
#: suffix of the entry that a run with force actions (``train.py --action force``, :mod:`agents.force`) reads
FORCE_KEY = ":force"


def load_hyperparams(algo: str, env_id: str, residual: bool = False, twin: bool = False, force: bool = False) -> dict:
    """Hyperparameters of ``algo`` for ``env_id`` from ``agents/hyperparams/<algo>.yml`` (rl-zoo3 format): the
    entry ``env_id`` (from scratch), or with ``residual`` the entry ``env_id + RESIDUAL_KEY`` where the file has
    one (else ``env_id``'s); from scratch with ``twin`` (a reward relative to a passive twin) the entry
    ``env_id + TWIN_KEY`` where the file has one; from scratch with ``force`` actions the entry ``env_id + FORCE_KEY``
    before that, where the file has one."""
    path = HYPERPARAMS_DIR / f"{algo.lower()}.yml"
    if not path.exists():
        raise InputError(f"algo = {algo!r} is invalid: no {path.name} (valid: {list(ALGOS)})")
    table = yaml.safe_load(path.read_text())
    if residual and env_id + RESIDUAL_KEY in table:
        return dict(table[env_id + RESIDUAL_KEY])
    if force and not residual and env_id + FORCE_KEY in table:
        return dict(table[env_id + FORCE_KEY])
    if twin and not residual and env_id + TWIN_KEY in table:
        return dict(table[env_id + TWIN_KEY])
    if env_id not in table:
        ids = sorted(k for k in table if ":" not in k)
        raise InputError(f"env = {env_id!r} has no {algo} hyperparameters; valid ids: {ids}")
    return dict(table[env_id])


def _count(hp: dict, key: str, default, low: int = 1) -> int:
    """An integer hyperparameter >= ``low`` (``n_envs``, ``n_timesteps``; ``2e5`` accepted as 200000)."""
    v = hp.pop(key, default)
    try:
        f = float(v) if not isinstance(v, bool) else float("nan")
    except (TypeError, ValueError):
        f = float("nan")
    if not (np.isfinite(f) and f == int(f) and f >= low):
        raise InputError(f"{key} = {v!r} is invalid: valid range is an integer >= {low}")
    return int(f)


def split_hyperparams(hp: dict):
    """rl-zoo3 keys -> (algorithm kwargs, n_envs, n_timesteps, normalize kwargs or None, (noise type, std)).

    ``policy_kwargs`` and ``normalize`` given as text are read by
    :func:`~agents.literals.read_expression` (no ``eval``); ``normalize`` must give a dict or a bool."""
    hp = dict(hp)
    n_envs = _count(hp, "n_envs", 1)
    n_timesteps = _count(hp, "n_timesteps", 1e5)
    norm = read_expression(hp.pop("normalize", False), "normalize")
    if norm is True:
        norm = {}
    elif norm is False or norm is None:
        norm = None
    elif not isinstance(norm, dict):
        raise InputError(f"normalize = {norm!r} is invalid: valid is true, false or dict(...) of VecNormalize keywords")
    if "policy_kwargs" in hp:
        hp["policy_kwargs"] = read_expression(hp["policy_kwargs"], "policy_kwargs")
        if not isinstance(hp["policy_kwargs"], dict):
            raise InputError(f"policy_kwargs = {hp['policy_kwargs']!r} is invalid: valid is dict(...)")
    for key in ("learning_rate", "clip_range"):
        if isinstance(hp.get(key), str):
            hp[key] = linear_schedule(hp[key], key)
    check_values(hp)
    noise_type, noise_std = hp.pop("noise_type", None), hp.pop("noise_std", None)
    return hp, n_envs, n_timesteps, norm, (noise_type, noise_std)


#: ranges of the numeric hyperparameters that SB3 would take and then fail on (or silently misuse):
#: ``key: (kind, low, high, low_open)``; ``kind`` ``int`` or ``float``
VALUE_RANGES = {
    "n_steps": ("int", 2, None, False), "batch_size": ("int", 1, None, False), "n_epochs": ("int", 1, None, False),
    "buffer_size": ("int", 1, None, False), "learning_starts": ("int", 0, None, False),
    "gradient_steps": ("int", -1, None, False), "sde_sample_freq": ("int", -1, None, False),
    "gamma": ("float", 0.0, 1.0, False), "gae_lambda": ("float", 0.0, 1.0, False), "tau": ("float", 0.0, 1.0, True),
    "learning_rate": ("float", 0.0, None, True), "clip_range": ("float", 0.0, None, True),
    "max_grad_norm": ("float", 0.0, None, True), "vf_coef": ("float", 0.0, None, False),
}


def check_values(hp: dict) -> None:
    """Refuse a numeric hyperparameter outside :data:`VALUE_RANGES` (or of the wrong kind), naming it;
    schedules (``lin_...``) and values SB3 reads as words (``ent_coef: auto``) are left to SB3."""
    for key, (kind, low, high, open_low) in VALUE_RANGES.items():
        if key not in hp or callable(hp[key]):
            continue
        v = hp[key]
        if kind == "int":
            ok = isinstance(v, (int, np.integer)) and not isinstance(v, bool) and v >= low
            valid = f"an integer >= {low}"
        else:
            ok = isinstance(v, (int, float, np.number)) and not isinstance(v, bool) and np.isfinite(v) \
                and (v > low if open_low else v >= low) and (high is None or v <= high)
            valid = f"{'(' if open_low else '['}{low:g}, {'inf)' if high is None else f'{high:g}]'}"
        if not ok:
            raise InputError(f"{key} = {v!r} is invalid: valid range is {valid}")
    if "train_freq" in hp:
        v = hp["train_freq"]
        n = v[0] if isinstance(v, (list, tuple)) and len(v) == 2 and v[1] in ("step", "episode") else v
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise InputError(f"train_freq = {v!r} is invalid: valid is an integer >= 1 or [n, 'step' | 'episode']")


class LinearSchedule:
    """rl-zoo3's ``lin_<value>``: ``value * progress_remaining`` (1 at the start, 0 at the end).
    A class, not a closure, so that a saved model can be loaded again (picklable)."""

    def __init__(self, initial: float):
        self.initial = float(initial)

    def __call__(self, progress_remaining: float) -> float:
        return progress_remaining * self.initial

    def __repr__(self):
        return f"lin_{self.initial:g}"


def linear_schedule(text: str, key: str = "learning_rate") -> LinearSchedule:
    """Parse ``"lin_3e-4"`` into a :class:`LinearSchedule`; anything else is an error naming ``key``."""
    if not text.startswith("lin_"):
        raise InputError(f"{key} = {text!r} is invalid: give a number or 'lin_<number>' (rl-zoo3 linear schedule)")
    try:
        value = float(text[4:])
    except ValueError:
        raise InputError(f"{key} = {text!r} is invalid: 'lin_' must be followed by a number") from None
    if not (np.isfinite(value) and value > 0):
        raise InputError(f"{key} = {text!r} is invalid: the initial value must be in (0, inf)")
    return LinearSchedule(value)


def action_noise(noise, n_actions: int):
    noise_type, std = noise
    if noise_type is None:
        return None
    from stable_baselines3.common.noise import NormalActionNoise

    if noise_type != "normal":
        raise InputError(f"noise_type = {noise_type!r} is invalid: only 'normal' is supported")
    return NormalActionNoise(np.zeros(n_actions), float(std) * np.ones(n_actions))


def check_algo_kwargs(Algo, kw: dict) -> None:
    """Refuse, before any work, a hyperparameter that ``Algo`` does not take (naming it and the valid ones)."""
    params = inspect.signature(Algo.__init__).parameters
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()):
        return
    valid = sorted(k for k in params if k not in ("self", "env", "policy"))
    for k in kw:
        if k not in params or k in ("self", "env"):
            raise InputError(f"--hyperparams {k} is invalid for {Algo.__name__}: valid keys are {valid} "
                             f"(and n_envs, n_timesteps, normalize, noise_type, noise_std)")


def check_normalize_kwargs(norm) -> None:
    """Refuse a ``normalize`` dict with keys that VecNormalize does not take."""
    if not norm:
        return
    from stable_baselines3.common.vec_env import VecNormalize

    params = set(inspect.signature(VecNormalize.__init__).parameters) - {"self", "venv"}
    bad = sorted(set(norm) - params)
    if bad:
        raise InputError(f"normalize = {norm!r} is invalid: unknown key(s) {bad}; valid keys are {sorted(params)}")


# --------------------------------------------------------------------------- callbacks

#: end-of-episode ``info`` metrics logged to TensorBoard under ``comfort/`` (the env's running and final
#: metrics, :mod:`ttb_env.envs.observation`)
COMFORT_KEYS = METRIC_KEYS + FINAL_METRIC_KEYS


class EverySteps:
    """An absolute schedule: fires once each time ``num_timesteps`` reaches a multiple of ``freq``
    environment steps (at the first step at or past ``k freq``, k = 1, 2, ...).  ``start`` (the step
    a run starts or resumes at) counts as done, so that a resumed run keeps the same schedule."""

    def __init__(self, freq: int, start: int = 0):
        self.freq, self.k = int(freq), int(start) // int(freq)

    def due(self, num_timesteps: int) -> bool:
        k = int(num_timesteps) // self.freq
        if k > self.k:
            self.k = k
            return True
        return False


def make_callbacks(ckpt_dir, ckpt_freq, vecnorm, eval_fn=None, eval_freq=0, log_path=None, best_dir=None,
                   best=None, keep=checkpoints.KEEP_CHECKPOINTS, on_eval=None, resumed=None):
    """Comfort-logging, validation and checkpoint callbacks, on absolute schedules (every ``eval_freq``
    and ``ckpt_freq`` environment steps counted from 0, whatever step the run starts at).

    A validation runs at the first step at or past each multiple of ``eval_freq``; a checkpoint at the
    first rollout start at or past each multiple of ``ckpt_freq`` (between two rollouts, after the
    previous one's training: the state a resumed run continues from exactly, :mod:`agents.resume`), so
    that the checkpoint holds every validation up to its step.  With ``best_dir``, the model (and
    VecNormalize statistics) with the highest validation ``mean_return`` so far is kept there
    (atomically; ``best.json`` names its step and scores); ``best``: the best record so far (a resumed
    run's, from :func:`agents.checkpoints.prepare_resume`).  ``eval_fn(model) -> {name: value}``; each
    evaluation is a row of ``log_path`` (``eval_log.csv``), then ``on_eval(steps, stats)`` is called (it
    may raise to stop the run: the row is written first); checkpoints
    (:func:`agents.checkpoints.save_checkpoint`) keep the newest ``keep``.  ``resumed``: the training
    state of the checkpoint a resumed run loaded (:func:`agents.resume.load`), whose random generators
    are put back at the first rollout start."""
    from stable_baselines3.common.callbacks import BaseCallback, CallbackList

    from . import resume

    class ComfortLogger(BaseCallback):
        """Logs the env's end-of-episode comfort metrics (``info``) to TensorBoard under ``comfort/``."""

        def _on_step(self) -> bool:
            for done, info in zip(self.locals.get("dones", []), self.locals.get("infos", [])):
                if done:
                    for k in COMFORT_KEYS:
                        if k in info:
                            self.logger.record_mean(f"comfort/{k}", float(info[k]))
            return True

    class Every(BaseCallback):
        """Calls ``action(callback, num_timesteps)`` on the absolute schedule :class:`EverySteps` of ``freq``,
        checked after every step, or at every rollout start with ``at_rollout_start``."""

        def __init__(self, freq, action, at_rollout_start=False):
            super().__init__()
            self.freq, self.action, self.schedule, self.at_rollout_start = freq, action, None, at_rollout_start

        def _on_training_start(self) -> None:
            self.schedule = EverySteps(self.freq, self.num_timesteps)

        def _check(self):
            if self.schedule.due(self.num_timesteps):
                self.action(self, self.num_timesteps)

        def _on_step(self) -> bool:
            if not self.at_rollout_start:
                self._check()
            return True

        def _on_rollout_start(self) -> None:
            if self.at_rollout_start:
                self._check()

    class RestoreRandom(BaseCallback):
        """At the resumed run's first rollout start: the checkpoint's random generators back."""

        def __init__(self, state):
            super().__init__()
            self.state = state

        def _on_step(self) -> bool:
            return True

        def _on_rollout_start(self) -> None:
            if self.state is not None:
                resume.restore_random(self.model, self.state)
                self.state = None

    def checkpoint(cb, _):
        """Model, replay buffer, VecNormalize statistics, the validation best (atomic, verified on resume)."""
        checkpoints.save_checkpoint(cb.model, ckpt_dir, vecnorm, best_dir, keep)

    best = dict(best) if best else {"mean_return": -np.inf}

    def held_out_eval(cb, steps):
        """Evaluate on the validation seeds; log ``eval/*``, append to ``eval_log.csv``, keep the best."""
        stats = eval_fn(cb.model)
        for k, v in stats.items():
            cb.logger.record(f"eval/{k}", v)
        if best_dir is not None and stats["mean_return"] > best["mean_return"]:
            best.clear()
            best.update({"timesteps": int(steps), **{k: float(v) for k, v in stats.items()}})
            checkpoints.save_best(best_dir, cb.model, vecnorm, best)
        if log_path is not None:
            checkpoints.append_eval_row(log_path, steps, stats)
        if on_eval is not None:
            on_eval(int(steps), stats)

    cbs = [ComfortLogger()]
    if resumed is not None:
        cbs.append(RestoreRandom(resumed))
    if eval_fn is not None and eval_freq > 0:
        cbs.append(Every(eval_freq, held_out_eval))
    cbs.append(Every(ckpt_freq, checkpoint, at_rollout_start=True))
    return CallbackList(cbs)
