"""`ttb simulate` command line."""

import json
import subprocess
import sys

import pytest

from ttb_env.cli import SIMULATE_KEYS, main

REQUIRED = ["speed", "dt", "dofs", "bridge_midspan_displacement_max", "bridge_midspan_moment_max",
            "rail_midspan_displacement_max", "rail_relative_midspan_displacement_max",
            "first_car_body_acceleration_max", "static_bridge_midspan_displacement_max",
            "static_bridge_midspan_moment_max", "dmf_displacement", "dmf_moment", "wall_time_s", "physics",
            "physics_fallback"]


def test_simulate_writes_json_with_required_keys(tmp_path):
    out = tmp_path / "out.json"
    assert main(["simulate", "--preset", "paper-car", "--speed", "40", "--mb", "4", "--mr", "6",
                 "--dt", "1e-3", "--kf", "2e8", "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    assert set(REQUIRED) <= set(d)
    assert d["speed"] == 40 and d["dofs"] == 4 + 6 + 5 * 2 and d["dt"] == 1e-3
    assert d["dmf_displacement"] == pytest.approx(
        d["bridge_midspan_displacement_max"] / d["static_bridge_midspan_displacement_max"])
    assert [p.name for p in tmp_path.iterdir()] == ["out.json"]   # written atomically: no temporary file left


def test_simulate_stdout_and_help_document_every_key():
    r = subprocess.run([sys.executable, "-m", "ttb_env.cli", "simulate", "--speed", "30", "--mr", "4",
                        "--json", "-"], capture_output=True, text=True, check=True)
    d = json.loads(r.stdout)
    assert d["first_car_body_acceleration_max"] > 0
    h = subprocess.run([sys.executable, "-m", "ttb_env.cli", "simulate", "--help"], capture_output=True,
                       text=True, check=True).stdout
    for k in REQUIRED:
        assert k in h and k in SIMULATE_KEYS


def test_simulate_exact_selects_the_exact_physics_with_the_same_peaks(tmp_path):
    """Default: the fast physics; ``--exact``: the step-by-step CMSSolver; the peaks agree to 1e-6."""
    out = {}
    for flag in ([], ["--exact"]):
        path = tmp_path / f"out{len(flag)}.json"
        assert main(["simulate", "--preset", "paper-car", "--speed", "80", "--mr", "4", "--window", "bridge",
                     "--json", str(path)] + flag) == 0
        out[bool(flag)] = json.loads(path.read_text())
    fast, exact = out[False], out[True]
    assert fast["physics"] == "fast" and exact["physics"] == "exact"
    assert fast["physics_fallback"] is None and exact["physics_fallback"] is None
    for k, v in exact.items():
        if isinstance(v, float) and k != "wall_time_s":
            assert fast[k] == pytest.approx(v, rel=1e-6), k
    assert "--exact" in subprocess.run([sys.executable, "-m", "ttb_env.cli", "simulate", "--help"],
                                       capture_output=True, text=True, check=True).stdout


def test_invalid_parameter_is_reported_not_traced(capsys):
    with pytest.raises(SystemExit) as e:
        main(["simulate", "--mb", "0"])
    assert e.value.code == 2
    assert "SolverParams.mb = 0" in capsys.readouterr().err


def test_every_subcommand_is_registered(capsys):
    """One module per subcommand (ttb_env/cli/), all on the ``ttb`` parser."""
    with pytest.raises(SystemExit) as e:
        main(["--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    for cmd in ("simulate", "bench", "converge", "reproduce", "study"):
        assert cmd in out


def test_user_errors_are_one_line_with_status_2(tmp_path, capsys):
    """A speed beyond the physical bound (ttb_env.params), a --json file in a missing folder (named, not
    the temporary file), a bad policy for ttb bench, output folders that are files: one line on stderr,
    exit status 2, before any work (run in this process, as ``ttb``'s ``main``: the same code path as the
    command; ``python -m ttb_env.cli`` itself: test_simulate_stdout_and_help_document_every_key)."""
    (tmp_path / "f").write_text("a file")
    for argv, names in ((["simulate", "--speed", "1e7"], ["speed", "300"]),
                        (["simulate", "--speed", "30", "--json", tmp_path / "no" / "out.json"],
                         ["--json", str(tmp_path / "no" / "out.json")]),
                        (["bench", "--suite", "smoke", "--policy", "passive", "--policy", tmp_path / "x.zip",
                          "--out", tmp_path / "b", "--n-jobs", "1"], ["policy", "x.zip"]),
                        (["bench", "--suite", "smoke", "--policy", "passive", "--n-jobs", "0"], ["--n-jobs"]),
                        # an --out that is a file: refused before the policies are loaded (the bad one not named)
                        (["bench", "--suite", "smoke", "--policy", tmp_path / "x.zip", "--out", tmp_path / "f"],
                         ["--out", "is a file"]),
                        (["converge", "--quick", "--out", tmp_path / "f"], ["--out", "is a file"]),
                        (["converge", "--quick", "--out", tmp_path / "f" / "sub"], ["--out", "is a file, not a folder"]),
                        (["converge", "--quick", "--out", tmp_path / "c", "--cache", tmp_path], ["--cache", "folder"]),
                        (["reproduce", "--figure", "4", "--quick", "--out", tmp_path / "f"], ["--out", "is a file"])):
        with pytest.raises(SystemExit) as e:
            main([str(a) for a in argv])
        err = capsys.readouterr().err
        lines = err.strip().splitlines()
        assert e.value.code == 2 and len(lines) == 1 and lines[0].startswith("ttb: error: "), err
        assert all(n in lines[0] for n in names) and ".tmp" not in lines[0], lines[0]
    assert not (tmp_path / "b").exists() and not (tmp_path / "c").exists()
    assert (tmp_path / "f").read_text() == "a file"


def test_atomic_writer_names_the_target_not_the_temporary(tmp_path):
    from ttb_env.io import atomic_write_text

    with pytest.raises(FileNotFoundError) as e:
        atomic_write_text(tmp_path / "missing" / "out.json", "{}")
    assert e.value.filename == str(tmp_path / "missing" / "out.json") and ".tmp" not in str(e.value)
    (tmp_path / "dir.json").mkdir()
    with pytest.raises(OSError) as e:
        atomic_write_text(tmp_path / "dir.json", "{}")
    assert ".tmp" not in str(e.value) and "dir.json" in str(e.value)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dir.json"]
