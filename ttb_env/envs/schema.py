"""The schema of the environment's transition: one definition of its arrays by name.

The compiled transition (:mod:`ttb_env.envs.transition`) works on three **groups** of named
arrays, each packed into one float64 and one int64 buffer plus a vector of scalars
(:class:`Arena`), so that a compiled call unboxes a few buffers instead of ~90 arrays:

======== ================================================================== =================
group    what                                                               owned by
======== ================================================================== =================
``ENV``  the env's own state: filter, velocity estimates, sums, peaks,      the core
         records, counters, outputs (``out``; the reported settings
         ``sinfo``), configuration, its scratch, the reward's own filter
         (``Wb``), wheel loads, bump-stop contacts, the episode's track
         survey (``tp_tab``: the track preview's table)
``PHYS`` what the bookkeeping reads from the physics and the actuation      the batched solver
         writes: state ``q, q', q''``, time, axle state and contact forces,  (the vehicle's
         suspension settings ``k, c``, their targets, the bump-stop forces  fields: the core)
         ``f_el`` and the vehicle's element geometry and stops
``FAST`` the tabulated fast step's own data (shape tables, track maps,      the batched solver
         vehicle blocks, irregularity splines, initial-state maps; on a
         line the ring, the span types' ``psi`` tables and the arrow
         blocks of every configuration, ``L*``)
======== ================================================================== =================

The field names below are the one definition: Python reads them as attributes of an
:class:`Arena` (``arena.q``), compiled code as the ``IntEnum`` members of :data:`EF`, :data:`EI`,
... (``_v2(P, PF.q)``: the view of field ``q`` of group ``P``).
"""

from __future__ import annotations

import operator
from enum import IntEnum

import numpy as np

from ..jit import numba  # noqa: F401  (a kernel file: its constants are compiled into the kernels)
from .observation import INFO_KEYS

ENV_F = ("cfg", "rows_b", "sos", "fz", "v_est", "sum_az2", "sum_aw2", "peak_az", "bridge_acc_peak",
         "bridge_disp_peak", "min_contact", "max_stroke", "effort_sum", "rec_az", "rec_deck", "out", "scratch",
         "span_x", "sos_r", "fz_r", "q0", "min_q_ratio", "bump_peak", "pv_buf", "pv_D", "pv_x", "sinfo",
         "tp_tab", "tp_d", "tp_x")
ENV_I = ("ctrl_idx", "iz", "ip", "elapsed", "n_clipped", "rec_i", "n_tot", "bump_on", "bump_n", "pv_n", "pv_dof")
ENV_S = ("n_sub",)
PHYS_F = ("q", "qd", "qdd", "speed", "x0", "t_start", "d", "cout", "xout", "k", "c", "k0", "c0", "B", "delta_s",
          "k_cmd", "c_cmd", "f_el", "bs_s0", "bs_k", "bs_dp")
PHYS_I = ("step_index", "line_cfg")
PHYS_S = ("dt",)
FAST_F = ("a", "D", "Zn", "tx", "th", "T_M", "T_C", "TR", "AR", "BB", "RR", "Mi", "m_a", "Kii", "Kia", "Kaa", "Cii",
          "Cia", "Caa", "fi0", "fa0", "Aii_inv", "R", "RAi", "Wg", "Wgd", "irrC", "irrxb", "irrx0", "irrh", "f0",
          "dummy3", "smm", "smv", "fscratch", "rk", "ramp_", "sxs", "Dpsi", "px", "ph", "pseg", "LAR", "LBB", "LRR",
          "LEZ", "dummy2")
FAST_I = ("irrn", "pending", "iscratch", "rsin", "stype", "scol", "cj0", "cj1", "cmb", "cmap", "ccol")
FAST_S = ("ramp", "wlo", "whi", "l0", "lb", "hL", "hB", "nL", "nBr", "direct", "arrow", "P")

