"""The project's one place for numba: the kernel decorator and its on-disk cache.

Kernels are written as::

    from ..jit import jit, prange

    @jit()                      # or jit(parallel=True), jit(inline="always"), jit(contract=False)
    def kernel(...):
        ...

:func:`jit` is ``numba.njit(nogil=True, fastmath=FASTMATH, ...)`` with an on-disk cache whose
validity covers the whole call chain, not just one file.

Why a custom cache
------------------
numba's own ``cache=True`` stamps a cached function with the hash of *its own* source file
only (numba issue #1833, still so in numba 0.68): a kernel cached in file A that calls a
kernel in file B embeds B's compiled code, and keeps using that stale copy after B is edited,
because A's file did not change.  (``tests/solver/test_jit_cache.py`` shows it happening.)

Here every function compiled by :func:`jit` is stamped instead with

    (sha256 of its own file,  digest of all *kernel files* of its package)

where the package is the outermost directory above the function's file that still has an
``__init__.py`` (``ttb_env/`` for this project; ``root=`` overrides it), and its *kernel
files* are the ``.py`` files under it that have an import line naming ``jit`` or ``numba``
(``from ..jit import jit``, ``from ttb_env.jit import ...``, ``import numba``, ...), plus
this module (its compile options, e.g. :data:`FASTMATH`, change the code).  The digest
covers each such file's relative path and contents.  Editing any kernel file therefore
invalidates every cached kernel of the package at once (it cannot know which ones call into
the edited file; recompiling all is the safe answer), while edits to files that cannot hold
kernels (docs, the CLI, the environments' Python code) leave the cache warm: that is why only
kernel-using files are hashed rather than every ``.py`` of the package.

The digest is computed once per process, lazily (when the first kernel is decorated), from
the files on disk (a few hundred kB of text: about a millisecond).

Where the cache lives
---------------------
Where numba would put it, tried in numba's order: ``$NUMBA_CACHE_DIR/<dir>_<hash>/`` when
that variable is set; else the ``__pycache__`` next to the source file; else (read-only
install) numba's user-wide cache directory (``~/.cache/numba`` or ``$XDG_CACHE_HOME/numba``).
If none is writable the kernels still work, compiled in every process, with a warning.
File names are numba's (``<module>.<function>-<line>.py<XY>.nbi`` / ``.nbc``); a stale
index is overwritten in place on the next save, so edits do not make the cache grow.

Caveats
-------
* A module-level constant that a kernel reads is frozen into its compiled code.  If it is
  defined in a file with no ``jit``/``numba`` import line, edits to it are not seen; keep
  such constants in kernel files (or give their file such an import).
* A file edited *while* a process runs, after the digest was taken, is compiled from its new
  text but saved under the old digest; the next process (new digest) simply recompiles.
* Functions without a source file (``exec``, notebooks) get numba's own cache unchanged.

A corrupt cache
---------------
A cache file that cannot be read back (an ``.nbi`` / ``.nbc`` truncated by a kill or a full disk,
or garbled) is dropped: the kernel's index is emptied, the kernel compiled again and saved afresh,
with a ``NumbaWarning`` naming the file's kernel and the error (``tests/solver/test_jit_cache.py``).
"""

from __future__ import annotations

import functools
import hashlib
import inspect
import os
import re
import sys
import warnings

import numba
from numba.core import caching as _caching
from numba.core.dispatcher import Dispatcher as _Dispatcher

__all__ = ["FASTMATH", "jit", "prange", "numba", "kernel_files", "package_root", "source_stamp"]

#: LLVM fast-math flags of the compiled kernels: fused multiply-add contraction only (markedly faster
#: than strict IEEE here).  Not "reassoc": reassociated (vectorised) reductions were faster still,
#: but freshly compiled and cache-loaded code then summed in different orders, so results
#: differed at 1e-11 between processes depending on whether numba's cache was warm.  Not
#: "nnan"/"ninf": non-finite states must stay detectable.  Round-off level only against numpy
#: (tested to 1e-11).
FASTMATH = {"contract"}

prange = numba.prange


def jit(parallel=False, inline="never", contract=True, *, root=None):
    """The kernel decorator: ``numba.njit(nogil=True, fastmath=FASTMATH or False, parallel=..., inline=...)``
    cached on disk with a stamp covering every kernel file of the package (module docstring).

    ``root`` (a directory) replaces the automatically found package directory whose kernel files
    are hashed.
    """
    njit = numba.njit(cache=False, fastmath=FASTMATH if contract else False, parallel=parallel, nogil=True,
                      inline=inline)

    def decorate(func):
        disp = njit(func)
        if isinstance(disp, _Dispatcher):  # not when NUMBA_DISABLE_JIT=1 (then disp is func itself)
            disp._cache = _make_cache(disp.py_func, root)
        return disp

    return decorate


# --------------------------------------------------------------------------- the stamp

#: An import line naming ``jit`` or ``numba`` as a whole word: the mark of a kernel file.
_KERNEL_IMPORT = re.compile(rb"^[ \t]*(?:from|import)[ \t]+[^\n#]*\b(?:jit|numba)\b", re.MULTILINE)
_THIS_FILE = os.path.abspath(__file__)


def package_root(path):
    """The outermost directory above the file ``path`` that still has an ``__init__.py`` (the file
    itself when it is not inside a package)."""
    path = os.path.abspath(path)
    d = os.path.dirname(path)
    if not os.path.isfile(os.path.join(d, "__init__.py")):
        return path
    while os.path.isfile(os.path.join(os.path.dirname(d), "__init__.py")) and os.path.dirname(d) != d:
        d = os.path.dirname(d)
    return d


def _read(path):
    try:
        with open(path, "rb") as f:
            return f.read()
    except OSError:
        return None


