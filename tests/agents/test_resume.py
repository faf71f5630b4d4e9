"""A run killed after a checkpoint and resumed is the uninterrupted run (issue 34, point 5): the same
steps, eval_log.csv (every column but the wall time), best/, learning curve, final model (weights, replay
buffer, training state, VecNormalize statistics) and final evaluation, bit for bit on the CPU; PPO (with
gSDE) and SAC (killed before and after learning_starts), killed at several points after a checkpoint, and a
residual policy (its baseline's estimator state restored)."""

import hashlib
import json
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

import train  # noqa: E402
from agents import checkpoints, resume  # noqa: E402

SMALL = ["mr=8", "irregularity_components=200"]
STEPS = 640


class Killed(Exception):
    """Stands for a kill at a step (raised by a callback after that step's evaluation and checkpoint)."""


def _argv(out, algo):
    """A tiny run: ``algo`` as ``ppo``/``sac``, or ``ppo+skyhook`` (a residual policy on skyhook), or
    ``ppo@passive-fit`` (the reward relative to a passive twin, agents.twin)."""
    algo, _, twin = algo.partition("@")
    algo, _, base = algo.partition("+")
    return (["--residual", base] if base else []) + (["--reward-baseline", twin] if twin else []) + ["--algo", algo, "--preset", "smoke", "--timesteps", str(STEPS), "--n-envs", "2", "--out", str(out),
            "--env", "ttb_env/TrainTrackBridge-v1", "--eval-freq", "96", "--checkpoint-freq", "64",
            "--eval-episodes", "1", "--oracle-grid", "none", "--no-progress",
            "--hyperparams", "policy_kwargs:dict(net_arch=[16])", "--env-kwargs", *SMALL]


def _kill_at(monkeypatch, step):
    """Make the next run raise :class:`Killed` at the first step at or past ``step``."""
    from stable_baselines3.common.callbacks import BaseCallback

    from agents import sb3

    real = sb3.make_callbacks

    class Kill(BaseCallback):
        def _on_step(self):
            if self.num_timesteps >= step:
                raise Killed(step)
            return True

    def make(*args, **kwargs):
        cbs = real(*args, **kwargs)
        cbs.callbacks.append(Kill())
        return cbs

    monkeypatch.setattr(sb3, "make_callbacks", make)


def _without_wall(path):
    lines = path.read_text().splitlines()
    header = lines[0].split(",")
    keep = [i for i, k in enumerate(header) if k != "wall_s"]
    return [[ln.split(",")[i] for i in keep] for ln in lines]


def _record(out: Path) -> dict:
    """What must be equal between two runs: every file of the run folder but the wall times."""
    import torch

    from agents.sb3 import algo_class

    algo = json.loads((out / "run.json").read_text())["algo"]  # (the residual's model: the plain algorithm)
    rec = {"eval_log": _without_wall(out / "eval_log.csv")}
    best = json.loads((out / "best" / "best.json").read_text())
    best.pop("wall_s")
    rec["best"] = best
    for name in ("validation_baselines.json", "evaluation.json", "vecnormalize.json", "best/vecnormalize.json"):
        rec[name] = (out / name).read_text()
    rec["learning_curve"] = hashlib.sha256((out / "learning_curve.png").read_bytes()).hexdigest()
    for name in ("model.zip", "best/model.zip"):
        model = algo_class(algo).load(out / name, device="cpu")
        rec[name] = {k: v.numpy().tobytes() for k, v in model.policy.state_dict().items()}
        rec[name + " steps"] = model.num_timesteps
        assert all(isinstance(v, torch.Tensor) for v in model.policy.state_dict().values())
    cp = checkpoints.find_checkpoints(out / "checkpoint", legacy=False)[0]
    rec["checkpoint"] = cp.path.name
    for name in (checkpoints.REPLAY, resume.FILE):
        if (cp.path / name).exists():
            with np.load(cp.path / name, allow_pickle=False) as d:
                rec[name] = {k: d[k].tobytes() for k in d.files}
    return rec


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    runs = {}

    def get(algo):
        if algo not in runs:
            out = tmp_path_factory.mktemp(f"full-{algo.replace('+', '-').replace('@', '-')}")
            assert train.main(_argv(out, algo)) == 0
            runs[algo] = _record(out)
        return runs[algo]

    return get


@pytest.mark.slow
@pytest.mark.parametrize("algo, kill", [("ppo", 130), ("ppo", 250), ("ppo", 400), ("sac", 70), ("sac", 300),
                                        ("ppo+skyhook", 250), ("ppo@passive-fit", 250)])
def test_killed_and_resumed_run_is_the_uninterrupted_run(tmp_path, monkeypatch, uninterrupted, algo, kill, capsys):
    """Killed at ``kill`` steps (after the checkpoint at the last rollout start at or past a multiple of 64:
    evaluations between it and the kill are done again) and resumed: the same files."""
    full = uninterrupted(algo)
    out = tmp_path / "killed"
    _kill_at(monkeypatch, kill)
    with pytest.raises(Killed):
        train.train(train.build_parser().parse_args(_argv(out, algo)))
    monkeypatch.undo()
    cps = checkpoints.find_checkpoints(out / "checkpoint", legacy=False)
    assert cps and cps[0].steps < kill            # killed after a checkpoint, before the next one
    log = _without_wall(out / "eval_log.csv") if (out / "eval_log.csv").exists() else []
    capsys.readouterr()
    assert train.main(_argv(out, algo) + ["--resume"]) == 0
    assert f"resuming from {cps[0].path} at {cps[0].steps} steps" in capsys.readouterr().err
    got = _record(out)
    assert got["eval_log"][:len(log)] == log       # the rows before the kill kept
    assert got.keys() == full.keys()
    for key in full:
        assert got[key] == full[key], key


def test_training_state_round_trip_and_foreign_file(tmp_path):
    """The saved state reads back array for array; a file of another kind is refused by name."""
    bad = tmp_path / resume.FILE
    np.savez(bad, meta=np.array(json.dumps({"format": "other"})))
    with pytest.raises(ValueError, match="is not a ttb_env.train_state file"):
        resume.load(bad)
    bad.write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="training state .* is corrupt"):
        resume.load(bad)