#: the ``cfg`` vector of the env group: reward, safety and observation constants
CFG = ("k_lo", "k_hi", "c_lo", "c_hi", "stroke_limit", "a_ref", "w_pitch", "w_stroke", "w_effort",
       "safety_stroke_factor", "safety_penalty", "weighted", "L_pivot", "x_end_last", "vel_estimates",
       "full_state", "vel_hp_c", "A_SCALE", "RATE_SCALE", "SPEED_SCALE", "VEL_SCALE", "line_info", "LINE_SCALE",
       "disp_row0", "disp_stride", "actuator_lag", "tau_k", "tau_c", "rate_k", "rate_c", "bump_stops", "preview", "PREVIEW_SCALE",
       "track_preview", "TRACK_SCALE", "tp_x0", "tp_h")

#: columns of the env group's ``out`` (N, len(OUT)): the values of the step's ``info`` in the order of
#: :data:`~ttb_env.envs.observation.INFO_KEYS` (an env's info is ``zip(INFO_KEYS, out[e])``), then the step's
#: reward, its flags, its clipped count and whether a command was not finite
OUT = INFO_KEYS + ("reward", "safety_violation", "lift_off", "over_stroke", "done", "clipped", "bad_action")


#: the fields that hold one env's state (what a snapshot, :mod:`ttb_env.envs.snapshot`, copies), each with the axis
#: that indexes the envs: env ``e``'s block is entries ``e w .. (e + 1) w`` along it, ``w = shape[axis] // N``
#: (one entry for most; the Wk and Wb filter states ``fz``, ``fz_r`` hold ``2 Nv`` columns per env).  The other
#: fields are the task's constants, the episode's tables (:data:`EPISODE_FIELDS`), the records
#: (:data:`RECORD_FIELDS`) or scratch.
STATE_AXES = {
    **dict.fromkeys(("v_est", "sum_az2", "sum_aw2", "peak_az", "bridge_acc_peak", "bridge_disp_peak", "min_contact",
                     "max_stroke", "effort_sum", "out", "min_q_ratio", "bump_peak", "pv_buf", "sinfo", "elapsed",
                     "n_clipped", "rec_i", "n_tot", "bump_on", "bump_n", "pv_n"), 0),
    "fz": 1, "fz_r": 1,
    **dict.fromkeys(("q", "qd", "qdd", "speed", "x0", "t_start", "k", "c", "k_cmd", "c_cmd", "f_el", "step_index",
                     "line_cfg"), 0),
    "cout": 1, "xout": 1,
    **dict.fromkeys(("Kii", "Kia", "Kaa", "Cii", "Cia", "Caa", "fi0", "fa0", "Aii_inv", "R", "RAi", "Wg", "Wgd",
                     "pending"), 0),
}
#: an episode's tables, set at its reset and read only until the next (the irregularity splines, the track
#: survey of the track preview; env axis 0)
EPISODE_FIELDS = ("irrC", "irrxb", "irrx0", "irrh", "irrn", "tp_tab")
#: the episode's records (env axis 0, time axis 1; filled up to ``rec_i``): what the end-of-episode metrics read
RECORD_FIELDS = ("rec_az", "rec_deck")


GROUPS = {"env": (ENV_F, ENV_I, ENV_S), "phys": (PHYS_F, PHYS_I, PHYS_S), "fast": (FAST_F, FAST_I, FAST_S)}
#: the groups in their order in an arena
ORDER = ("env", "phys", "fast")


def _enum(name, group, kind):
    """Field numbers of one kind (0: float, 1: int, 2: scalar) of a group: after those of the groups before it."""
    start = sum(len(GROUPS[g][kind]) for g in ORDER[:ORDER.index(group)])
    return IntEnum(name, GROUPS[group][kind], start=start)


EF, EI, ES = _enum("EF", "env", 0), _enum("EI", "env", 1), _enum("ES", "env", 2)
PF, PI, PS = _enum("PF", "phys", 0), _enum("PI", "phys", 1), _enum("PS", "phys", 2)
FF, FI, FS = _enum("FF", "fast", 0), _enum("FI", "fast", 1), _enum("FS", "fast", 2)
C = IntEnum("C", CFG, start=0)
O = IntEnum("O", OUT, start=0)  # noqa: E741

#: alignment of every packed array [elements of 8 bytes]: 64 bytes, a cache line
_ALIGN = 8


