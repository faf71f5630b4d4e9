"""Runs that stay whole (issue 20, point 2): absolute schedules, checkpoints kept and verified, resume
after SIGKILL with its validation, fallback from a truncated checkpoint, one run per ``--out``."""

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

import train  # noqa: E402
from agents import checkpoints  # noqa: E402
from agents.sb3 import EverySteps  # noqa: E402
from ttb_env.io import FolderLock, FolderLockedError  # noqa: E402

SMALL = ["mr=8", "irregularity_components=200"]
ENV = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
#: what a finished run with validation leaves in --out (same for a run resumed after a kill)
RUN_FILES = {".lock", "run.json", "checkpoint", "tb", "eval_log.csv", "best", "validation_baselines.json", "model.zip",
             "vecnormalize.json", "evaluation.md", "evaluation.json", "evaluation.csv", "learning_curve.png"}


def _ppo(out, steps, *extra):
    return ["--algo", "ppo", "--preset", "smoke", "--timesteps", str(steps), "--n-envs", "1", "--out", str(out),
            "--eval-episodes", "1", "--no-progress", *extra, "--env-kwargs", *SMALL]


def _no_temporaries(folder: Path):
    left = [p for p in folder.rglob("*") if ".tmp" in p.name or p.name.endswith(".partial.zip")]
    assert not left, left


# --------------------------------------------------------------------------- schedules and the run folder


def test_schedules_are_absolute_steps():
    """Fires at the first step at or past each multiple of freq (n_envs = 3 steps at a time); a
    schedule started at a resumed step fires at the same steps as the uninterrupted one."""
    def fired(sched, steps):
        return [s for s in steps if sched.due(s)]

    steps = range(3, 1000, 3)
    full = fired(EverySteps(100), steps)
    assert full == [102, 201, 300, 402, 501, 600, 702, 801, 900]
    assert fired(EverySteps(100, start=402), [s for s in steps if s > 402]) == full[4:]


def test_prepare_resume_drops_later_evaluations_and_restores_the_best(tmp_path):
    out = tmp_path
    (out / "eval_log.csv").write_text("timesteps,mean_return\n100,-5\n200,-3\n300,-1\n")
    cp_dir = out / "checkpoint" / "step-000000200"
    (cp_dir / "best").mkdir(parents=True)
    (cp_dir / "best" / "model.zip").write_bytes(b"model at 200")
    (cp_dir / "best" / "best.json").write_text(json.dumps({"timesteps": 200, "mean_return": -3}))
    (out / "best").mkdir()
    (out / "best" / "model.zip").write_bytes(b"model at 300")            # replaced after the checkpoint
    (out / "best" / "best.json").write_text(json.dumps({"timesteps": 300, "mean_return": -1}))
    cp = checkpoints.Checkpoint(cp_dir, 200)
    cp.state = {"best": {"timesteps": 200, "mean_return": -3}}
    best = checkpoints.prepare_resume(out, cp, log=open(os.devnull, "w"))
    assert best == {"timesteps": 200, "mean_return": -3}
    assert (out / "eval_log.csv").read_text() == "timesteps,mean_return\n100,-5\n200,-3\n"
    assert (out / "best" / "model.zip").read_bytes() == b"model at 200"
    assert json.loads((out / "best" / "best.json").read_text())["timesteps"] == 200
    cp.state = {"best": None}                                              # no best yet at the checkpoint
    (out / "best" / "best.json").write_text(json.dumps({"timesteps": 300, "mean_return": -1}))
    assert checkpoints.prepare_resume(out, cp, log=open(os.devnull, "w")) is None and not (out / "best").exists()
    _no_temporaries(out)


# --------------------------------------------------------------------------- the lock of --out


