"""One passage of a study (:class:`Case`), its run (:func:`run_case`) and a parallel, cached batch of runs
(:func:`run_cases`), shared by ``ttb converge`` and ``ttb reproduce``; the model variants of the
figures (``no-bridge``, ``no-track``) are described in :mod:`ttb_env.studies`."""

from __future__ import annotations

import dataclasses
import os
import sys
import time
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from ..params import PRESETS, Scenario

KN = 1e3
NOBRIDGE_FACTOR = 1e6
NOTRACK_SCALE = 1e-4
NOTRACK_KF = 1e11
VARIANTS = ("coupled", "no-bridge", "no-track")
MAX_JOBS_DEFAULT = 2
STATIC_SPACING = 0.02  #: train-position spacing of the quasi-static response [m] (peak error ~1e-4 for mr = 128)


@dataclass(frozen=True)
class Case:
    """One passage to simulate (hashable: equal cases are run once and shared between figures).

    ``kf`` [N/m², both rails] ``None`` = the preset's; ``solver`` ``"cms"`` or ``"fe"``
    (``h`` is used by FE only, ``mb``/``mr`` by CMS only); ``history`` keeps the time
    histories of the mid-span and first-body outputs; ``static`` also computes the
    quasi-static response (for the DMFs, Eq. 33; costly for large ``mr``); ``physics`` that of
    :func:`ttb_env.solver.passage.simulate` for CMS, ``"fast"`` (default: equal to ``"exact"`` to ~1e-8
    relative) or ``"exact"`` (always ``"exact"`` for FE, which has one).
    """

    preset: str = "paper-sprung"
    speed: float = 20.0
    kf: float | None = None
    variant: str = "coupled"
    window: str = "rail"
    mb: int = 8
    mr: int = 8
    dt: float = 1e-3
    solver: str = "cms"
    h: float = 0.25
    history: bool = False
    static: bool = True
    physics: str = "fast"

    def __post_init__(self):
        if self.preset not in PRESETS:
            raise ValueError(f"Case.preset = {self.preset!r} is invalid: valid range is one of {sorted(PRESETS)}")
        if self.variant not in VARIANTS:
            raise ValueError(f"Case.variant = {self.variant!r} is invalid: valid range is one of {list(VARIANTS)}")
        if self.solver not in ("cms", "fe"):
            raise ValueError(f"Case.solver = {self.solver!r} is invalid: valid range is 'cms' or 'fe'")
        if self.physics not in ("fast", "exact"):
            raise ValueError(f"Case.physics = {self.physics!r} is invalid: valid range is 'fast' or 'exact'")
        if self.solver == "fe":  # mode counts mean nothing to FE: normalise so equal FE runs share a key
            object.__setattr__(self, "mb", 1)  # (mb = 1 also keeps the scenario's dt rule out of the way)
            object.__setattr__(self, "mr", 1)
            object.__setattr__(self, "physics", "exact")
        object.__setattr__(self, "speed", float(self.speed))
        object.__setattr__(self, "dt", float(self.dt))
        if self.kf is not None:
            object.__setattr__(self, "kf", float(self.kf))

    def scenario(self) -> Scenario:
        sc = PRESETS[self.preset](mb=self.mb, mr=self.mr, dt=self.dt, window=self.window)
        bridge, track = sc.bridge, sc.track
        if self.kf is not None:
            track = dataclasses.replace(track, kf=self.kf)
        if self.variant == "no-bridge":
            bridge = _numerical_device(bridge, E=bridge.E * NOBRIDGE_FACTOR, mass=bridge.mass * NOBRIDGE_FACTOR)
        elif self.variant == "no-track":
            track = _numerical_device(track, EI=track.EI * NOTRACK_SCALE, mass=track.mass * NOTRACK_SCALE,
                                      kf=NOTRACK_KF)
        return sc.replace(bridge=bridge, track=track, speed=self.speed)

    @property
    def cost(self) -> float:
        """Rough relative run time (for load balancing)."""
        sc = self.scenario()
        lb, l0 = sc.bridge.lb, sc.track.l0
        length = (lb if self.window == "bridge" else lb + 2 * l0) + sc.train.length
        steps = length / max(self.speed, 1e-3) / self.dt
        nB = self.mb + self.mr
        static = self.static * min(1.0, self.speed * self.dt / STATIC_SPACING)  # fraction of steps solved
        per = (1.0 + nB / 20.0 + (static * (nB / 30.0) ** 2) if self.solver == "cms"
               else 2.0 * 0.25 / self.h * (1.0 + static))
        return steps * per


