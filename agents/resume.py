"""The training state that SB3's ``model.zip`` does not hold, so that a resumed run is the uninterrupted one.

A checkpoint (:func:`agents.checkpoints.save_checkpoint`) is taken between two rollouts: at the start
of a rollout, after the previous one's training (``on_rollout_start``), where the algorithm's own state
is all in ``model.zip`` (weights, optimizers, ``_last_obs``, counters) and the replay buffer.  What is
missing there, and is written to ``train_state.npz`` (plain arrays and one JSON text; no pickle):

* the global random generators: torch's (CPU), numpy's legacy ``np.random`` (PPO's minibatches, the
  replay buffer's samples, the action noise), Python's ``random``; the action space's generator
  (the random actions before ``learning_starts``); SB3's ``load`` seeds them all again with the run's
  seed, which would repeat the random numbers of the run's start;
* the gSDE exploration matrices of the policy (``use_sde``: drawn at the rollout's start);
* the training envs: every sub-env's current episode as its replay
  (:meth:`agents.vecenv.SB3VecEnvAdapter.episodes`), the running discounted returns of
  ``VecNormalize`` (reward normalisation) and the baseline estimator of a residual policy.

:func:`restore_envs` (right after the load, before ``learn``) replays the envs and puts the wrappers'
state back; :func:`restore_random` (at the resumed run's first ``on_rollout_start``, after anything
``learn``'s set-up drew) puts the generators and exploration matrices back.  On the CPU with torch's
deterministic kernels the resumed run is then the uninterrupted one bit for bit (tests/agents/test_resume.py).
"""

from __future__ import annotations

import json
import random

import numpy as np

from ttb_env.io import InputError, atomic_save, read_npz

FILE = "train_state.npz"
FORMAT, VERSION = "ttb_env.train_state", 1

__all__ = ["FILE", "capture", "load", "restore_envs", "restore_random", "save"]


def _chain(model):
    """``(vecnorm, residual, adapter)`` of the model's training env (None where absent)."""
    from stable_baselines3.common.vec_env import VecNormalize

    from .vecenv import SB3VecEnvAdapter

    vecnorm = residual = adapter = None
    env = model.get_env()
    while env is not None:
        if isinstance(env, VecNormalize):
            vecnorm = env
        elif isinstance(env, SB3VecEnvAdapter):
            adapter = env
            break
        elif type(env).__name__ == "ResidualVecEnv":
            residual = env
        env = getattr(env, "venv", None)
    return vecnorm, residual, adapter


def _twin(model):
    """The model's :class:`agents.twin.PassiveTwinVecEnv` (``--reward-baseline``), or None."""
    from .vecenv import find_wrapper

    return find_wrapper(model.get_env(), "PassiveTwinVecEnv")


def _sde_dists(model):
    """``{name: distribution}`` of the model's gSDE distributions (empty without ``use_sde``)."""
    out = {}
    for name in ("policy", "actor"):
        dist = getattr(getattr(model, name, None), "action_dist", None)
        if getattr(dist, "exploration_mat", None) is not None:
            out[name] = dist
    return out


def capture(model) -> dict:
    """The state of the list in the module docstring as ``{name: array}`` (``meta``: a JSON text)."""
    import torch

    vecnorm, residual, adapter = _chain(model)
    if adapter is None:
        raise ValueError("the training env is not an SB3VecEnvAdapter: its episodes cannot be replayed")
    arrays = {"torch_rng": torch.get_rng_state().numpy().copy()}
    name, keys, pos, has_gauss, gauss = np.random.get_state()
    arrays["np_keys"] = np.asarray(keys, np.uint32)
    version, py_state, py_gauss = random.getstate()
    arrays["py_state"] = np.asarray(py_state, np.uint64)
    episodes = adapter.episodes()
    n_act = adapter.venv.single_action_space.shape[0]
    arrays["env_actions"] = np.concatenate(episodes["actions"]) if episodes["actions"] else np.zeros((0, n_act))
    arrays["env_obs"] = episodes["obs"]
    meta = {"format": FORMAT, "version": VERSION, "np": [name, int(pos), int(has_gauss), float(gauss)],
            "py": [int(version), py_gauss], "env_rng": episodes["rng"], "env_seeds": episodes["seeds"],
            "env_steps": [len(a) for a in episodes["actions"]],
            "action_space": (None if model.action_space._np_random is None
                             else model.action_space.np_random.bit_generator.state)}
    if vecnorm is not None:
        arrays["vecnorm_returns"] = np.asarray(vecnorm.returns, np.float64)
    if residual is not None:
        meta["residual"] = residual._state is not None
        if residual._state is not None:
            arrays["residual_state"] = np.asarray(residual._state, np.float64)
        arrays["residual_base_action"] = np.asarray(residual._base_action, np.float32)
    twin = _twin(model)
    if twin is not None:  # the twins replay with zeros (restore_envs); the fitted coefficient's moments
        arrays["twin_moments"] = twin._moments.copy()
        arrays["twin_beta"] = np.float64(twin.beta)
    for key, dist in _sde_dists(model).items():
        arrays[f"sde_{key}_mat"] = dist.exploration_mat.detach().cpu().numpy()
        arrays[f"sde_{key}_mats"] = dist.exploration_matrices.detach().cpu().numpy()
    arrays["meta"] = np.array(json.dumps(meta))
    return arrays


