"""``ttb simulate``: one passage; the peak responses as JSON (stdout or a file written atomically)."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys

from ..params import PRESETS, load_scenario

SIMULATE_KEYS = """\
output keys (SI units):
  speed                                   train speed [m/s]
  dt                                      Newmark time step [s]
  dofs                                    unknowns of the reduced system (mb + mr + internal vehicle DOFs)
  mb, mr                                  bridge and rail modes retained (null with --solver fem)
  h                                       FE element size [m] (--solver fem only)
  n_steps                                 time steps integrated
  bridge_midspan_displacement_max         max |u_b(lb/2, t)| [m]
  bridge_midspan_moment_max               max |M_b(lb/2, t)| [N m]
  bridge_midspan_acceleration_max         max |deck acceleration at lb/2| [m/s^2]
  rail_midspan_displacement_max           max |u_r(lb/2, t)| [m]
  rail_relative_midspan_displacement_max  max |u_r - u_b| at lb/2 [m]
  first_car_body_acceleration_max         max |acceleration| of the first sprung mass, or of the
                                          first car body at its centre [m/s^2]
  static_bridge_midspan_displacement_max  same train at quasi-zero speed, max |u_b(lb/2)| [m]
  static_bridge_midspan_moment_max        same, max |M_b(lb/2)| [N m]
  dmf_displacement, dmf_moment            dynamic magnification factors, Eq. (33) [-]
  min_contact_force                       smallest wheel-rail contact force [N]
  wall_time_s                             time spent integrating [s]
  physics                                 which physics integrated the passage: "fast" (the compiled
                                          batched solver, tabulated shapes: equal to exact to ~1e-8,
                                          tested <= 1e-6) or "exact" (step-by-step CMSSolver, analytic
                                          shapes; --exact, --solver fem, or the fallback)
  physics_fallback                        why the exact physics ran although fast was asked for
                                          (null otherwise)
"""


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``simulate`` on the ``ttb`` parser's ``subparsers``."""
    s = subparsers.add_parser("simulate", help="simulate one passage and print/write the peak responses as JSON",
                              formatter_class=argparse.RawDescriptionHelpFormatter, epilog=SIMULATE_KEYS)
    s.add_argument("--preset", choices=sorted(PRESETS), default="paper-sprung",
                   help="paper-sprung: Fig. 3b sprung masses; paper-car: Fig. 3c 2-DOF cars (default %(default)s)")
    s.add_argument("--config", help="scenario TOML file (overrides --preset)")
    s.add_argument("--speed", type=float, help="train speed [m/s] (default 20)")
    s.add_argument("--mb", type=int, help="bridge modes (default 8)")
    s.add_argument("--mr", type=int, help="rail modes (default 8)")
    s.add_argument("--dt", type=float, help="time step [s] (default 1e-3)")
    s.add_argument("--kf", type=float, help="rail-bed stiffness, both rails together [N/m^2] (default 1.316e8)")
    s.add_argument("--window", choices=["rail", "bridge"], help="window function: Eq. (6) rail (default) or Eq. (32) bridge")
    s.add_argument("--initial", choices=["rigid", "static"], help="initial state (default rigid, as the paper)")
    s.add_argument("--solver", choices=["cms", "fem"], default="cms",
                   help="cms: substructure method (default); fem: independent finite-element cross-check")
    s.add_argument("--h", type=float, default=0.25, help="FE element size [m] (--solver fem; default 0.25)")
    s.add_argument("--exact", action="store_true",
                   help="integrate with the exact step-by-step CMSSolver (analytic shapes, numpy) instead of the "
                        "fast compiled solver (tabulated shapes, equal to ~1e-8 relative; several times faster)")
    s.add_argument("--json", default="-", help="output file, '-' = stdout (default)")
    s.set_defaults(func=run)
    return s


def _scenario_from_args(a):
    sc = load_scenario(a.config) if a.config else PRESETS[a.preset]()
    solver = {k: getattr(a, k) for k in ("mb", "mr", "dt", "window", "initial") if getattr(a, k) is not None}
    if solver:
        sc = sc.replace(solver=dataclasses.replace(sc.solver, **solver))
    if a.kf is not None:
        sc = sc.replace(track=dataclasses.replace(sc.track, kf=a.kf))
    if a.speed is not None:
        sc = sc.replace(speed=a.speed)
    return sc


def run(a) -> int:
    """Simulate the scenario of the parsed arguments ``a``; print or write its summary (SI units).
    The options are checked first (the scenario, ``--h``, the ``--json`` file's folder)."""
    if a.json not in (None, "-"):
        from ..io import check_output_file

        check_output_file(a.json, "--json")
    if a.solver == "fem" and not (0.0 < a.h < float("inf")):
        raise ValueError(f"--h = {a.h:g} is invalid: valid range is (0, inf) [m]")
    sc = _scenario_from_args(a)
    if a.solver == "fem":
        from ..solver.fem import simulate_fe

        res = simulate_fe(sc, h=a.h)
    else:
        from ..solver.passage import simulate

        res = simulate(sc, physics="exact" if a.exact else "fast")
    out = res.summary()
    out["physics"] = res.physics
    out["physics_fallback"] = res.physics_fallback
    out["preset"] = None if a.config else a.preset
    text = json.dumps(out, indent=2)
    if a.json in (None, "-"):
        print(text)
    else:
        from ..io import atomic_write_text

        atomic_write_text(a.json, text + "\n")
        print(f"wrote {a.json}", file=sys.stderr)
    return 0