def kernel_files(root):
    """The sorted absolute paths of the kernel files under ``root`` (a directory, or a single file)."""
    root = os.path.abspath(root)
    if os.path.isfile(root):
        return [root]
    out = []
    for d, dirs, files in os.walk(root):
        dirs[:] = sorted(x for x in dirs if not x.startswith((".", "__pycache__")))
        for name in files:
            if name.endswith(".py"):
                p = os.path.join(d, name)
                text = _read(p)
                if text is not None and _KERNEL_IMPORT.search(text):
                    out.append(p)
    return sorted(out)


@functools.lru_cache(maxsize=None)
def _tree_digest(root):
    h = hashlib.sha256()
    files = kernel_files(root)
    if _THIS_FILE not in files:
        files.append(_THIS_FILE)
    base = root if os.path.isdir(root) else os.path.dirname(root)
    for p in files:
        text = _read(p)
        h.update(os.path.relpath(p, base).encode("utf-8", "surrogateescape") + b"\0")
        h.update(hashlib.sha256(text).digest() if text is not None else b"unreadable")
    return h.hexdigest()


@functools.lru_cache(maxsize=None)
def _file_digest(path):
    text = _read(path)
    return hashlib.sha256(text).hexdigest() if text is not None else "unreadable"


def source_stamp(py_file, root=None):
    """The cache stamp of a kernel defined in ``py_file``: ``(its own digest, its package's digest)``,
    each computed once per process."""
    py_file = os.path.abspath(py_file)
    root = os.path.abspath(root) if root is not None else package_root(py_file)
    return _file_digest(py_file), _tree_digest(root)


# --------------------------------------------------------------------------- numba plumbing
#
# numba >= 0.61 dropped the leading underscores of these class names; both are accepted.

def _numba_class(*names):
    for n in names:
        c = getattr(_caching, n, None)
        if c is not None:
            return c
    raise ImportError(f"numba.core.caching has none of {names} (numba {numba.__version__})")


_UserProvided = _numba_class("UserProvidedCacheLocator", "_UserProvidedCacheLocator")
_InTree = _numba_class("InTreeCacheLocator", "_InTreeCacheLocator")
_UserWide = _numba_class("UserWideCacheLocator", "_UserWideCacheLocator")
_CompileResultCacheImpl = _numba_class("CompileResultCacheImpl")
_FunctionCache = _numba_class("FunctionCache")
_NullCache = _numba_class("NullCache")


class _PackageStampMixin:
    """Replaces a numba locator's one-file stamp by :func:`source_stamp` (``self._stamp_root``)."""

    _stamp_root = None

    def get_source_stamp(self):
        if getattr(sys, "frozen", False):
            return super().get_source_stamp()
        return source_stamp(self._py_file, self._stamp_root)


class _UserProvidedLocator(_PackageStampMixin, _UserProvided):
    """``$NUMBA_CACHE_DIR`` (numba's first choice)."""


class _InTreeLocator(_PackageStampMixin, _InTree):
    """The ``__pycache__`` next to the source file."""


class _UserWideLocator(_PackageStampMixin, _UserWide):
    """numba's user-wide cache directory (read-only installs)."""


class _NoLocator(Exception):
    pass


class _PackageCacheImpl(_CompileResultCacheImpl):
    """numba's CompileResult caching with the locators above (``NUMBA_CACHE_LOCATOR_CLASSES`` is not
    consulted: these functions need a package-wide stamp)."""

    _locator_classes = [_UserProvidedLocator, _InTreeLocator, _UserWideLocator]

    def __init__(self, py_func, root=None):  # numba's CacheImpl.__init__, with a fixed locator list
        self._lineno = py_func.__code__.co_firstlineno
        qualname = getattr(py_func, "__qualname__", py_func.__name__)
        source_path = inspect.getfile(py_func)
        for cls in self._locator_classes:
            locator = cls.from_function(py_func, source_path)
            if locator is not None:
                break
        else:
            raise _NoLocator(f"no writable cache directory for {qualname!r} of {source_path!r}")
        locator._stamp_root = root
        self._locator = locator
        modname = os.path.splitext(os.path.basename(source_path))[0]
        self._filename_base = self.get_filename_base(f"{modname}.{qualname}", getattr(sys, "abiflags", ""))


class _PackageFunctionCache(_FunctionCache):
    def __init__(self, py_func, root=None):
        self._impl_class = functools.partial(_PackageCacheImpl, root=root)
        super().__init__(py_func)

    def load_overload(self, sig, target_context):
        """numba's load; a cache entry that cannot be read back is dropped (None: compiled again)."""
        try:
            return super().load_overload(sig, target_context)
        except Exception as e:  # noqa: BLE001 - any unreadable entry (UnpicklingError, EOFError, ...) is dropped
            try:
                self._cache_file.flush()  # an empty index: the next save writes the entry afresh
            except OSError:
                pass
            reason = " ".join(f"{type(e).__name__}: {e}".split())[:200]
            warnings.warn(f"the numba cache of {self._py_func.__qualname__!r} in {self._cache_path!r} is corrupt ({reason}): "
                          f"dropped, compiling again", numba.core.errors.NumbaWarning, stacklevel=2)
            return None


def _make_cache(py_func, root):
    try:
        source = inspect.getfile(py_func)
    except TypeError:
        source = None
    if source is None or not os.path.isfile(source):
        return _FunctionCache(py_func)  # no file to hash: numba's own cache, as with cache=True
    try:
        return _PackageFunctionCache(py_func, root)
    except _NoLocator as e:
        warnings.warn(f"{e}: compiled in every process (set NUMBA_CACHE_DIR to cache it)",
                      numba.core.errors.NumbaWarning, stacklevel=3)
        return _NullCache()
