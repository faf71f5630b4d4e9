"""Solver speed: time per Newmark step and per paper-case passage, exact and fast physics.

Prints, per case, the integration time of one passage by ``simulate(physics="exact")`` (the
step-by-step ``CMSSolver``) and ``simulate(physics="fast")`` (the compiled ``BatchedCMSSolver``
of one env), each the best of ``--repeat``, their ratio against a baseline measured in the same
run: the plain assembly of Eq. (30) (``CMSSolver.system``) followed by the textbook Newmark step
(``newmark_step``), and the whole ``simulate()`` call (model, passage, quasi-static response,
``summary()``: what ``ttb simulate`` does) with either physics.

    python benchmarks/bench_solver.py [--repeat 3] [--cases 2] [--speed 20]
"""

from __future__ import annotations

import argparse
import time

from ttb_env.params import paper_car, paper_sprung
from ttb_env.solver.cms import CMSSolver
from ttb_env.solver.passage import simulate
from ttb_env.solver.newmark import newmark_step


def baseline_passage(sc):
    s = CMSSolver(sc)
    n = s.n_steps_passage
    t0 = time.perf_counter()
    for k in range(1, n + 1):
        M, C, K, f = s.system(s._rows(k))
        s.q, s.qd, s.qdd = newmark_step(M, C, K, f, s.q, s.qd, s.qdd, s.coef)
    return time.perf_counter() - t0, n


def whole(sc, physics):
    """Seconds of ``simulate(sc, physics=physics).summary()`` and the physics that ran."""
    t0 = time.perf_counter()
    res = simulate(sc, physics=physics)
    res.summary()
    return time.perf_counter() - t0, res.physics


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--cases", type=int, default=4, help="the first N cases (default all 4)")
    ap.add_argument("--speed", type=float, default=20.0, help="train speed [m/s] (default 20, the paper's)")
    a = ap.parse_args(argv)
    v = a.speed
    cases = [(f"paper-sprung {v:g} m/s mb=mr=8", paper_sprung()), (f"paper-car {v:g} m/s mb=mr=8", paper_car()),
             (f"paper-sprung {v:g} m/s mb=8 mr=32", paper_sprung(mr=32)),
             (f"paper-sprung {v:g} m/s mb=8 mr=128", paper_sprung(mr=128))][: a.cases]
    cases = [(name, sc.replace(speed=v)) for name, sc in cases]
    simulate(paper_car(), duration=0.01, static=False)  # (loads the compiled kernel once, not timed)
    print("integration of one passage [s] (best of --repeat); ratio = that / the plain baseline; "
          "simulate() = the whole call with summary()")
    print(f"{'case':<34}{'steps':>7}{'dofs':>6}{'exact [s]':>11}{'fast [s]':>10}{'baseline [s]':>14}"
          f"{'exact/base':>12}{'fast/base':>11}{'fast us/step':>14}{'simulate() exact|fast [s]':>27}")
    out = {}
    for name, sc in cases:
        exact = min(simulate(sc, static=False, physics="exact").wall_time_s for _ in range(a.repeat))
        runs = [simulate(sc, static=False, physics="fast") for _ in range(a.repeat)]
        assert all(r.physics == "fast" for r in runs), runs[0].physics_fallback
        fast = min(r.wall_time_s for r in runs)
        base, n = min(baseline_passage(sc) for _ in range(max(1, a.repeat - 1)))
        we = min(whole(sc, "exact")[0] for _ in range(max(1, a.repeat - 1)))
        wf = min(whole(sc, "fast")[0] for _ in range(max(1, a.repeat - 1)))
        s = CMSSolver(sc)
        print(f"{name:<34}{n:>7}{s.n:>6}{exact:>11.3f}{fast:>10.3f}{base:>14.3f}{exact / base:>12.3f}"
              f"{fast / base:>11.4f}{fast / n * 1e6:>14.1f}{we:>14.2f} | {wf:<10.2f}")
        out[name] = dict(steps=n, exact_s=exact, fast_s=fast, baseline_s=base, exact_ratio=exact / base,
                         fast_ratio=fast / base, simulate_exact_s=we, simulate_fast_s=wf)
    return out


if __name__ == "__main__":
    main()