def save(model, path) -> None:
    """:func:`capture` into ``path`` (``.npz``, atomically)."""
    arrays = capture(model)

    def write(tmp):
        with open(tmp, "wb") as fh:
            np.savez(fh, **arrays)

    atomic_save(path, write)


def load(path) -> dict:
    """The state saved by :func:`save` (``meta`` decoded); a corrupt or foreign file raises
    :class:`~ttb_env.io.InputError`."""
    d = read_npz(path, "training state")
    try:
        meta = json.loads(str(d["meta"]))
        ok = meta.get("format") == FORMAT and meta.get("version") == VERSION
    except (KeyError, ValueError, AttributeError):
        ok = False
    if not ok:
        raise InputError(f"training state {str(path)!r} is not a {FORMAT} file of version {VERSION}")
    d["meta"] = meta
    return d


def restore_envs(model, state: dict) -> None:
    """Replay the training envs to the checkpoint's state and restore ``VecNormalize``'s returns and a
    residual's estimator; raises :class:`~ttb_env.io.InputError` when the replay does not reach it."""
    from .vecenv import find_wrapper

    vecnorm, residual, adapter = _chain(model)
    meta = state["meta"]
    steps = np.cumsum([0] + list(meta["env_steps"]))
    actions = [state["env_actions"][a:b] for a, b in zip(steps[:-1], steps[1:])]
    try:
        obs = adapter.replay({"rng": meta["env_rng"], "seeds": meta["env_seeds"], "actions": actions,
                              "obs": state["env_obs"]})
    except ValueError as e:
        raise InputError(f"training state: {e}") from None
    twin = _twin(model)
    if twin is not None:  # agents.twin: the twin to the same steps (zero commands), the fitted moments back
        twin.sync([len(x) for x in actions])
        twin._moments[:] = state["twin_moments"]
        twin.beta = float(state["twin_beta"])
    if vecnorm is not None:
        vecnorm.returns = state["vecnorm_returns"].copy()
        vecnorm.old_obs = obs.copy()
    force = find_wrapper(model.get_env(), "ForceVecEnv")
    if force is not None:  # agents.force maps the next actions on the replayed observations
        force._obs = obs.copy()
    if residual is not None:
        residual._state = state["residual_state"].copy() if meta.get("residual") else None
        residual._base_action = state["residual_base_action"].copy()


def restore_random(model, state: dict) -> None:
    """Put the global generators, the action space's and the gSDE exploration matrices back."""
    import torch

    meta = state["meta"]
    torch.set_rng_state(torch.from_numpy(state["torch_rng"].copy()))
    name, pos, has_gauss, gauss = meta["np"]
    np.random.set_state((name, state["np_keys"], pos, has_gauss, gauss))
    random.setstate((meta["py"][0], tuple(int(x) for x in state["py_state"]), meta["py"][1]))
    if meta["action_space"] is not None:
        model.action_space.np_random.bit_generator.state = meta["action_space"]
    for key, dist in _sde_dists(model).items():
        if f"sde_{key}_mat" in state:
            dev = dist.exploration_mat.device
            dist.exploration_mat = torch.from_numpy(state[f"sde_{key}_mat"].copy()).to(dev)
            dist.exploration_matrices = torch.from_numpy(state[f"sde_{key}_mats"].copy()).to(dev)
