"""Compiled environment interval: one control step of ``N`` envs in one numba call.

The vector environment's numpy path (:meth:`TrainTrackBridgeVectorEnv._step_core_numpy`)
costs ~150 small numpy calls per env step: mapping the commands to ``k, c``, rebuilding
the vehicle blocks, the solver steps, the ISO 2631 ``Wk`` filter, the running metrics,
the rewards and the observation.  At the sizes of these envs every call is dominated by
its overhead, so :func:`interval` does all of it in one compiled loop per env:

1. commands ``u`` -> ``k = k0 (1 + u (k_max/k0 - 1))`` (``u >= 0``) or ``k0 (1 + u (1 - k_min/k0))``
   (likewise ``c``) and, where they changed, the vehicle blocks of
   :meth:`~ttb_env.solver.batched.BatchedCMSSolver._build_train_blocks` (same formulas);
2. ``n_sub`` Newmark steps by :func:`ttb_env.kernels._nb_env_step`, each followed by the
   single env's per-sample bookkeeping (velocity estimates, ``Wk`` filter in direct form II
   transposed as ``scipy.signal.sosfilt``, records, sums, peaks, deck acceleration and
   displacement, smallest contact force), stopping at a non-finite state;
3. the reward terms, safety flags, episode end and the observation, as
   :meth:`TrainTrackBridgeEnv.step` defines them.

Arguments are packed (:class:`PackedArgs`): numba unboxes every array argument on each call
(~70 ns), which for the ~90 arrays of one interval cost more than the interval's own
bookkeeping, so the float64 arrays live in one arena, the int64 ones in another, the scalars in
a third, and the kernel takes views of them (``carray`` views on the arena's address: numba's
``reshape`` would cost ~50 ns a view); the few remaining arrays (bool, float32) are passed as they
are.  The arenas also hold the scratch of the interval and of the solver step, one row per chunk of
envs, so that a call allocates nothing.

Only available with numba; the numpy path stays the reference (tested equal).  The compiled
functions themselves live in :mod:`ttb_env.kernels` with the solver's (numba's cache checks only
the file a function is defined in, so every kernel that calls another must share its file).
"""

from __future__ import annotations

import math
import operator

import numpy as np

from ..kernels import (OUT_BAD_ACTION, OUT_FIELDS, PACKED_F, PACKED_I, PACKED_S, _interval_scratch_size,  # noqa: F401
                       _nb_blocks, _nb_inv, _nb_sos_absmax,
                       interval, interval_parallel, interval_start)

#: Alignment of every packed array [elements of 8 bytes]: 64 bytes, a cache line.
_ALIGN = 8


def num_threads() -> int:
    """numba's thread count (1 without numba)."""
    try:
        import numba

        return int(numba.get_num_threads())
    except ImportError:  # pragma: no cover
        return 1


def config_vector(env_cfg: dict, proto, consts) -> np.ndarray:
    """The ``cfg`` array of :func:`interval` from an env configuration and its prototype env."""
    A_SCALE, RATE_SCALE, SPEED_SCALE, VEL_HP_HZ, VEL_SCALE = consts
    return np.array([proto.k_range[0], proto.k_range[1], proto.c_range[0], proto.c_range[1],
                     env_cfg["stroke_limit"], env_cfg["a_ref"], env_cfg["w_pitch"], env_cfg["w_stroke"],
                     env_cfg["w_effort"], env_cfg["safety_stroke_factor"], env_cfg["safety_penalty"],
                     1.0 if env_cfg["reward_weighting"] == "Wk" else 0.0, proto.L_pivot, proto.x_end_last,
                     1.0 if env_cfg["velocity_estimates"] else 0.0, 1.0 if env_cfg["full_state"] else 0.0,
                     2.0 * math.pi * VEL_HP_HZ, A_SCALE, RATE_SCALE, SPEED_SCALE, VEL_SCALE], float)