class Arena:
    """The arrays of the groups ``groups`` (the first of :data:`ORDER`) in one float64 and one int64 buffer,
    and their scalars.

    ``values``: ``{name: value}`` for every field of the groups; a value is the array (or scalar)
    itself, or a reference ``(owner, attribute)`` (``(dict, key)``: its item) to an array that other code also
    reads and writes (e.g. the batched solver's state): packing copies each array into the buffer and rebinds a
    referenced attribute to its view, so that both sides see one memory.  Fields are read by name
    (``arena.q``: the view); :meth:`valid` says whether every reference still is its view (a reset
    may rebind one, e.g. grow a table; then pack again).  ``packed`` is what compiled code takes:
    ``(F, LF, I, LI, S)`` with ``LF[k] = (offset, shape...)`` of float field ``k`` (numbered by the enums
    above: one arena, five plain arrays, so that a compiled call dispatches on arrays only).  Every field lies
    inside its buffer by construction: the compiled views of the fields (:mod:`ttb_env.solver.dense`) do not
    check it again.
    """

    def __init__(self, groups, values: dict):
        groups = tuple(groups)
        if groups != ORDER[:len(groups)] or not groups:
            raise ValueError(f"arena groups = {groups!r} are invalid: valid are the first groups of {ORDER}")
        names_f, names_i, names_s = (sum((GROUPS[g][kind] for g in groups), ()) for kind in range(3))
        self.groups = groups
        missing = set(names_f + names_i + names_s) - set(values)
        if missing:
            raise KeyError(f"arena {groups!r}: missing fields {sorted(missing)}")
        self._views, self._refs = {}, []
        bufs = []
        for names, dtype in ((names_f, np.float64), (names_i, np.int64)):
            vals = [_get(values[n]) for n in names]
            for n, v in zip(names, vals):
                if not (isinstance(v, np.ndarray) and v.dtype == dtype and 1 <= v.ndim <= 4):
                    raise TypeError(f"arena field {n!r}: expected a {np.dtype(dtype)} array of 1-4 "
                                    f"dimensions, got {type(v).__name__} {getattr(v, 'dtype', '')}")
            offs = np.cumsum([0] + [-(-v.size // _ALIGN) * _ALIGN for v in vals])
            buf = np.zeros(int(offs[-1]) + _ALIGN, dtype)
            layout = np.ones((len(vals), 5), np.int64)
            for k, (n, v) in enumerate(zip(names, vals)):
                o = int(offs[k])
                view = buf[o:o + v.size].reshape(v.shape)
                view[...] = v
                layout[k, 0] = o
                layout[k, 1:1 + v.ndim] = v.shape
                self._views[n] = view
                if _is_ref(values[n]):
                    _set(values[n], view)
                    self._refs.append((values[n][0], values[n][1], view))
            bufs += [buf, layout]
        S = np.array([float(_get(values[n])) for n in names_s])
        self._views.update(zip(names_s, S))
        self.packed = tuple(bufs) + (S,)
        self._checks = None

    def __getattr__(self, name):
        try:
            return self.__dict__["_views"][name]
        except KeyError:
            raise AttributeError(f"arena has no field {name!r}") from None

    def valid(self) -> bool:
        """Whether every referenced attribute still is its view."""
        if self._checks is None:  # one attrgetter (itemgetter of a dict) per owner: the look-ups in C
            groups = {}
            for owner, key, view in self._refs:
                groups.setdefault(id(owner), (owner, [], []))
                groups[id(owner)][1].append(key)
                groups[id(owner)][2].append(view)
            self._checks = [(owner, (operator.itemgetter if isinstance(owner, dict) else operator.attrgetter)(*keys),
                             len(keys) == 1, views) for owner, keys, views in groups.values()]
        for owner, get, single, views in self._checks:
            got = get(owner)
            if not all(map(operator.is_, (got,) if single else got, views)):
                return False
        return True


def _is_ref(value):
    return isinstance(value, tuple) and len(value) == 2 and isinstance(value[1], str)


def _get(value):
    """The value of a field: itself, or the array a reference ``(owner, key)`` names (an attribute; a dict's item)."""
    if not _is_ref(value):
        return value
    owner, key = value
    return owner[key] if isinstance(owner, dict) else getattr(owner, key)


def _set(ref, value):
    owner, key = ref
    if isinstance(owner, dict):
        owner[key] = value
    else:
        setattr(owner, key, value)
