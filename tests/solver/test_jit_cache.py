"""The on-disk kernel cache of :mod:`ttb_env.jit` stays valid across a call chain spanning files.

numba's own ``cache=True`` stamps a cached function with its own source file only (numba issue
#1833): a cached caller keeps the compiled code of a callee from another file after that file is
edited.  Here a throw-away package (a caller in one file, its callee in another, plus the same
pair under plain ``numba.njit(cache=True)``) is built in a temporary directory and run in fresh
processes: compile, load from cache, edit the callee's constant, run again.  With
:func:`ttb_env.jit.jit` the result changes; with plain numba it stays stale (numba 0.68.1).
"""

from __future__ import annotations

import importlib
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

pytest.importorskip("numba")

REPO = Path(__file__).resolve().parents[2]

CALLEE = """\
from ttb_env.jit import jit

C = {c}


@jit()
def value(x):
    return x + C
"""

CALLER = """\
from ttb_env.jit import jit, prange

from .callee import value


@jit()
def run(x):
    return 2.0 * value(x)


@jit(parallel=True)
def prun(n):
    s = 0.0
    for i in prange(n):
        s += value(float(i))
    return s
"""

PLAIN_CALLEE = """\
import numba

C = {c}


@numba.njit(cache=True)
def value(x):
    return x + C
"""

PLAIN_CALLER = """\
import numba

from .plain_callee import value


@numba.njit(cache=True)
def run(x):
    return 2.0 * value(x)
"""

# a file of the package that cannot hold kernels (no jit/numba import): edits to it keep the cache
NOTES = '"""Notes."""\n\nTEXT = {text!r}\n'

# ttb_env's __init__ imports the whole package (gymnasium, the solvers: ~2 s a process); the probe
# binds the name ``ttb_env`` to the bare package directory instead, so that ``from ttb_env.jit
# import jit`` loads ttb_env/jit.py alone, exactly as the package itself would use it.
PROBE = """\
import json, sys, time, types
sys.modules["ttb_env"] = types.ModuleType("ttb_env")
sys.modules["ttb_env"].__path__ = [%r]
from tpkg import caller, plain_caller
out = {}
for name, f, args in (("run", caller.run, (1.0,)), ("prun", caller.prun, (4,)), ("plain", plain_caller.run, (1.0,))):
    t = time.perf_counter()
    r = f(*args)
    out[name] = dict(result=r, hits=sum(f.stats.cache_hits.values()), misses=sum(f.stats.cache_misses.values()),
                     seconds=time.perf_counter() - t)
print(json.dumps(out))
""" % str(REPO / "ttb_env")


def _write_package(base: Path, c: float) -> Path:
    pkg = base / "tpkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "callee.py").write_text(CALLEE.format(c=c))
    (pkg / "caller.py").write_text(CALLER)
    (pkg / "plain_callee.py").write_text(PLAIN_CALLEE.format(c=c))
    (pkg / "plain_caller.py").write_text(PLAIN_CALLER)
    (pkg / "notes.py").write_text(NOTES.format(text="first"))
    return pkg


def _run_probe(base: Path, code: str, **env_vars) -> dict:
    """The JSON that ``code`` prints last, run in a fresh interpreter in ``base`` (no NUMBA_* variable of ours;
    ``env_vars`` added)."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_")}
    env.update(PYTHONPATH=os.pathsep.join([str(base), str(REPO)]), PYTHONDONTWRITEBYTECODE="1",
               OPENBLAS_NUM_THREADS="1", **env_vars)
    res = subprocess.run([sys.executable, "-c", code], cwd=base, env=env, capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 0, res.stderr
    return json.loads(res.stdout.strip().splitlines()[-1])


def _probe(base: Path) -> dict:
    return _run_probe(base, PROBE, XDG_CACHE_HOME=str(base / "xdg"))


@pytest.fixture(scope="module")
def scenario(tmp_path_factory):
    """The four fresh processes: cold, warm, after editing the callees' constant, after editing notes.py."""
    base = tmp_path_factory.mktemp("jitcache")
    pkg = _write_package(base, 1.0)
    runs = {"cold": _probe(base), "warm": _probe(base)}
    # the edits also change the files' sizes (and bytecode is not written), so no stale .pyc either
    (pkg / "callee.py").write_text(CALLEE.format(c=10.0))
    (pkg / "plain_callee.py").write_text(PLAIN_CALLEE.format(c=10.0))
    runs["edited"] = _probe(base)
    (pkg / "notes.py").write_text(NOTES.format(text="second, longer"))
    runs["notes"] = _probe(base)
    return pkg, runs


