"""Checkpoints of a training run that survive kills and bad files, and the run folder they keep whole.

Layout of ``--out``::

    checkpoint/step-000012000/   model.zip, replay_buffer.npz (off-policy), vecnormalize.json,
                                 train_state.npz (agents.resume), best/ (copies of the validation
                                 best at that step), state.json
    checkpoint/step-000010000/   the one before (the last KEEP_CHECKPOINTS = 2 are kept)
    best/                        model.zip, vecnormalize.json, best.json (step and scores)
    eval_log.csv                 one row per validation evaluation (absolute steps)

A checkpoint is written into a temporary folder with a unique name, every file ``fsync``-ed,
``state.json`` last (``num_timesteps``; each file's size and SHA-256; the validation best at that
step), and renamed into place; older checkpoints beyond ``keep`` are removed after it.  On
resume, :func:`find_checkpoints` lists them newest first, :func:`verify` checks one (its
``state.json``, every file's size and checksum), and the caller falls back to the next one,
with a one-line message, when a check or the load itself fails.

:func:`prepare_resume` makes the run folder agree with the checkpoint it resumes from (step
``S``): ``eval_log.csv`` keeps the rows of steps <= ``S`` (the resumed run evaluates the later
steps again, on the same absolute schedule) and ``best/`` is the validation best as of ``S``.

The replay buffer is saved as plain arrays (``replay_buffer.npz``, the filled rows only) and read
back without pickle; the VecNormalize statistics as ``vecnormalize.json``
(:mod:`agents.normalization`).  ``model.zip`` is stable-baselines3's own format, which holds
cloudpickled objects: load only models from a trusted source.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ttb_env.io import InputError, atomic_save, atomic_write_text, fsync_path, read_json, read_npz

from . import normalization

KEEP_CHECKPOINTS = 2        #: checkpoints kept by default (the newest and the one before)
STATE = "state.json"        #: the file that completes a checkpoint
MODEL = "model.zip"
REPLAY = "replay_buffer.npz"
LEGACY_REPLAY = "replay_buffer.pkl"
BEST_JSON = "best.json"
EVAL_LOG = "eval_log.csv"
_STEP_RE = re.compile(r"^step-(\d+)$")
_REPLAY_ARRAYS = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")

__all__ = ["KEEP_CHECKPOINTS", "Checkpoint", "append_eval_row", "eval_log_columns", "find_checkpoints",
           "load_replay_buffer", "prepare_resume", "read_eval_log", "read_validation_baselines", "save_best", "save_checkpoint", "save_replay_buffer", "verify"]


def sha256(path) -> str:
    """Hex SHA-256 of the file ``path``."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def step_name(steps: int) -> str:
    """The folder name of the checkpoint at ``steps`` environment steps."""
    return f"step-{int(steps):09d}"


# --------------------------------------------------------------------------- replay buffer (no pickle)


def save_replay_buffer(buffer, path) -> None:
    """Save the filled rows of an SB3 ``ReplayBuffer`` (plain arrays) to ``path`` as ``.npz`` (atomically)."""
    n = buffer.buffer_size if buffer.full else buffer.pos
    arrays = {k: getattr(buffer, k)[:n] for k in _REPLAY_ARRAYS if isinstance(getattr(buffer, k, None), np.ndarray)}
    arrays.update(pos=np.int64(buffer.pos), full=np.bool_(buffer.full), buffer_size=np.int64(buffer.buffer_size),
                  n_envs=np.int64(buffer.n_envs))

    def save(tmp):
        with open(tmp, "wb") as fh:
            np.savez(fh, **arrays)

    atomic_save(path, save)


def load_replay_buffer(buffer, path) -> None:
    """Fill the SB3 ``ReplayBuffer`` ``buffer`` (as built by the loaded model) from ``path`` (no pickle);
    a corrupt file or one of other sizes raises :class:`~ttb_env.io.InputError`."""
    d = read_npz(path, "replay buffer")
    where = f"replay buffer {str(path)!r}"
    try:
        size, n_envs, pos, full = int(d["buffer_size"]), int(d["n_envs"]), int(d["pos"]), bool(d["full"])
    except KeyError as e:
        raise InputError(f"{where} is incomplete: no {e.args[0]}") from None
    if (size, n_envs) != (buffer.buffer_size, buffer.n_envs):
        raise InputError(f"{where} holds {size} rows x {n_envs} envs, the model's buffer {buffer.buffer_size} x "
                         f"{buffer.n_envs}: resume with the run's buffer_size and --n-envs")
    n = size if full else pos
    for k in _REPLAY_ARRAYS:
        dst = getattr(buffer, k, None)
        if not isinstance(dst, np.ndarray):
            continue
        src = d.get(k)
        if src is None or src.shape != (n,) + dst.shape[1:]:
            raise InputError(f"{where}: {k} is missing or of shape {None if src is None else src.shape}, "
                             f"expected {(n,) + dst.shape[1:]}")
        dst[:n] = src
    buffer.pos, buffer.full = pos % size, full


