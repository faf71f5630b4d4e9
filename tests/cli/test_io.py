"""ttb_env/io.py: the one atomic writer (unique temporary file next to the target, fsync, rename)."""

import os
import stat

import pytest

from ttb_env.io import atomic_save, atomic_write_bytes, atomic_write_text


def test_text_and_bytes_replace_the_target(tmp_path):
    p = tmp_path / "a.json"
    atomic_write_text(p, "first ±²\n")
    assert p.read_text(encoding="utf-8") == "first ±²\n"
    atomic_write_bytes(p, b"second")
    assert p.read_bytes() == b"second"
    assert sorted(os.listdir(tmp_path)) == ["a.json"]      # no temporary file left
    atomic_write_text(str(tmp_path / "b.txt"), "x")          # str paths too
    assert (tmp_path / "b.txt").read_text() == "x"


def test_failure_leaves_the_old_file_and_no_temporary(tmp_path):
    p = tmp_path / "model.zip"
    p.write_bytes(b"old")

    def broken(tmp):
        with open(tmp, "wb") as fh:
            fh.write(b"half")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError, match="disk full"):
        atomic_save(p, broken)
    assert p.read_bytes() == b"old" and sorted(os.listdir(tmp_path)) == ["model.zip"]


def test_temporary_names_are_unique_in_the_targets_folder_and_keep_its_suffix(tmp_path):
    seen = []

    def save(tmp):
        seen.append(tmp)
        assert os.path.dirname(tmp) == str(tmp_path) and tmp.endswith(".zip")  # e.g. SB3 adds no second .zip
        with open(tmp, "wb") as fh:
            fh.write(b"z")

    atomic_save(tmp_path / "model.zip", save)
    atomic_save(tmp_path / "model.zip", save)
    assert len(set(seen)) == 2 and not any(os.path.exists(t) for t in seen)


def test_permissions_follow_the_umask_or_the_replaced_file(tmp_path):
    umask = os.umask(0o022)
    try:
        p = tmp_path / "new.txt"
        atomic_write_text(p, "x")
        assert stat.S_IMODE(p.stat().st_mode) == 0o644
        os.chmod(p, 0o600)
        atomic_write_text(p, "y")
        assert stat.S_IMODE(p.stat().st_mode) == 0o600
    finally:
        os.umask(umask)


def test_relative_path_in_the_working_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    atomic_write_text("plain.txt", "ok")
    assert (tmp_path / "plain.txt").read_text() == "ok"
