"""File input and output: the one atomic writer every part of the project uses, the readers of the
project's own files (JSON, npz; no loader that runs code), the error a user's input raises, and the
exclusive lock of an output folder.

A file is written to a temporary file with a unique name in the target's own folder (so that
the final ``os.replace`` is a rename within one file system), flushed and ``fsync``-ed, then
renamed over the target, and the folder is ``fsync``-ed: a reader, or a process resuming
after a crash or a kill, sees either the complete old file or the complete new one, never a
partial one.  Two writers of the same target do not share a temporary file.

The temporary name keeps the target's suffix (``.model.k2j4x.tmp.zip`` for ``model.zip``), so
that writers which pick a format from the name (matplotlib) or add a missing suffix
(stable-baselines3) treat it as the target.  An error of the file system names the target, never
the temporary file.

:class:`InputError` is a ``ValueError`` for a user's mistake (an option, a configuration, a file
that is missing or corrupt): ``train.py``, ``evaluate.py`` and ``ttb`` report it as one line on
stderr and exit with status 2.  :func:`read_json` and :func:`read_npz` read the project's files
and raise it, naming the file, for anything they cannot read.  :class:`FolderLock` holds an
exclusive lock (``fcntl.flock``) on a folder for the life of a process (one training run per
``--out``).
"""

from __future__ import annotations

import json
import os
import socket
import sys
import tempfile
import time
from pathlib import Path
from typing import Callable

__all__ = ["FolderLock", "FolderLockedError", "InputError", "atomic_save", "atomic_write_bytes", "atomic_write_text",
           "check_output_file", "read_json", "read_npz"]


class InputError(ValueError):
    """A user's input is invalid (an option, a configuration, a missing or corrupt file); the message
    names it.  The command lines print it as one line (no traceback) and exit with status 2."""


class NotApplicable(InputError):
    """A policy that cannot act on an env: its observation or action space differs (e.g. a model trained on
    two cars, a scenario of four).  The benchmark skips such (policy, scenario) pairs and says so."""


def atomic_save(path, save: Callable[[str], object]) -> Path:
    """Write ``path`` atomically by calling ``save(tmp)`` with a temporary file name next to it.

    ``save`` writes the whole file to the name it is given (``fig.savefig``, ``model.save``,
    ``pickle.dump`` to ``open(tmp, "wb")``, ...).  The file is then ``fsync``-ed and renamed to
    ``path``; on any error the temporary file is removed and the error re-raised, and ``path``
    is left as it was.  The new file gets the permissions a plain ``open`` would give it (the
    process's umask), or those of the file it replaces.  Returns ``path`` as a ``Path``.
    """
    path = Path(os.fspath(path))
    folder = path.parent if str(path.parent) else Path(".")
    try:
        fd, tmp = tempfile.mkstemp(dir=folder, prefix=f".{path.stem}.", suffix=f".tmp{path.suffix}")
    except OSError as e:  # e.g. a missing folder: name the target, not the temporary file
        raise _named(e, path) from None
    os.close(fd)
    try:
        save(tmp)
        _fsync_file(tmp)
        os.chmod(tmp, _mode_for(path))
        os.replace(tmp, path)
    except BaseException as e:
        if os.path.exists(tmp):
            os.unlink(tmp)
        if isinstance(e, OSError) and tmp in (e.filename, e.filename2):
            raise _named(e, path) from None
        raise
    fsync_path(folder)
    return path