class PackedArgs:
    """The arguments of :func:`interval` after ``active, act`` as a few flat arrays.

    ``spec``: ``{name: value}`` with every name of ``PACKED_F``, ``PACKED_I``, ``PACKED_S`` and
    ``irract``, ``u_now``, ``obs``; a value is the argument itself (a constant) or a reference
    ``(owner, key)`` (an attribute of an object or an item of a dict) to state that Python code
    also reads and writes.  Packing copies every array into its arena and rebinds each referenced
    attribute to its view of the arena, so that both sides see one memory.  :meth:`valid` says
    whether every reference still points at its view (a reset may have rebound one, e.g. grown a
    table); if not, pack again.
    """

    def __init__(self, spec: dict):
        self._views = []   # (owner, key, view) of the referenced arrays
        self._checks = None  # their look-ups grouped by owner (built by valid())
        arenas = []
        for names, dtype in ((PACKED_F, np.float64), (PACKED_I, np.int64)):
            vals = [self._get(spec[n]) for n in names]
            for n, v in zip(names, vals):
                if not (isinstance(v, np.ndarray) and v.dtype == dtype and 1 <= v.ndim <= 4):
                    raise TypeError(f"packed argument {n!r}: expected a {np.dtype(dtype)} array of 1-4 "
                                    f"dimensions, got {type(v).__name__} {getattr(v, 'dtype', '')}")
            sizes = [v.size for v in vals]
            offs = np.cumsum([0] + [-(-sz // _ALIGN) * _ALIGN for sz in sizes])
            arena = np.zeros(int(offs[-1]) + _ALIGN, dtype)
            layout = np.ones((len(vals), 5), np.int64)
            for k, (n, v) in enumerate(zip(names, vals)):
                o = int(offs[k])
                view = arena[o:o + v.size].reshape(v.shape)
                view[...] = v
                layout[k, 0] = o
                layout[k, 1:1 + v.ndim] = v.shape
                ref = spec[n]
                if self._is_ref(ref):
                    self._set(ref, view)
                    self._views.append((ref[0], ref[1], view))
            arenas += [arena, layout]
        self.F, self.LF, self.I, self.LI = arenas
        self.S = np.array([float(self._get(spec[n])) for n in PACKED_S])
        self._extra = [spec[n] for n in ("irract", "u_now", "obs")]
        for n, v in zip(("irract", "u_now", "obs"), map(self._get, self._extra)):
            if not (isinstance(v, np.ndarray) and v.flags.c_contiguous):
                raise TypeError(f"argument {n!r} must be a C-contiguous array")

    @staticmethod
    def _is_ref(value):
        """Whether a spec value is an ``(owner, key)`` reference (not the argument itself)."""
        return isinstance(value, tuple) and len(value) == 2 and not isinstance(value[0], np.ndarray)

    @staticmethod
    def _get(ref):
        if PackedArgs._is_ref(ref):
            owner, key = ref
            return owner[key] if isinstance(owner, dict) else getattr(owner, key)
        return ref

    @staticmethod
    def _set(ref, value):
        owner, key = ref
        if isinstance(owner, dict):
            owner[key] = value
        else:
            setattr(owner, key, value)

    def valid(self) -> bool:
        """Whether every referenced attribute still is its arena view (and the pass-through arrays C-contiguous)."""
        if self._checks is None:  # one attrgetter / itemgetter per owner: the look-ups in C (~1 us, not ~13)
            groups = {}
            for owner, key, view in self._views:
                groups.setdefault(id(owner), (owner, [], []))
                groups[id(owner)][1].append(key)
                groups[id(owner)][2].append(view)
            self._checks = [(owner, (operator.itemgetter if isinstance(owner, dict) else operator.attrgetter)(*keys),
                             len(keys) == 1, views) for owner, keys, views in groups.values()]
        for owner, get, single, views in self._checks:
            got = get(owner)
            if not all(map(operator.is_, (got,) if single else got, views)):
                return False
        return all(self._get(r).flags.c_contiguous for r in self._extra)

    def args(self) -> tuple:
        """``(irract, u_now, obs, F, LF, I, LI, S)``: :func:`interval`'s arguments after ``active, act``."""
        irract, u_now, obs = (self._get(r) for r in self._extra)
        return irract, u_now, obs, self.F, self.LF, self.I, self.LI, self.S