def _numerical_device(params, **changes):
    """A copy of ``params`` with ``changes`` set past the physical bounds of :mod:`ttb_env.params`: the
    ``no-bridge`` variant's bridge (``E`` and mass x ``NOBRIDGE_FACTOR``) is a numerical device for a
    rigid base, not a structure, and would be refused as a value in wrong units (e.g. mass <= 1e7 kg/m);
    so is the ``no-track`` variant's rail (``EI``, mass x ``NOTRACK_SCALE``: below ``PLAUSIBLE``'s rails).
    The fields are positive and finite; every other check (frequencies, time step) still applies."""
    out = dataclasses.replace(params)
    for k, v in changes.items():
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"{type(params).__name__}.{k} = {v!r} is invalid: valid range is (0, inf)")
        object.__setattr__(out, k, float(v))
    return out


@lru_cache(maxsize=8)
def _track_model(bridge, track, mb, mr, n_quad):
    from ..physics.track import TrackBridgeModel

    return TrackBridgeModel(bridge, track, mb, mr, n_quad)


def run_case(case: Case) -> dict:
    """Simulate one case; return its peak outputs (and time histories if ``case.history``).

    Keys: ``ub_max``, ``Mb_max``, ``ur_max`` (mid-span bridge and rail displacement [m],
    moment [N m]), their static counterparts ``*_static_max`` and the DMFs ``dmf_u``,
    ``dmf_M``, ``dmf_ur`` (Eq. 33); ``urel_max`` (max |u_r − u_b| at mid-span [m]);
    ``acc_max`` (max |acceleration| of the first body of the first vehicle — the first
    sprung mass, or the first car body at its centre — over the whole run [m/s²]) and
    ``acc_bridge_max`` (the same while that body's centre is over the span);
    ``disp_max`` (max |displacement of that body from its static equilibrium on rigid
    support| [m]); ``wall_s`` (integration), ``total_s`` (whole call), ``n_steps``.
    """
    from ..solver.passage import simulate, static_response
    from ..solver.fem import simulate_fe

    t0 = time.perf_counter()
    sc = case.scenario()
    if case.solver == "fe":
        res = simulate_fe(sc, h=case.h, static=False)
    else:
        tm = _track_model(sc.bridge, sc.track, sc.solver.mb, sc.solver.mr, sc.solver.n_quad)
        res = simulate(sc, track_model=tm, static=False, physics=case.physics)
    s = res.solver
    lb = sc.bridge.lb
    xm = 0.5 * lb
    if case.static:
        # quasi-static response (Eq. 33) at train positions STATIC_SPACING apart (not every time step)
        stride = max(1, int(STATIC_SPACING / max(case.speed * case.dt, 1e-12)))
        ts = res.t[np.unique(np.r_[np.arange(0, res.t.size, stride), res.t.size - 1])]
        qs = s.static_states(ts) if case.solver == "fe" else static_response(s, ts)
        sres = type(res)(s, ts, qs, qs, qs, qs, 0.0)
    total = time.perf_counter() - t0
    ub, Mb, ur = res.bridge_displacement(xm), res.bridge_moment(xm), res.rail_displacement(xm)
    urel = res.rail_relative_displacement(xm)
    acc = res.body_acceleration(0, 0)
    row = s.vehicle.body_point_row(0, 0.0)
    disp = res.body_displacement(0, 0) - row @ s.vehicle.v_static
    xc = s.axle_positions(res.t)[:, 0] - s.vehicle.bodies[0][2]
    on = (xc >= 0.0) & (xc <= lb)

    def mx(a):
        return float(np.abs(a).max())

    nan = float("nan")
    out = {
        "ub_max": mx(ub), "Mb_max": mx(Mb), "ur_max": mx(ur), "urel_max": mx(urel),
        "ub_static_max": mx(sres.bridge_displacement(xm, True)) if case.static else nan,
        "Mb_static_max": mx(sres.bridge_moment(xm, True)) if case.static else nan,
        "ur_static_max": mx(sres.rail_displacement(xm, True)) if case.static else nan,
        "acc_max": mx(acc), "acc_bridge_max": mx(acc[on]) if on.any() else nan, "disp_max": mx(disp),
        "wall_s": float(res.wall_time_s), "total_s": float(total), "n_steps": len(res.t) - 1,
        "t_start": float(s.t_start),
    }
    out["dmf_u"] = out["ub_max"] / out["ub_static_max"]
    out["dmf_M"] = out["Mb_max"] / out["Mb_static_max"]
    out["dmf_ur"] = out["ur_max"] / out["ur_static_max"]
    if case.history:
        out.update(t=res.t.copy(), ub=ub, Mb=Mb, ur=ur, urel=urel, body_acc=acc, body_disp=disp)
    return out