def test_cache_follows_callee_in_another_file(scenario):
    pkg, runs = scenario
    cold, warm, edited, notes = runs["cold"], runs["warm"], runs["edited"], runs["notes"]
    # C = 1: run(1) = 2 (1 + 1) = 4, prun(4) = sum(i + 1, i < 4) = 10
    for r in (cold, warm):
        assert r["run"]["result"] == 4.0 and r["prun"]["result"] == 10.0
    assert cold["run"]["misses"] == 1 and cold["run"]["hits"] == 0
    assert cold["prun"]["misses"] == 1 and cold["prun"]["hits"] == 0
    assert warm["run"]["hits"] == 1 and warm["run"]["misses"] == 0
    assert warm["prun"]["hits"] == 1 and warm["prun"]["misses"] == 0
    # the callee's file changed (C = 10): the callers, whose files did not, are recompiled
    assert edited["run"]["result"] == 22.0 and edited["run"]["misses"] == 1
    assert edited["prun"]["result"] == 46.0 and edited["prun"]["misses"] == 1
    # an edit to a file without kernels keeps the (re-written) cache
    assert notes["run"]["result"] == 22.0 and notes["run"]["hits"] == 1
    assert notes["prun"]["result"] == 46.0 and notes["prun"]["hits"] == 1
    # where numba puts it without NUMBA_CACHE_DIR: the package's __pycache__
    assert list((pkg / "__pycache__").glob("caller.run-*.nbi"))
    assert list((pkg / "__pycache__").glob("caller.prun-*.nbi"))


def test_plain_numba_cache_is_stale(scenario):
    """Documents numba's behaviour (issue #1833) that ttb_env.jit exists to avoid."""
    _, runs = scenario
    assert runs["cold"]["plain"]["result"] == 4.0 and runs["warm"]["plain"]["hits"] == 1
    if runs["edited"]["plain"]["result"] != 4.0:
        pytest.skip("this numba re-validates cached callers after a callee's file is edited (#1833 fixed)")
    # the caller was loaded from the cache with the old callee inside: 4 instead of 22
    assert runs["edited"]["plain"]["hits"] == 1


# --------------------------------------------------------------------------- in process, no compiling


def _import_package(base: Path, monkeypatch, name: str):
    monkeypatch.syspath_prepend(str(base))
    for m in [m for m in sys.modules if m == name or m.startswith(name + ".")]:
        monkeypatch.delitem(sys.modules, m)
    return importlib.import_module(name)


def test_kernel_files_and_stamp(tmp_path):
    from ttb_env import jit as J

    pkg = tmp_path / "tpkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "sub").mkdir()
    (pkg / "sub" / "__init__.py").write_text("")
    (pkg / "sub" / "k.py").write_text("from ..jit_like import x\nfrom ...ttb_env.jit import jit\n")
    (pkg / "a.py").write_text("    import numba as _numba\n")
    (pkg / "b.py").write_text("from ttb_env import jit, prange\n")
    (pkg / "notes.py").write_text("# jit numba\nfrom .jit_like import jitter\n")
    assert J.package_root(pkg / "sub" / "k.py") == str(pkg)
    assert J.kernel_files(pkg) == sorted(str(p) for p in (pkg / "sub" / "k.py", pkg / "a.py", pkg / "b.py"))
    digest = J._tree_digest.__wrapped__  # uncached (the cached one is computed once per process)
    s = digest(str(pkg))
    (pkg / "notes.py").write_text("# edited\n")
    assert digest(str(pkg)) == s
    (pkg / "a.py").write_text("import numba\n")
    assert digest(str(pkg)) != s
    # the real package: its kernel files and this module itself
    files = J.kernel_files(J.package_root(J.__file__))
    assert J.__file__ in files