# --------------------------------------------------------------------------- checkpoints


class Checkpoint:
    """One checkpoint folder: ``path``, ``steps`` (from its name) and, once verified, its ``state``."""

    def __init__(self, path: Path, steps: int, legacy: bool = False):
        self.path, self.steps, self.legacy, self.state = Path(path), int(steps), legacy, None

    def file(self, key: str) -> Path | None:
        """The file of ``key`` (``model``, ``replay_buffer``, ``vecnormalize``) or None."""
        entry = (self.state or {}).get("files", {}).get(key)
        if entry is None:
            return None
        return self.path / (entry["path"] if isinstance(entry, dict) else entry)

    def __repr__(self):
        return f"Checkpoint({str(self.path)!r}, steps={self.steps})"


def save_checkpoint(model, folder, vecnorm=None, best_dir=None, keep: int = KEEP_CHECKPOINTS) -> Path:
    """Write the checkpoint of ``model`` at its ``num_timesteps`` under ``folder`` (see the module
    docstring): model, replay buffer (off-policy), VecNormalize statistics, the training state
    (:mod:`agents.resume`: taken between two rollouts, where the callbacks call this), the validation
    best of ``best_dir`` (copies, not hard links: a file of ``best/`` edited in place leaves every
    checkpoint whole), ``state.json`` last; then keep the newest ``keep`` checkpoints.
    Returns the checkpoint's folder."""
    from . import resume
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    steps = int(model.num_timesteps)
    final = folder / step_name(steps)
    tmp = Path(tempfile.mkdtemp(dir=folder, prefix=f".{final.name}.", suffix=".tmp"))
    try:
        files = {}

        def put(key, name, save):
            save(str(tmp / name))
            files[key] = {"path": name}

        put("model", MODEL, model.save)
        rb = getattr(model, "replay_buffer", None)
        if rb is not None:
            if isinstance(getattr(rb, "observations", None), np.ndarray):
                put("replay_buffer", REPLAY, lambda p: save_replay_buffer(rb, p))
            else:  # e.g. a Dict observation space: SB3's pickle (read back only with --allow-pickle)
                put("replay_buffer", LEGACY_REPLAY, model.save_replay_buffer)
        if vecnorm is not None:
            put("vecnormalize", normalization.FILE, lambda p: normalization.save_stats(vecnorm, p))
        put("train_state", resume.FILE, lambda p: resume.save(model, p))
        best = None
        if best_dir is not None and (Path(best_dir) / BEST_JSON).exists():
            best = read_json(Path(best_dir) / BEST_JSON, "best.json")
            (tmp / "best").mkdir()
            for name in (MODEL, normalization.FILE, BEST_JSON):
                if (Path(best_dir) / name).exists():
                    shutil.copyfile(Path(best_dir) / name, tmp / "best" / name)
                    files[f"best/{name}"] = {"path": f"best/{name}"}
        for entry in files.values():
            p = tmp / entry["path"]
            fsync_path(p)
            entry.update(bytes=p.stat().st_size, sha256=sha256(p))
        state = {"num_timesteps": steps, "files": files, "best": best,
                 "written": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
        atomic_write_text(tmp / STATE, json.dumps(state, indent=1))
        fsync_path(tmp)
        if final.exists():  # the same step again (the end of a run): replace it
            old = Path(tempfile.mkdtemp(dir=folder, prefix=f".{final.name}.old.", suffix=".tmp"))
            os.replace(final, old / final.name)
            os.replace(tmp, final)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, final)
        fsync_path(folder)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    _prune(folder, keep)
    return final


def _prune(folder: Path, keep: int) -> None:
    """Keep the newest ``keep`` checkpoints; remove the temporary folders of interrupted writes (the
    run folder is locked, so no other writer owns them) and the files of the old flat layout."""
    for cp in find_checkpoints(folder, legacy=False)[keep:]:
        shutil.rmtree(cp.path, ignore_errors=True)
    for p in folder.glob(".step-*.tmp"):
        shutil.rmtree(p, ignore_errors=True)


