"""Where the time of one env step goes: the compiled single env taken apart.

    OPENBLAS_NUM_THREADS=1 python benchmarks/profile_env.py [--id ttb_env/TrainTrackBridge-v0] [--duration 2] [--sections]

Times, per env step (one control interval) of the compiled backend, with random actions:

* ``total``: the mean ``env.step`` over a run of whole episodes, resets included (as in training;
  the best of 5 runs);
* ``solver``: the ``n_sub`` compiled Newmark steps alone (``BatchedCMSSolver.step`` of one env,
  20 env steps per call);
* ``interval``: the whole compiled interval of ``ttb_env.envs.transition`` (commands, vehicle blocks,
  solver steps, filter, metrics, reward, observation) within episodes, without the call overhead;
* ``call``: the interval's call through ``EnvCore.step`` (the check of the packed arenas, numba's
  unboxing, views of the arenas: an interval with no active env);
* ``end-of-episode metrics``: Sperling ``Wz`` of the records and the EN 1990 deck filter, computed
  in the last ``env.step`` of an episode, timed in the run;
* ``reset``: the ``env.reset()`` calls of the run (new speed, new irregularity profile: spectral
  draw, chirp-z tabulation, cubic spline; initial state), spread over its steps;
* ``python``: the rest of ``env.step`` around ``EnvCore.step`` (validation, info dict, gymnasium
  wrappers);

and the resulting bound on env steps per second (``--sections``: the solver step split into its
parts: axle rows, predictors, vehicle elimination, track solve, back-substitution, update,
contact; ``--knockouts``: each part's cost by removing it); the plain baseline (``backend="exact"``:
the analytic-shape ``CMSSolver`` stepped in Python between the compiled stages) is measured in the
same run.  The component
times are the best of 5 blocks (least disturbed by load).  Also the multiply-adds of one solver
step, counted from the sizes, and the rate they imply.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402


def per_call(fn, duration, blocks=5):
    """Seconds per call of ``fn``: the best of ``blocks`` blocks of ``duration / blocks`` s each
    (the minimum is the figure least disturbed by other load on a shared machine)."""
    fn()
    best = float("inf")
    for _ in range(blocks):
        n, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < duration / blocks:
            fn()
            n += 1
        best = min(best, (time.perf_counter() - t0) / n)
    return best


def flow(env, acts, duration, core=None):
    """A stepping run of whole episodes for ``duration`` s (resets included, as in training).

    Returns the mean seconds per ``env.step`` (resets spread over the steps), the seconds per
    step spent in the resets and (with ``core``, the env's :class:`~ttb_env.envs.core.EnvCore`) in the
    end-of-episode metrics within ``env.step``, the mean episode length and the mean reset time.
    Measured in the flow, not by repeating one call: a reset after an episode runs on caches the
    stepping filled (about twice its time in a loop of resets)."""
    t_fin = [0.0]
    if core is not None:
        orig = core.final_info

        def timed(i):
            t0 = time.perf_counter()
            out = orig(i)
            t_fin[0] += time.perf_counter() - t0
            return out

        core.final_info = timed  # (an instance attribute over the method, removed below)
    try:
        env.reset(seed=0)
        n = n_ep = 0
        t_res = 0.0
        t0 = time.perf_counter()
        while True:
            _, _, term, trunc, _ = env.step(acts[n % len(acts)])
            n += 1
            if term or trunc:
                t1 = time.perf_counter()
                env.reset()
                t_res += time.perf_counter() - t1
                n_ep += 1
                if t1 - t0 >= duration:
                    break
        total = time.perf_counter() - t0
    finally:
        if core is not None:
            del core.final_info
    return total / n, t_res / n, t_fin[0] / n, n / n_ep, t_res / n_ep


#: The source of the compiled solver step: ``_nb_env_step`` and its driver ``_nb_env`` (``--sections``,
#: ``--knockouts`` compile modified copies of this file).
KERNEL_FILE = "ttb_env/solver/step_kernels.py"

#: Section markers of ``_nb_env_step`` in :data:`KERNEL_FILE`, in order (``--sections``).
SECTIONS = (("axle rows, irregularity", "    # ---- Newmark predictors"),
            ("Newmark predictors", "    # ---- vehicle elimination, per vehicle"),
            ("vehicle elimination", "    # ---- track solve"),
            ("track solve", "    # ---- back-substitution of the vehicle DOFs"),
            ("back-substitution", "    # ---- Newmark update"),
            ("Newmark update", "    # ---- contact kinematics and forces"),
            ("contact kinematics and forces", None))


def solver_sections(s, reps=1000, blocks=10):
    """Microseconds per solver step spent in each section of the compiled step (``SECTIONS``).

    Copies of ``ttb_env/solver/step_kernels.py`` that return from the step early (before the next
    section's marker; a line's solver: with copies of its step, :data:`LINE_KERNEL_FILE`, calling them; the
    first section is then the line's rows) are compiled (not cached) and timed on copies of env 0's state;
    differences of the
    cumulative times give each section.  Each time is the best of ``blocks`` rounds of ``reps`` steps,
    the variants interleaved within each round.  Caveat: LLVM deletes the code after an early return,
    and with it work that the kept part only fed; small sections then scatter (see
    :func:`solver_knockouts`).
    """
    def upto(marker):
        def edit(src):
            if marker is None:
                return src
            if src.count(marker) != 1:
                raise RuntimeError(f"section marker {marker.strip()!r} not found once in {KERNEL_FILE}")
            return src.replace(marker, "    if True:\n        return\n" + marker, 1)
        return edit

    cum = _time_variants(s, _kernel_variants([upto(marker) for _, marker in SECTIONS], line=_is_line(s)), reps,
                         blocks)
    return [(name, t - (cum[k - 1] if k else 0.0)) for k, ((name, _), t) in enumerate(zip(SECTIONS, cum))]


#: Knock-outs of ``_nb_env_step`` and the rows it calls in :data:`KERNEL_FILE` (``--knockouts``): (name,
#: first line of the code
#: removed, first line kept after it, stub put in its place).  The scratch is zeroed, so the
#: variants compute on finite (meaningless) numbers at the same speed as real ones.
KNOCKOUTS = (
    ("axle rows: nodes, weights, irregularity", "    for ax in range(Na):\n        x = x0[e] + v * t - d[ax]",
     "    for ax in range(Na):\n        i = node[ax]",
     "    for ax in range(Na):\n        node[ax] = (2 * k + 150 * ax) % (n_int - 1)\n"),  # (nodes moving as the axles do)
    ("axle rows: interpolation", "    for ax in range(Na):\n        i = node[ax]", "\n\n@jit()\ndef _nb_env_step(", ""),
    ("sums G w, G u, G' w", "    for ax in range(Na):\n        Gw[ax] = 0.0", "    # ---- vehicle elimination", ""),
    ("vehicle elimination: blocks", "    for jv in range(Nv):\n        oa = jv * na\n        oi = nB + jv * ni\n        for ka",
     "        # W rows of this vehicle", "    for jv in range(Nv):\n        oa = jv * na\n"),
    ("vehicle elimination: W rows", "        # W rows of this vehicle", "    # ---- track solve", ""),
    ("track: free map (arrow)", "            # b_r = M_rr u_r", "        else:\n            for j in range(nB):", "            pass\n"),
    ("track: capacitance W Z^T", "        for aa in range(Na):\n            rhs[aa] = 0.0", "        _nb_gauss_solve(small, rhs",
     "        for aa in range(Na):\n            for bb in range(Na):\n                small[aa, bb] = 1.0 if aa == bb else 0.0\n"),
    ("track: Na x Na solve", "        _nb_gauss_solve(small, rhs", "        for j in range(nB):\n            q1[j] = y0[j]", ""),
    ("back-substitution", "    # ---- back-substitution", "    # ---- Newmark update", ""),
    ("contact kinematics and forces", "    # ---- contact kinematics and forces", "\n\n@jit()\ndef _nb_env(", ""),
)


_VARIANT_DIRS = []  # temporary folders of the kernel variants, removed at exit


#: What replaces the kernel file's import of the decorator in the copies: the project's decorator
#: without its on-disk cache (the copies are compiled in this process only).
_UNCACHED_JIT = """from ttb_env.jit import _NullCache, prange  # noqa: F401
from ttb_env.jit import jit as _cached_jit


def jit(*args, **kwargs):
    \"\"\"profile_env.py's copy: :func:`ttb_env.jit.jit` without its on-disk cache.\"\"\"
    decorate = _cached_jit(*args, **kwargs)

    def uncached(func):
        disp = decorate(func)
        if hasattr(disp, "_cache"):
            disp._cache = _NullCache()
        return disp

    return uncached
"""


def _absolute_imports(src, package):
    """``src`` with its relative imports (``from .x import``, ``from ..x import``) made absolute for a
    module of ``package`` (e.g. ``ttb_env.solver``), so that a copy outside the package imports the
    package's own modules (here ``ttb_env.solver.dense`` and ``ttb_env.jit``)."""
    import re

    parts = package.split(".")

    def absolute(m):
        dots, rest = len(m.group(2)), m.group(3)
        if dots - 1 >= len(parts):
            raise RuntimeError(f"relative import {m.group(0).strip()!r} leaves the package {package!r}")
        base = parts[:len(parts) - (dots - 1)]
        return f"{m.group(1)}from {'.'.join(base + ([rest] if rest else []))} import"

    return re.sub(r"^([ \t]*)from[ \t]+(\.+)([\w.]*)[ \t]+import", absolute, src, flags=re.MULTILINE)


#: The line's step (``--sections`` of a line id): its rows and driver, compiled with each copy of
#: :data:`KERNEL_FILE` (whose ``_nb_env_solve`` the line's step calls).
LINE_KERNEL_FILE = "ttb_env/solver/line_kernels.py"


def _kernel_variants(edits, line=False):
    """Modules compiled (not cached) from :data:`KERNEL_FILE` with each source edit of ``edits``
    (functions ``src -> src``) applied; returns the modules in order.  The copies import what the file
    imports relatively (``ttb_env.solver.dense``, ``ttb_env.jit``) from the package itself; their
    decorator is the project's without the on-disk cache.  ``line``: each module is instead a copy of
    :data:`LINE_KERNEL_FILE` (unedited) that imports the solve from the edited copy of :data:`KERNEL_FILE`."""
    import importlib.util
    import inspect
    import sys
    import tempfile

    import ttb_env.solver.line_kernels as line_kernels
    import ttb_env.solver.step_kernels as kernels

    jit_import = "from ttb_env.jit import jit, prange\n"

    def uncached(module, path):
        src = _absolute_imports(inspect.getsource(module), module.__package__)
        if src.count(jit_import) != 1:
            raise RuntimeError(f"{path}: the import line {jit_import.strip()!r} not found once")
        return src.replace(jit_import, _UNCACHED_JIT)

    src = uncached(kernels, KERNEL_FILE)
    line_src = uncached(line_kernels, LINE_KERNEL_FILE) if line else None
    step_import = f"from {kernels.__name__} import"
    if line and line_src.count(step_import) != 1:
        raise RuntimeError(f"{LINE_KERNEL_FILE}: the import {step_import!r} not found once")
    mods = []
    holder = tempfile.TemporaryDirectory()  # kept until exit (the kernels compile at their first call)
    _VARIANT_DIRS.append(holder)
    tmp = holder.name

    def load(name, text):
        path = os.path.join(tmp, f"{name}.py")
        with open(path, "w") as f:
            f.write(text)
        spec = importlib.util.spec_from_file_location(name, path)
        mod = importlib.util.module_from_spec(spec)
        sys.modules[name] = mod  # (a line copy imports its step copy by name)
        spec.loader.exec_module(mod)
        return mod

    for k, edit in enumerate(edits):
        mod = load(f"_step_kernels_variant_{k}", edit(src))
        if line:
            mod = load(f"_line_kernels_variant_{k}", line_src.replace(step_import, f"from {mod.__name__} import"))
        mods.append(mod)
    return mods


def _time_variants(s, mods, reps, blocks):
    """Best seconds per solver step of ``_nb_env`` of each module on copies of env 0's state, the
    variants interleaved within each of ``blocks`` rounds (round 0 compiles)."""
    state = [a.copy() for a in (s.q, s.qd, s.qdd, s.step_index)]
    cf = np.zeros((reps, s.N, s.Na))        # the histories the env's interval asks for, one row per step
    ax = np.zeros((reps, s.N, 2, s.Na))
    best = [float("inf")] * len(mods)
    line = _is_line(s)
    for b in range(blocks + 1):
        for k, mod in enumerate(mods):
            s.q[:], s.qd[:], s.qdd[:], s.step_index[:] = (a.copy() for a in state)
            args = s.kernel_args(reps, contact_out=cf, axle_out=ax)
            t0 = time.perf_counter()
            (mod._nb_line_env if line else mod._nb_env)(0, *args)
            if b:
                best[k] = min(best[k], (time.perf_counter() - t0) / reps)
    s.q[:], s.qd[:], s.qdd[:], s.step_index[:] = state
    return best


def solver_knockouts(s, reps=600, blocks=8):
    """Microseconds per solver step that each part of the compiled step costs, measured by removing it
    (:data:`KNOCKOUTS`): ``[(name, saving)]`` and the full step's time.  Unlike the early-return copies
    of :func:`solver_sections`, whose later code LLVM then deletes (one such copy 'measured' 0.75 us
    for code that costs nothing), every variant runs the whole rest of the step."""
    def zeroed(src):
        return src.replace("np.empty(nf)", "np.zeros(nf)")

    def knock(a, b, stub):
        def edit(src):
            src = zeroed(src)
            # the markers are searched in _nb_env_step (and the solver rows it calls) only: the start of an
            # episode repeats some of its loops
            lo = src.index("\n\n@jit()\ndef _nb_rows(")
            hi = src.index("\n\n@jit()\ndef _nb_env(")
            if src.count(a, lo, hi) != 1:
                raise RuntimeError(f"knock-out marker {a.splitlines()[0].strip()!r} not found once in "
                                   f"{KERNEL_FILE}'s _nb_rows ... _nb_env_step")
            i = src.index(a, lo, hi)
            return src[:i] + stub + src[src.index(b, i + 1):]
        return edit

    mods = _kernel_variants([zeroed] + [knock(a, b, stub) for _, a, b, stub in KNOCKOUTS])
    t = _time_variants(s, mods, reps, blocks)
    return [(name, t[0] - tk) for (name, *_), tk in zip(KNOCKOUTS, t[1:])], t[0]


def _is_line(s):
    """Whether ``s`` is a line's solver (:class:`~ttb_env.solver.batched_line.BatchedLineSolver`: ring rail,
    ``psi`` tables per span type)."""
    return hasattr(s, "Dpsi")


def _positions(env, episodes=4):
    """Axle positions [m] (steps, Na) at every env step of ``episodes`` episodes of ``env`` (compiled, N = 1,
    unwrapped) from its resets (the speed and start of each; the positions do not depend on the actions)."""
    core, s = env._core, env._core.solver
    xs = []
    for seed in range(episodes):
        env.reset(seed=seed)
        k = np.arange(int(core.n_steps_episode[0])) * env.n_sub
        t = s.t_start[0] + s.dt * k
        xs.append(s.x0[0] + s.speed[0] * t[:, None] - s.d[None, :])
    return np.concatenate(xs)


def line_row_work(env, episodes=4):
    """Multiply-adds of a line's axle rows (:func:`ttb_env.solver.line_kernels._nb_line_rows`) per solver
    step, averaged over the env steps of ``episodes`` episodes of ``env`` (unwrapped, compiled, a line id;
    it is reset), and the averages they rest on.

    Per axle on the line: the ring's Fourier columns by recurrence, ``10 mr`` (a rotation every second
    column, 4; ``G, G', G''`` 1 + 3 + 4 products); per span whose support holds the axle, the quintic
    Hermite weights (~30) and ``21 mb`` (6 nodes' planes for each of ``S, S', S''``, the speed factors);
    ``Z`` by the configuration's arrow blocks, ``2 mbm mr + mbm^2 + mr`` with ``mbm = mb x`` the spans in
    the configuration (the solve then runs over every slot).  The irregularity under the axles (a cubic
    per axle, as in the single span's count) is left out."""
    s = env._core.solver
    x = _positions(env, episodes)
    mr, mb = s.rk.shape[0], s.Dpsi.shape[3]
    cfg = s.config_index(x[:, 0] + s.d[0])                       # the first axle's position picks it
    n_cfg_spans = (s.cj1 - s.cj0)[cfg]                            # (steps,)
    on = (x >= s.window[0]) & (x <= s.window[1])                  # (steps, Na)
    hold = np.zeros(x.shape)
    for c in np.unique(cfg):
        sel = cfg == c
        for j in range(s.cj0[c], s.cj1[c]):
            L, lb = s.pseg[s.stype[j], 0], s.pseg[s.stype[j], 1]
            xi = x[sel] - s.sxs[j]
            hold[sel] += (xi >= -L) & (xi <= lb + L)
    hold *= on
    mbm = (mb * n_cfg_spans)[:, None] * on
    per_axle = on * (10 * mr + 2 * mbm * mr + mbm * mbm + mr) + hold * (30 + 21 * mb)
    return dict(rows=float(per_axle.sum(axis=1).mean()), holding=float(hold.sum(axis=1).mean() / s.Na),
                spans=float(n_cfg_spans.mean()), on=float(on.mean()), mr=mr, mb=mb)


def flops_per_solver_step(s, mb_model=None):
    """Multiply-adds of one compiled Newmark step (Woodbury path) from the model sizes (``rows``: the single
    span's axle rows by quintic Hermite interpolation of ``S`` and ``Z``; a line's: :func:`line_row_work`).
    ``mb_model``: a line's span modes in the model (mean over its steps): its step works in the configuration's
    compact columns, ``mb_model + mr`` track DOFs (``ttb_env.solver.line_kernels``)."""
    Na, ni, na, Nv = s.Na, s.n_i, s.n_a, s.Nv
    mb, mr = s.mb, s.nB - s.mb
    if mb_model is not None:
        mb = mb_model
    nB = mb + mr
    n = nB + Nv * ni
    rows = Na * nB * (18 + (0 if s.direct else 6))          # S, S', S'' (and Z) by quintic Hermite
    pred = 6 * n + 3 * Na * nB                                 # predictors, G w, G u, G' w
    veh = Nv * (na * (3 * na + ni) + ni * (2 * ni + 3 * na) + 2 * ni * ni + na * ni) + Na * nB * (1 + 2 * na)
    free = (6 * mb * mr + 2 * mb * mb + 2 * mr) if s.arrow else 2 * nB * nB
    if s.direct:
        track = Na * nB * nB + nB ** 3 / 3 + 2 * nB * nB
    else:
        track = free + Na * nB + Na * Na * nB + Na * nB + Na ** 3 / 3 + Na * nB
    back = 2 * Na * nB + Nv * (2 * ni * na + ni * ni) + 3 * n
    contact = Na * nB + Nv * na * (2 * ni + 2 * na)
    return dict(rows=rows, predictors=pred, vehicles=veh, track=track, back=back, contact=contact)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--id", default="ttb_env/TrainTrackBridge-v0")
    ap.add_argument("--duration", type=float, default=2.0)
    ap.add_argument("--sections", action="store_true",
                    help="also time each section of the compiled solver step (compiles 7 copies, ~2 min; of a line id with its step, ~6 min on a busy machine)")
    ap.add_argument("--knockouts", action="store_true",
                    help="also time each part of the solver step by removing it (compiles 11 copies, ~3 min)")
    a = ap.parse_args(argv)
    import gymnasium as gym

    import ttb_env  # noqa: F401
    from ttb_env.envs.schema import O

    env = gym.make(a.id, backend="compiled")
    u = env.unwrapped
    rng = np.random.default_rng(0)
    acts = rng.uniform(-1, 1, (256,) + env.action_space.shape)
    core = u._core
    flow(env, acts, 0.2, core)  # warm-up
    # best of 5 runs of whole episodes (like the parts below: the figure least disturbed by load)
    t_step, t_reset_per_step, t_final, ep_len, t_reset = min(flow(env, acts, a.duration / 5, core) for _ in range(5))
    s = u.solver
    on, off = np.ones(1, bool), np.zeros(1, bool)
    a64 = acts[:, None, :].astype(np.float64)

    def per_interval(duration, blocks=5):
        """Seconds per compiled interval within episodes: whole episodes of calls after untimed resets."""
        best = float("inf")
        for b in range(blocks):
            n, t_sum, t_end = 0, 0.0, time.perf_counter() + duration / blocks
            while time.perf_counter() < t_end:
                env.reset(seed=b)
                t0 = time.perf_counter()
                for j in range(int(core.n_steps_episode[0])):
                    if core.step(a64[j % 256], on)[0, O.done] > 0.5:  # the episode's end (or a violation)
                        break
                t_sum += time.perf_counter() - t0
                n += j + 1
            best = min(best, t_sum / n)
        return best

    t_interval_call = per_interval(a.duration)
    t_call = per_call(lambda: core.step(a64[0], off), a.duration / 2)
    reps, t_solver = 20, float("inf")  # 20 env steps of solver steps per call: the call overhead spread thin
    env.reset(seed=2)
    s.step(u.n_sub)                        # warm-up: loads (or compiles) the solver-only kernel
    t_end = time.perf_counter() + a.duration / 2
    while time.perf_counter() < t_end:
        env.reset(seed=2)                  # (outside the timed part)
        t0 = time.perf_counter()
        s.step(u.n_sub * reps)
        t_solver = min(t_solver, (time.perf_counter() - t0) / reps)
    base = gym.make(a.id, backend="exact")
    t_base = min(flow(base, acts, a.duration / 5)[0] for _ in range(5))
    t_int = t_interval_call - t_call
    t_python = t_step - t_interval_call - t_reset_per_step - t_final
    us = 1e6
    print(f"{a.id}: {u.Nv} vehicles, {s.Na} axles, nB = {s.nB} track DOFs (mb {s.mb}), n = {s.n}, "
          f"{u.n_sub} solver steps per env step, mean episode {ep_len:.0f} steps; "
          f"track solve {'direct' if s.direct else 'woodbury'}, arrow map {s.arrow}; load {os.getloadavg()[0]:.1f}")
    rows = [("solver steps (n_sub x compiled step)", t_solver),
            ("rest of the interval (blocks, filter, metrics, reward, obs)", t_int - t_solver),
            ("EnvCore.step call of the interval (argument dispatch)", t_call),
            ("python env.step around it (checks, info, wrappers)", t_python),
            ("end-of-episode metrics (Sperling Wz, EN 1990 deck filter)", t_final),
            ("reset, per step (resets in the flow / steps)", t_reset_per_step)]
    print(f"| {'part':60s} | {'us / env step':>13s} | {'share':>6s} |")
    print(f"|{'-' * 62}|{'-' * 15}|{'-' * 8}|")
    for name, t in rows:
        print(f"| {name:60s} | {t * us:13.1f} | {t / t_step:6.1%} |")
    print(f"| {'total (mean env.step incl. resets, whole episodes)':60s} | {t_step * us:13.1f} | {1:6.0%} |")
    print(f"\nenv steps/s: compiled {1 / t_step:.0f}, exact baseline {1 / t_base:.0f} "
          f"(x{t_base / t_step:.1f}); reset {t_reset * 1e3:.2f} ms in the flow "
          f"({per_call(lambda: env.reset(), a.duration / 2) * 1e3:.2f} ms in a loop of resets)")
    if _is_line(s):
        lw = line_row_work(u)  # (resets the env: after the timings)
        f = flops_per_solver_step(s, lw["spans"] * lw["mb"])  # (the line's compact columns)
        f["rows"] = lw["rows"]
    else:
        f = flops_per_solver_step(s)
    tot = sum(f.values())
    print(f"multiply-adds per solver step: {tot:.0f} ({', '.join(f'{k} {v:.0f}' for k, v in f.items())}); "
          f"{tot * u.n_sub / (t_solver * 1e9):.2f} G multiply-adds/s in the solver")
    print(f"bound without any overhead (solver steps only): {1 / t_solver:.0f} env steps/s; "
          f"without resets and Python: {1 / t_interval_call:.0f}")
    if a.sections:
        env.reset(seed=2)
        parts = solver_sections(s)
        total = sum(t for _, t in parts)
        print("\none solver step by section (us; copies of the kernel returning early, best of 10 interleaved rounds of 1000 steps):")
        print(f"| {'section':32s} | {'us / step':>9s} | {'share':>6s} |")
        print(f"|{'-' * 34}|{'-' * 11}|{'-' * 8}|")
        for name, t in parts:
            print(f"| {name:32s} | {t * us:9.2f} | {t / total:6.1%} |")
        print(f"| {'total':32s} | {total * us:9.2f} | {1:6.0%} |")
    if a.knockouts and _is_line(s):
        print(f"\n--knockouts: not for a line id ({a.id}): its markers are in the single span's rows")
    elif a.knockouts:
        env.reset(seed=2)
        parts, full = solver_knockouts(s)
        print("\none solver step by knock-out (us saved when a part is removed, the rest of the step kept; "
              "best of 8 interleaved rounds of 600 steps):")
        print(f"| {'part':40s} | {'us / step':>9s} | {'share':>6s} |")
        print(f"|{'-' * 42}|{'-' * 11}|{'-' * 8}|")
        for name, t in parts + [("rest (predictors, Z^T zeta, update, ...)", full - sum(t for _, t in parts))]:
            print(f"| {name:40s} | {t * us:9.2f} | {t / full:6.1%} |")
        print(f"| {'full step':40s} | {full * us:9.2f} | {1:6.0%} |")


if __name__ == "__main__":
    main()