def test_cache_locations(tmp_path, monkeypatch):
    """NUMBA_CACHE_DIR first, else the package's __pycache__, else (not writable) numba's user-wide directory."""
    from numba.core import config

    from ttb_env import jit as J

    pkg = tmp_path / "lpkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "k.py").write_text(textwrap.dedent("""\
        from ttb_env.jit import jit

        @jit()
        def f(x):
            return x
        """))
    monkeypatch.setattr(config, "CACHE_DIR", "")
    mod = _import_package(tmp_path, monkeypatch, "lpkg.k")
    assert mod.f._cache.cache_path == str(pkg / "__pycache__")
    assert mod.f._cache._cache_file._source_stamp == J.source_stamp(pkg / "k.py")

    monkeypatch.setattr(config, "CACHE_DIR", str(tmp_path / "nbcache"))
    mod = _import_package(tmp_path, monkeypatch, "lpkg.k")
    assert Path(mod.f._cache.cache_path).parent == tmp_path / "nbcache"

    # read-only install: __pycache__ cannot be created (a file is in its way, which even root cannot bypass)
    monkeypatch.setattr(config, "CACHE_DIR", "")
    for p in (pkg / "__pycache__").iterdir():
        p.unlink()
    (pkg / "__pycache__").rmdir()
    (pkg / "__pycache__").write_text("")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    mod = _import_package(tmp_path, monkeypatch, "lpkg.k")
    assert Path(mod.f._cache.cache_path).is_relative_to(tmp_path / "xdg" / "numba")
    assert isinstance(mod.f._cache, J._PackageFunctionCache)


# --------------------------------------------------------------------------- a corrupt cache (issue 34, point 7)

CORRUPT_PROBE = """\
import json, sys, types, warnings
sys.modules["ttb_env"] = types.ModuleType("ttb_env")
sys.modules["ttb_env"].__path__ = [%r]
from tpkg import callee
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    r = callee.value(1.0)
print(json.dumps(dict(result=r, hits=sum(callee.value.stats.cache_hits.values()),
                      misses=sum(callee.value.stats.cache_misses.values()),
                      warnings=[str(w.message) for w in caught])))
""" % str(REPO / "ttb_env")


def _corrupt_probe(base: Path) -> dict:
    return _run_probe(base, CORRUPT_PROBE, NUMBA_CACHE_DIR=str(base / "cache"))


@pytest.mark.parametrize("suffix", [".nbc", ".nbi"])
def test_truncated_cache_file_is_dropped_and_compiled_again(tmp_path, suffix):
    """A cache file cut short (a kill while numba wrote it, a full disk) gives no UnpicklingError: the
    kernel is compiled again, with a warning naming it, and the next process loads the new entry."""
    pkg = tmp_path / "tpkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "callee.py").write_text(CALLEE.format(c=1.0))
    cold = _corrupt_probe(tmp_path)
    assert (cold["result"], cold["hits"], cold["misses"], cold["warnings"]) == (2.0, 0, 1, [])
    files = list((tmp_path / "cache").rglob(f"callee.value-*{suffix}"))
    assert len(files) == 1
    files[0].write_bytes(files[0].read_bytes()[: files[0].stat().st_size // 2])
    again = _corrupt_probe(tmp_path)
    assert again["result"] == 2.0 and again["misses"] == 1 and again["hits"] == 0
    assert len(again["warnings"]) == 1 and "cache of 'value'" in again["warnings"][0]
    assert "is corrupt" in again["warnings"][0] and "compiling again" in again["warnings"][0]
    warm = _corrupt_probe(tmp_path)
    assert (warm["result"], warm["hits"], warm["misses"], warm["warnings"]) == (2.0, 1, 0, [])