def _holder(folder, record_pid=None):
    """A process holding the lock of ``folder`` (its record naming ``record_pid`` if given)."""
    code = ("import sys, os, time, json; from ttb_env.io import FolderLock; "
            f"l = FolderLock({str(folder)!r}).acquire(); "
            + (f"os.ftruncate(l.fd, 0); os.lseek(l.fd, 0, 0); os.write(l.fd, json.dumps({{'pid': {record_pid}, "
               f"'host': {socket.gethostname()!r}}}).encode()); " if record_pid else "")
            + "print('locked', flush=True); time.sleep(60)")
    p = subprocess.Popen([sys.executable, "-c", code], cwd=ROOT, env=ENV, stdout=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "locked"
    return p


def _dead_pid():
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


@pytest.mark.slow
def test_second_run_on_one_out_is_refused_naming_the_first(tmp_path):
    out = tmp_path / "run"
    holder = _holder(out)
    try:
        r = subprocess.run([sys.executable, str(ROOT / "train.py"), *_ppo(out, 64)], cwd=ROOT, env=ENV,
                           capture_output=True, text=True, timeout=120)
        assert r.returncode == 2, r.stderr
        assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr
        assert "--out" in r.stderr and "in use by another run" in r.stderr and f"pid {holder.pid}" in r.stderr
        assert socket.gethostname() in r.stderr and "started" in r.stderr
        assert sorted(p.name for p in out.iterdir()) == [".lock"]       # nothing written by the second run
        with pytest.raises(FolderLockedError, match=f"pid {holder.pid}"):
            FolderLock(out).acquire()
    finally:
        holder.kill()
        holder.wait()
    lock = FolderLock(out).acquire()                                   # released by the kernel at the kill
    assert lock.took_over["pid"] == holder.pid                         # the stale record is taken over
    lock.release()
    assert FolderLock(out).acquire().took_over is None                 # a released lock leaves no record


@pytest.mark.slow
def test_lock_kept_by_a_dead_holders_child_is_taken_over(tmp_path):
    """The recorded holder is dead but a process it left (e.g. a forked worker) keeps the file locked."""
    dead = _dead_pid()
    orphan = _holder(tmp_path, record_pid=dead)
    try:
        lock = FolderLock(tmp_path).acquire()
        assert lock.took_over["pid"] == dead
        # the new lock file is locked by this process: the next one is refused, naming it
        r = subprocess.run([sys.executable, "-c", f"from ttb_env.io import FolderLock; FolderLock({str(tmp_path)!r})"
                            ".acquire()"], cwd=ROOT, env=ENV, capture_output=True, text=True)
        assert r.returncode != 0 and "FolderLockedError" in r.stderr and f"pid {os.getpid()}" in r.stderr
        lock.release()
    finally:
        orphan.kill()
        orphan.wait()


# --------------------------------------------------------------------------- faults


def _newest(out):
    return checkpoints.find_checkpoints(out / "checkpoint", legacy=False)


@pytest.mark.slow
def test_sigkill_and_resume_keep_the_validation(tmp_path):
    """Killed after its first checkpoint, the resumed run validates on the same absolute schedule: every
    multiple of --eval-freq once in eval_log.csv, best/ and the 'best on validation' row, the files
    of an uninterrupted run, no temporary file."""
    out = tmp_path / "killed"
    cmd = [sys.executable, str(ROOT / "train.py")]
    args = ["--eval-freq", "128", "--checkpoint-freq", "64"]
    p = subprocess.Popen(cmd + _ppo(out, 6400, *args), cwd=ROOT, env=ENV, stdout=subprocess.DEVNULL,
                         stderr=subprocess.PIPE)
    t0 = time.time()
    while time.time() - t0 < 300 and not _newest(out) and p.poll() is None:   # (a cold numba cache: minutes)
        time.sleep(0.02)
    running = p.poll() is None
    p.send_signal(signal.SIGKILL)
    p.wait()
    assert _newest(out), (running, time.time() - t0, p.stderr.read().decode()[-2000:])
    at_kill = _newest(out)[0].steps
    r = subprocess.run(cmd + _ppo(out, 256, *args, "--resume"), cwd=ROOT, env=ENV, capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "took over the lock" in r.stderr                      # the killed run's record
    assert f"resuming from {out / 'checkpoint' / checkpoints.step_name(at_kill)} at {at_kill} steps" in r.stderr
    log = np.atleast_1d(np.genfromtxt(out / "eval_log.csv", delimiter=",", names=True))
    assert list(log["timesteps"]) == [128, 256]                  # the same schedule, each step once
    best = json.loads((out / "best" / "best.json").read_text())
    assert best["mean_return"] == pytest.approx(log["mean_return"].max(), rel=1e-5)
    assert best["timesteps"] == int(log["timesteps"][np.argmax(log["mean_return"])])
    res = json.loads((out / "evaluation.json").read_text())
    assert f"ppo (force actions) (best on validation, {best['timesteps']} steps)" in res
    assert {p.name for p in out.iterdir()} == RUN_FILES
    assert {p.name for p in (out / "best").iterdir()} == {"model.zip", "vecnormalize.json", "best.json"}
    assert [c.steps for c in _newest(out)] == [256, 192]         # the last two checkpoints
    assert (out / "learning_curve.png").stat().st_size > 0
    _no_temporaries(out)


@pytest.mark.slow
def test_truncated_checkpoint_falls_back_to_the_previous_one(tmp_path, capsys):
    out = tmp_path / "trunc"
    args = _ppo(out, 256, "--eval-freq", "0", "--checkpoint-freq", "64")
    assert train.main(args) == 0
    cps = _newest(out)
    assert [c.steps for c in cps] == [256, 192]                  # older ones removed
    for c in cps:
        checkpoints.verify(c)
        assert set(c.state["files"]) == {"model", "vecnormalize", "train_state"}
        assert all(len(e["sha256"]) == 64 for e in c.state["files"].values())
    model = cps[0].path / "model.zip"
    model.write_bytes(model.read_bytes()[: model.stat().st_size // 2])
    with pytest.raises(ValueError, match="does not match its checksum"):
        checkpoints.verify(checkpoints.Checkpoint(cps[0].path, 256))
    capsys.readouterr()
    assert train.main(args[:5] + ["320"] + args[6:] + ["--resume"]) == 0
    err = capsys.readouterr().err
    line = next(ln for ln in err.splitlines() if "unusable" in ln)
    assert "step-000000256" in line and "checksum" in line and "falling back to step-000000192" in line
    assert f"resuming from {out / 'checkpoint' / 'step-000000192'} at 192 steps" in err
    assert [c.steps for c in _newest(out)] == [320, 256]
    checkpoints.verify(_newest(out)[1])                          # the bad one replaced by a good one
    # every checkpoint bad: one clear error, nothing started
    for c in _newest(out):
        (c.path / "state.json").write_text("{")
    capsys.readouterr()
    assert train.main(args[:5] + ["384"] + args[6:] + ["--resume"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("train.py: error: --resume: no usable checkpoint") and "not valid JSON" in err[-1]
    # and a new run in the folder is refused without --overwrite
    assert train.main(args) == 2
    assert "--overwrite" in capsys.readouterr().err


# --------------------------------------------------------------------------- run folders that break (issue 34, point 6)

def _short(out, steps, *extra):
    """A PPO run of the one-span id (1-3 s episodes) with validations every 128 steps."""
    return ["--algo", "ppo", "--preset", "smoke", "--timesteps", str(steps), "--n-envs", "1", "--out", str(out),
            "--env", "ttb_env/TrainTrackBridge-v1", "--eval-freq", "128", "--checkpoint-freq", "64",
            "--eval-episodes", "1", "--oracle-grid", "none", "--no-progress", *extra, "--env-kwargs", *SMALL]


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    out = tmp_path_factory.mktemp("finished") / "run"
    assert train.main(_short(out, 256)) == 0
    return out


def _copy(finished, tmp_path):
    import shutil

    out = tmp_path / "run"
    shutil.copytree(finished, out)
    (out / ".lock").unlink(missing_ok=True)
    return out


def test_best_copies_in_checkpoints_survive_an_edit_in_place(finished, tmp_path):
    """best/ of each checkpoint holds copies, not hard links: writing into best/best.json in place leaves
    every checkpoint's checksums whole, and the run resumes."""
    out = _copy(finished, tmp_path)
    cps = _newest(out)
    assert all((c.path / "best" / "best.json").exists() for c in cps)
    assert all(p.stat().st_nlink == 1 for c in cps for p in (c.path / "best").iterdir())
    with open(out / "best" / "best.json", "r+") as fh:   # in place: the same inode
        fh.write(" ")
    for c in _newest(out):
        checkpoints.verify(c)


@pytest.mark.parametrize("text, names", [
    ("timesteps,mean_return,a_w,sperling_wz,wall_s\n128,-5,0.1,1,3\n1000,,,,\n", ["line 3", "'1000,,,,'"]),
    ("timesteps,mean_return,a_w,sperling_wz,wall_s\n128,-5,0.1\n", ["line 2", "3 values"]),
    ("\x00\x01garbage,\n1,2\n", ["header"]),
])
def test_corrupt_eval_log_is_one_line_before_any_work(finished, tmp_path, capsys, text, names):
    out = _copy(finished, tmp_path)
    (out / "eval_log.csv").write_text(text)
    before = sorted(p.name for p in (out / "checkpoint").iterdir())
    capsys.readouterr()
    assert train.main(_short(out, 320, "--resume")) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("train.py: error: eval_log.csv") and "corrupt" in err[0], err
    assert all(n in err[0] for n in names), err[0]
    assert sorted(p.name for p in (out / "checkpoint").iterdir()) == before      # nothing ran
    with pytest.raises(ValueError, match="eval_log.csv .* is corrupt"):
        train.plot_learning_curve(out)                               # nor a traceback of the plot


def test_corrupt_validation_baselines_are_computed_again(finished, tmp_path, capsys):
    out = _copy(finished, tmp_path)
    good = json.loads((out / "validation_baselines.json").read_text())
    (out / "validation_baselines.json").write_text('{"passive": {"mean_return": ')
    capsys.readouterr()
    assert train.main(_short(out, 320, "--resume")) == 0
    err = capsys.readouterr().err
    assert "validation_baselines.json" in err and "computed again" in err
    assert json.loads((out / "validation_baselines.json").read_text()) == good   # the same episodes again
    assert (out / "learning_curve.png").stat().st_size > 0


def test_checkpoint_file_outside_its_folder_is_refused(tmp_path):
    """A state.json naming ../../outside_model.zip (with its right checksum) is refused, not loaded."""
    outside = tmp_path / "outside_model.zip"
    outside.write_bytes(b"PK not a model")
    cp = tmp_path / "run" / "checkpoint" / "step-000000064"
    cp.mkdir(parents=True)
    rel = "../../../outside_model.zip"
    assert (cp / rel).resolve() == outside.resolve()
    state = {"num_timesteps": 64, "files": {"model": {"path": rel, "bytes": outside.stat().st_size,
                                                      "sha256": checkpoints.sha256(outside)}}}
    (cp / "state.json").write_text(json.dumps(state))
    with pytest.raises(ValueError, match=r"model file '\.\./\.\./\.\./outside_model\.zip' is outside its checkpoint"):
        checkpoints.verify(checkpoints.Checkpoint(cp, 64))
    state["files"]["model"]["path"] = str(outside)                # an absolute path too
    (cp / "state.json").write_text(json.dumps(state))
    with pytest.raises(ValueError, match="is outside its checkpoint folder"):
        checkpoints.verify(checkpoints.Checkpoint(cp, 64))