def atomic_write_bytes(path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (see :func:`atomic_save`)."""

    def save(tmp):
        with open(tmp, "wb") as fh:
            fh.write(data)

    return atomic_save(path, save)


def atomic_write_text(path, text: str, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` atomically (see :func:`atomic_save`), encoded with ``encoding``."""
    return atomic_write_bytes(path, text.encode(encoding))


def check_output_file(path, option: str) -> Path:
    """Refuse, before any work, an output file ``path`` (given as ``option``) that cannot be written:
    its folder missing or not a folder, or ``path`` itself a folder.  Returns ``path`` as a ``Path``."""
    path = Path(os.fspath(path))
    folder = path.parent if str(path.parent) else Path(".")
    if path.is_dir():
        raise InputError(f"{option} = {str(path)!r} is invalid: it is a folder, give a file name")
    if not folder.is_dir():
        raise InputError(f"{option} = {str(path)!r} is invalid: its folder {str(folder)!r} does not exist")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise InputError(f"{option} = {str(path)!r} is invalid: its folder {str(folder)!r} is not writable")
    return path


def check_output_folder(path, option: str) -> Path:
    """Refuse, before any work, an output folder ``path`` (given as ``option``) that cannot be made or
    written: a file of that name, or its nearest existing parent not a writable folder.  Returns ``path``
    as a ``Path``."""
    path = Path(os.fspath(path))
    if path.exists() and not path.is_dir():
        raise InputError(f"{option} = {str(path)!r} is invalid: it is a file, give a folder")
    above = path
    while not above.exists() and above.parent != above:
        above = above.parent
    if not above.is_dir():
        raise InputError(f"{option} = {str(path)!r} is invalid: {str(above)!r} is a file, not a folder")
    if not os.access(above, os.W_OK | os.X_OK):
        raise InputError(f"{option} = {str(path)!r} is invalid: {str(above)!r} is not writable")
    return path


def read_json(path, what: str = "file"):
    """The JSON content of ``path``; a missing, unreadable or corrupt file raises :class:`InputError`
    naming ``what`` and the path (one line)."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(f"{what} {str(path)!r} does not exist") from None
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(f"{what} {str(path)!r} cannot be read: {_reason(e)}") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise InputError(f"{what} {str(path)!r} is corrupt (not valid JSON: {e})") from None


def read_toml(path, what: str = "file", max_bytes: int | None = None) -> dict:
    """The TOML content of ``path``; a missing, unreadable or malformed file, or one larger than ``max_bytes``
    (checked before it is parsed), raises :class:`InputError` naming ``what`` and the path (one line)."""
    import tomllib

    try:
        with open(path, "rb") as fh:
            size = os.fstat(fh.fileno()).st_size
            if max_bytes is not None and size > max_bytes:
                raise InputError(f"{what} {str(path)!r} is {size} bytes, more than the {max_bytes} valid")
            return tomllib.load(fh)
    except FileNotFoundError:
        raise InputError(f"{what} {str(path)!r} does not exist") from None
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(f"{what} {str(path)!r} cannot be read: {_reason(e)}") from None
    except tomllib.TOMLDecodeError as e:
        raise InputError(f"{path}: not a valid TOML file: {e}") from None


def read_npz(path, what: str = "file") -> dict:
    """The arrays of the ``.npz`` file ``path`` as ``{name: array}``, read without pickle (an object
    array is refused); a missing or corrupt file raises :class:`InputError` naming ``what`` and the path."""
    import zipfile

    import numpy as np

    try:
        with np.load(path, allow_pickle=False) as data:
            return {k: data[k] for k in data.files}
    except FileNotFoundError:
        raise InputError(f"{what} {str(path)!r} does not exist") from None
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError) as e:
        raise InputError(f"{what} {str(path)!r} is corrupt or not an npz file of plain arrays: {_reason(e)}") from None


# --------------------------------------------------------------------------- the lock of a folder


class FolderLockedError(InputError):
    """The folder is locked by another running process (the message names it: pid, host, start time)."""


class FolderLock:
    """An exclusive lock on ``folder`` for the life of this process: ``fcntl.flock`` on
    ``folder/.lock``, a file holding the holder's pid, host, start time (UTC) and command line.

    ``acquire()`` raises :class:`FolderLockedError`, naming ``option`` (e.g. ``--out``) and the
    running holder, when another process holds it.  The kernel releases the lock when its process
    ends, however it ends (SIGKILL included): the record left by a process that did not release the
    lock is taken over (``took_over`` is then the dead holder's record; :meth:`release` clears it).  A lock held by a surviving child of a dead
    holder on this host (its pid no longer running) is taken over too, by replacing the file.
    Where ``fcntl`` is missing (Windows), no lock is taken.
    """

    NAME = ".lock"

    def __init__(self, folder, option: str = "--out"):
        self.folder, self.option = Path(folder), option
        self.path = self.folder / self.NAME
        self.fd = None
        self.took_over = None

    def _record(self) -> dict:
        return {"pid": os.getpid(), "host": socket.gethostname(),
                "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                "command": " ".join([Path(sys.argv[0]).name] + sys.argv[1:]) if sys.argv and sys.argv[0] else ""}

    def acquire(self) -> "FolderLock":
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not POSIX
            return self
        self.folder.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _read_record(fd)
            os.close(fd)
            if not _orphaned(holder):
                raise FolderLockedError(f"{self.option} = {str(self.folder)!r} is in use by another run: "
                                        f"{_describe(holder)}; wait for it to end, stop it, or choose another "
                                        f"{self.option}") from None
            fd = self._replace(fcntl)  # the holder is dead; a child of it keeps the old file locked
            self.took_over = holder
        else:
            old = _read_record(fd)
            if old and old.get("pid") != os.getpid():
                self.took_over = old
        _write_record(fd, self._record())
        self.fd = fd
        return self

    def _replace(self, fcntl) -> int:
        """A new, locked lock file renamed over the old one (whose lock a dead holder's child keeps)."""
        fd, tmp = tempfile.mkstemp(dir=self.folder, prefix=".lock.", suffix=".tmp")
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        os.chmod(tmp, 0o644)
        os.replace(tmp, self.path)
        return fd

    def release(self) -> None:
        """Release the lock: its record is cleared (a record left in the file is a holder that did not
        end cleanly), the file stays (removing it would let two later runs lock two files)."""
        if self.fd is not None:
            try:
                os.ftruncate(self.fd, 0)
            except OSError:
                pass
            os.close(self.fd)
            self.fd = None

    def __enter__(self):
        return self.acquire()

    def __exit__(self, *exc):
        self.release()


def _read_record(fd) -> dict:
    try:
        os.lseek(fd, 0, os.SEEK_SET)
        data = b""
        while chunk := os.read(fd, 65536):
            data += chunk
        rec = json.loads(data.decode("utf-8")) if data.strip() else {}
        return rec if isinstance(rec, dict) else {}
    except (OSError, ValueError):
        return {}


def _write_record(fd, rec: dict) -> None:
    data = (json.dumps(rec) + "\n").encode("utf-8")
    os.ftruncate(fd, 0)
    os.lseek(fd, 0, os.SEEK_SET)
    os.write(fd, data)
    os.fsync(fd)


def _describe(rec: dict) -> str:
    if not rec:
        return "a process that has not yet written its record"
    out = f"pid {rec.get('pid', '?')} on {rec.get('host', '?')}, started {rec.get('started', '?')}"
    return out + (f" ({rec['command']})" if rec.get("command") else "")


def _orphaned(rec: dict) -> bool:
    """Whether the recorded holder ran on this host and is no longer running."""
    pid = rec.get("pid")
    if not isinstance(pid, int) or pid <= 0 or rec.get("host") != socket.gethostname():
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    except OSError:  # e.g. another user's process: running
        return False
    return False


# --------------------------------------------------------------------------- internals


def _named(e: OSError, path: Path) -> OSError:
    """The same kind of error, naming the target ``path`` instead of a temporary file."""
    return type(e)(e.errno, e.strerror or str(e), str(path))


def _reason(e: BaseException) -> str:
    if isinstance(e, OSError) and e.strerror:
        return e.strerror
    return str(e) or type(e).__name__


def _fsync_file(name) -> None:
    fd = os.open(name, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def fsync_path(path) -> None:
    """Flush a file or folder to disk (a folder: make the renames in it durable; POSIX, a no-op where it
    cannot be opened, e.g. a folder on Windows)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _mode_for(path: Path) -> int:
    """Permission bits of the replaced file, or of a new file under the current umask."""
    try:
        return os.stat(path).st_mode & 0o7777
    except FileNotFoundError:
        umask = os.umask(0)
        os.umask(umask)
        return 0o666 & ~umask