LAST_RUN = {"cases": 0, "cached": 0}  #: counts of the latest :func:`run_cases` call (distinct cases, reused from cache)

CACHE_FORMAT = "ttb_env.studies.cache"  #: the ``format`` of a cache file's index
CACHE_VERSION = 1


def save_cache(path, results: dict) -> None:
    """Write ``{case: result}`` to ``path`` as an ``.npz`` file (atomically), read back without pickle.

    The entry ``index`` is JSON text: ``format``, ``version`` and, per case, its fields and its scalar
    results (floats, ints; NaN as ``NaN``); each array result (time histories) is the entry
    ``c<i>.<key>``."""
    import json

    from ..io import atomic_save

    index, arrays = [], {}
    for i, (case, res) in enumerate(results.items()):
        scalars = {}
        for k, v in res.items():
            if isinstance(v, np.ndarray):
                arrays[f"c{i}.{k}"] = v
            else:
                scalars[k] = v.item() if isinstance(v, np.generic) else v
        index.append({"case": dataclasses.asdict(case), "scalars": scalars})
    arrays["index"] = np.array(json.dumps({"format": CACHE_FORMAT, "version": CACHE_VERSION, "runs": index}))

    def dump(tmp):
        with open(tmp, "wb") as fh:  # a file object: np.savez adds no ".npz" to the name
            np.savez(fh, **arrays)

    atomic_save(path, dump)


def load_cache(path) -> dict:
    """``{case: result}`` of the cache file ``path`` (:func:`save_cache`; no pickle).  A file of another
    format (an older pickle cache included) or a corrupt one raises a ``ValueError`` naming it."""
    import json

    from ..io import InputError, read_npz

    with open(path, "rb") as fh:
        head = fh.read(2)
    if head[:1] == b"\x80":
        raise InputError(f"--cache = {str(path)!r} is a pickle cache of an earlier version, which can run code when "
                         f"loaded: it is not read; delete it (the runs are done again and cached as npz)")
    data = read_npz(path, "--cache file")
    try:
        idx = json.loads(str(data["index"][()]))
        assert idx["format"] == CACHE_FORMAT and idx["version"] == CACHE_VERSION
        out = {}
        for i, entry in enumerate(idx["runs"]):
            res = dict(entry["scalars"])
            prefix = f"c{i}."
            res.update({k[len(prefix):]: v for k, v in data.items() if k.startswith(prefix)})
            # entries written before Case had physics were run by the exact path
            out[Case(**{"physics": "exact", **entry["case"]})] = res
    except (KeyError, TypeError, ValueError, AssertionError) as e:
        raise InputError(f"--cache = {str(path)!r} is not a cache of ttb converge / reproduce (format "
                         f"{CACHE_FORMAT} v{CACHE_VERSION}): {type(e).__name__}: {e}") from None
    return out


def run_cases(cases, jobs: int = MAX_JOBS_DEFAULT, progress: bool = True, desc: str = "runs",
              cache=None) -> dict:
    """Run the distinct ``cases`` on ``jobs`` processes (joblib) with a progress bar; ``{case: result}``.

    The costliest cases are submitted first (load balancing).  The worker processes
    inherit ``OPENBLAS_NUM_THREADS=1`` (set here unless already set) so that the BLAS
    of each process stays on one core.  ``cache``: an ``.npz`` file of earlier results
    (:func:`save_cache`, read without pickle); cases found there are not run again, new results
    are added to it.
    """
    from tqdm import tqdm

    uniq = list(dict.fromkeys(cases))
    known = {}
    if cache is not None and Path(cache).exists():
        known = load_cache(cache)
    elif cache is not None:
        from ..io import check_output_file

        check_output_file(cache, "--cache")
    done = {c: known[c] for c in uniq if c in known}
    order = sorted((c for c in uniq if c not in done), key=lambda c: -c.cost)
    LAST_RUN.update(cases=len(uniq), cached=len(done))
    if not order:
        return done
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    jobs = max(1, min(int(jobs), len(order)))
    if jobs == 1:
        gen = (run_case(c) for c in order)
    else:
        from joblib import Parallel, delayed

        gen = Parallel(n_jobs=jobs, return_as="generator")(delayed(run_case)(c) for c in order)
    res = []
    with tqdm(gen, total=len(order), desc=desc, unit="run", disable=not progress, file=sys.stderr,
              dynamic_ncols=True) as bar:
        for r in bar:
            res.append(r)
    done.update(zip(order, res))
    if cache is not None:
        known.update(done)
        save_cache(cache, known)
    return done