def find_checkpoints(folder, legacy: bool = True) -> list[Checkpoint]:
    """The checkpoints under ``folder``, newest first; with ``legacy``, a checkpoint of the old flat
    layout (``folder/state.json``) last."""
    folder = Path(folder)
    out = []
    if folder.is_dir():
        for p in folder.iterdir():
            m = _STEP_RE.match(p.name)
            if m and p.is_dir():
                out.append(Checkpoint(p, int(m.group(1))))
    out.sort(key=lambda c: -c.steps)
    if legacy and (folder / STATE).is_file():
        out.append(Checkpoint(folder, -1, legacy=True))
    return out


def verify(cp: Checkpoint, allow_pickle: bool = False) -> Checkpoint:
    """Check ``cp``: ``state.json`` readable and complete, every file present with its recorded size and
    SHA-256.  Raises :class:`~ttb_env.io.InputError` saying what is wrong; returns ``cp`` with its state."""
    state = read_json(cp.path / STATE, "checkpoint state")
    if not isinstance(state, dict) or not isinstance(state.get("num_timesteps"), int) \
            or not isinstance(state.get("files"), dict) or "model" not in state["files"]:
        raise InputError(f"checkpoint state {str(cp.path / STATE)!r} is incomplete (num_timesteps, files.model)")
    root = cp.path.resolve()
    for key, entry in state["files"].items():
        name = entry.get("path") if isinstance(entry, dict) else entry
        if not isinstance(name, str):
            raise InputError(f"checkpoint state {str(cp.path / STATE)!r}: {key} names no file ({name!r})")
        p = cp.path / name
        if not p.resolve().is_relative_to(root):  # (resolve: a symbolic link out of the folder too)
            raise InputError(f"checkpoint state {str(cp.path / STATE)!r}: {key} file {name!r} is outside its "
                             f"checkpoint folder: refused")
        if not p.is_file():
            raise InputError(f"{key} file {str(p)!r} is missing")
        if isinstance(entry, dict):
            if p.stat().st_size != entry.get("bytes") or sha256(p) != entry.get("sha256"):
                raise InputError(f"{str(p)!r} does not match its checksum in state.json (truncated or changed)")
        if name.endswith(".pkl") and not allow_pickle:
            raise InputError(f"{str(p)!r} is a pickle (an older checkpoint format), which can run code when "
                             f"loaded: resume with --allow-pickle if it comes from a trusted source")
    if cp.legacy:
        cp.steps = state["num_timesteps"]
    elif state["num_timesteps"] != cp.steps:
        raise InputError(f"checkpoint state {str(cp.path / STATE)!r} names {state['num_timesteps']} steps, its "
                         f"folder {cp.steps}")
    cp.state = state
    return cp


# --------------------------------------------------------------------------- the validation record


def read_eval_log(path) -> tuple[list[str], list[list[str]]]:
    """``(header, rows)`` of ``eval_log.csv`` (rows as strings; ``([], [])`` when there is none).  A file
    that is not such a log raises :class:`~ttb_env.io.InputError` naming it and the first bad line: a
    header without ``timesteps`` first and ``mean_return``, a row of another length, a step that is no
    integer >= 0, a ``mean_return`` that is no number, another value neither a number nor empty."""
    p = Path(path)
    if not p.exists():
        return [], []
    try:
        lines = [ln for ln in p.read_text(encoding="utf-8").splitlines() if ln.strip()]
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(f"{EVAL_LOG} {str(p)!r} cannot be read: {' '.join(str(e).split())}") from None
    if not lines:
        return [], []
    header, rows = lines[0].split(","), [ln.split(",") for ln in lines[1:]]
    fix = "fix or remove it (--overwrite starts the run again)"
    if header[0] != "timesteps" or "mean_return" not in header:
        raise InputError(f"{EVAL_LOG} {str(p)!r} is corrupt: its header {lines[0][:80]!r} is not timesteps,"
                         f"mean_return,...; {fix}")
    ret = header.index("mean_return")
    for n, r in enumerate(rows, start=2):
        why = None
        if len(r) != len(header):
            why = f"{len(r)} values, the header {len(header)}"
        elif not r[0].strip().isdigit():
            why = f"timesteps = {r[0]!r} is no integer >= 0"
        else:
            for k, v in zip(header[1:], r[1:]):
                try:
                    float(v)
                except ValueError:
                    if v.strip() or k == "mean_return":
                        why = f"{k} = {v!r} is no number"
                        break
        if why is None and not r[ret].strip():
            why = "mean_return is empty"
        if why is not None:
            raise InputError(f"{EVAL_LOG} {str(p)!r} is corrupt: line {n} {lines[n - 1][:80]!r}: {why}; {fix}")
    return header, rows


def eval_log_columns(path) -> dict[str, np.ndarray]:
    """The columns of ``eval_log.csv`` (:func:`read_eval_log`, checked) as float arrays by name (an empty
    value NaN; ``timesteps`` integers); ``{}`` when there is none."""
    header, rows = read_eval_log(path)
    cols = {k: np.array([float(r[i]) if r[i].strip() else np.nan for r in rows]) for i, k in enumerate(header)}
    if cols:
        cols["timesteps"] = cols["timesteps"].astype(np.int64)
    return cols


VALIDATION_BASELINES = "validation_baselines.json"


def read_validation_baselines(path) -> dict:
    """``validation_baselines.json``: ``{name: {"mean_return": float, "a_w": float}}``; a missing, corrupt
    or incomplete file raises :class:`~ttb_env.io.InputError` naming it."""
    d = read_json(path, VALIDATION_BASELINES)
    ok = isinstance(d, dict) and all(
        isinstance(v, dict) and all(isinstance(v.get(k), (int, float)) and not isinstance(v.get(k), bool)
                                    for k in ("mean_return", "a_w")) for v in d.values())
    if not ok:
        raise InputError(f"{VALIDATION_BASELINES} {str(path)!r} is corrupt: not {{name: {{mean_return, a_w}}}}")
    return d


def append_eval_row(path, steps: int, stats: dict) -> None:
    """Add the row of the evaluation at ``steps`` to ``eval_log.csv`` (rewritten atomically: a kill leaves
    the old file or the new one, never half a row)."""
    header, rows = read_eval_log(path)
    if not header:
        header = ["timesteps"] + list(stats)
    # by the header's names: a log begun by an older version keeps its columns (a column it lacks is dropped)
    rows.append([str(int(steps))] + [f"{stats[k]:.6g}" if k in stats else "" for k in header[1:]])
    atomic_write_text(path, "\n".join(",".join(r) for r in [header] + rows) + "\n")


def save_best(best_dir, model, vecnorm, record: dict) -> None:
    """Replace the validation best in ``best_dir``: model, statistics, then ``best.json`` (``record``)."""
    folder = Path(best_dir)
    folder.mkdir(parents=True, exist_ok=True)
    atomic_save(folder / MODEL, model.save)
    if vecnorm is not None:
        normalization.save_stats(vecnorm, folder / normalization.FILE)
    atomic_write_text(folder / BEST_JSON, json.dumps(record, indent=1))


def prepare_resume(out, cp: Checkpoint, log=sys.stderr) -> dict | None:
    """Make the run folder ``out`` agree with the checkpoint ``cp`` it resumes from (step ``S``):
    ``eval_log.csv`` keeps the rows of steps <= ``S``; ``best/`` holds the validation best as of ``S``
    (restored from the checkpoint's copy when a later evaluation, lost with the kill, replaced it).
    Returns the best record as of ``S`` (None: no evaluation yet)."""
    out = Path(out)
    S = cp.steps
    header, rows = read_eval_log(out / EVAL_LOG)
    kept = [r for r in rows if int(r[0]) <= S]
    if len(kept) != len(rows):
        atomic_write_text(out / EVAL_LOG, "\n".join(",".join(r) for r in [header] + kept) + "\n")
        print(f"train.py: {EVAL_LOG}: {len(rows) - len(kept)} evaluation(s) after step {S} dropped (evaluated again)",
              file=log)
    best_dir = out / "best"
    current = None
    if (best_dir / BEST_JSON).exists():
        current = read_json(best_dir / BEST_JSON, "best.json")
    if current is not None and int(current.get("timesteps", S + 1)) <= S:
        return current
    saved = (cp.state or {}).get("best")
    if saved is None:
        if best_dir.exists():
            shutil.rmtree(best_dir)
        return None
    best_dir.mkdir(parents=True, exist_ok=True)
    for name in (MODEL, normalization.FILE, BEST_JSON):
        src = cp.path / "best" / name
        if src.exists():
            atomic_save(best_dir / name, lambda tmp, src=src: shutil.copyfile(src, tmp))
    return saved
