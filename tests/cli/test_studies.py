"""`ttb reproduce` and `ttb converge` (ttb_env/studies/, ttb_env/cli/): quick grids write sane PNG + CSV outputs."""

import argparse
import math

import numpy as np
import pytest

from ttb_env import cli, studies
from ttb_env.studies import Case, read_csv
from ttb_env.studies.figures import _kf


def _main(argv):
    """Run through the ``ttb`` parser (which registers the study subcommands)."""
    p = cli.build_parser()
    sub = next(a for a in p._actions if isinstance(a, argparse._SubParsersAction))
    assert {"converge", "reproduce"} <= set(sub.choices)
    return cli.main(argv)


def _png_ok(path):
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    assert 5_000 < len(data) < studies.MAX_PNG_BYTES


def _columns(path):
    header, rows = read_csv(path)
    return {h: np.array([r[i] for r in rows]) for i, h in enumerate(header)}


def test_reproduce_fig4_and_fig6_quick(tmp_path):
    assert _main(["reproduce", "--figure", "4", "6", "--quick", "--out", str(tmp_path), "--no-progress"]) == 0
    for n in (4, 6):
        _png_ok(tmp_path / f"fig{n}.png")
        assert (tmp_path / f"fig{n}.csv").exists()

    f4 = _columns(tmp_path / "fig4.csv")
    v = f4["speed_m_s"]
    assert list(v) == list(studies.SPEEDS_QUICK)
    for col in ("dmf_u_bridge_window", "dmf_M_bridge_window", "dmf_u_rail_window", "dmf_M_rail_window"):
        d = f4[col]
        assert np.all(np.isfinite(d)) and np.all(d > 0.9)
        i_res = int(np.argmin(abs(v - 168.0)))  # first resonance of the 24 m pattern, f1 * 24 m ~ 171 m/s
        assert d[i_res] > 3.0 * d[0]            # DMF near resonance far above the 20 m/s one
        assert d[0] < 1.1                       # ~ quasi-static at 20 m/s
        assert np.argmax(d) == i_res
    # the static peaks are the validation anchors (standards.md): 5.63e-4 m, 1.52e6 N m
    assert f4["ub_static_max_m"][0] == pytest.approx(5.63e-4, rel=0.01)
    assert f4["Mb_static_max_Nm"][0] == pytest.approx(1.52e6, rel=0.01)

    f6 = _columns(tmp_path / "fig6.csv")
    tau, ub, ur, Mb = f6["t_minus_t0_s"], f6["ub_mid_m"], f6["ur_mid_m"], f6["Mb_mid_Nm"]
    assert tau[0] == pytest.approx(-2.0) and tau[-1] > 6.5
    assert np.abs(ub).max() == pytest.approx(5.72e-4, rel=0.02)
    assert np.abs(Mb).max() == pytest.approx(1.534e6, rel=0.02)
    # rail and bridge move together (the paper: "nearly coincident"); with mr = 8 the rail adds the
    # truncated local deflection under the axles, ~30 % of its peak, on top of the bridge's
    peak = np.abs(ur).max()
    assert np.abs(ur - ub).max() < 0.35 * peak
    assert np.corrcoef(ub, ur)[0, 1] > 0.97
    # before the train reaches the bridge the bridge is at rest (t - t0 < 0)
    assert np.abs(ub[tau < -0.5]).max() < 0.01 * np.abs(ub).max()


def test_converge_quick_table(tmp_path):
    assert _main(["converge", "--quick", "--preset", "paper-sprung", "--speed", "80", "--out", str(tmp_path),
                  "--no-progress"]) == 0
    stem = tmp_path / "conv_paper-sprung_v80"
    for suffix in ("_values.png", "_errors.png"):
        _png_ok(tmp_path / f"conv_paper-sprung_v80{suffix}")
    md = (tmp_path / "conv_paper-sprung_v80_table.md").read_text()
    assert "| study | setting |" in md and "FE h=1 m" in md
    header, rows = read_csv(str(stem) + "_table.csv")
    expected = {"study", "solver", "mb", "mr", "dt_s", "h_m", "ub_max", "Mb_max", "urel_max", "acc_max",
                "acc_bridge_max", "err_ub", "err_Mb", "err_urel", "err_acc", "err_acc_bridge", "wall_s", "total_s"}
    assert expected <= set(header)
    col = {h: i for i, h in enumerate(header)}
    studies_seen = {r[col["study"]] for r in rows}
    assert studies_seen >= {"mr", "mb", "dt", "h"}
    for r in rows:
        for k in ("err_ub", "err_Mb", "err_urel", "err_acc", "ub_max", "Mb_max", "wall_s"):
            assert math.isfinite(r[col[k]]), (r[col["study"]], k)
        assert r[col["wall_s"]] > 0
    cms = [r for r in rows if r[col["solver"]] == "cms"]
    # the bridge peaks of the substructure solver agree with FE to a few per cent even with few modes ...
    assert max(abs(r[col["err_ub"]]) for r in cms) < 0.02
    # ... the relative rail displacement does not: Hetenyi's bowl needs many rail modes
    assert min(abs(r[col["err_urel"]]) for r in cms) > 0.5


def test_case_variants_are_physical():
    sc = Case(variant="no-bridge").scenario()
    ref = Case().scenario()
    assert sc.bridge.frequency(1) == pytest.approx(ref.bridge.frequency(1))  # dt rule unchanged
    assert sc.bridge.EI == pytest.approx(ref.bridge.EI * studies.NOBRIDGE_FACTOR)
    nt = Case(variant="no-track").scenario()
    assert nt.track.kf == studies.NOTRACK_KF and nt.track.EI < 1e-3 * ref.track.EI
    # the default kf maps onto the preset's own value, so that figures share their runs
    assert Case(kf=_kf(131.6e3)) == Case()
    # FE cases ignore the mode counts
    assert Case(solver="fe", mb=3, mr=5) == Case(solver="fe", mb=8, mr=128)
    with pytest.raises(ValueError, match="variant"):
        Case(variant="none")


def test_case_physics_fast_by_default_equals_exact():
    """Study runs use the fast physics unless asked (``--exact``); their outputs agree to 1e-6."""
    from ttb_env.studies import run_case
    from ttb_env.studies.converge import converge_plan
    from ttb_env.studies.figures import ReproduceConfig

    assert Case().physics == "fast" and ReproduceConfig(physics="exact").case().physics == "exact"
    for physics in ("fast", "exact"):
        plan = converge_plan("paper-sprung", 20.0, True, physics)[0]
        assert {c.physics for _, c in plan if c.solver == "cms"} == {physics}
    assert Case(solver="fe", physics="fast") == Case(solver="fe", physics="exact")  # FE has one physics
    with pytest.raises(ValueError, match="Case.physics = 'quick' is invalid"):
        Case(physics="quick")
    kw = dict(speed=80.0, mr=4, window="bridge", history=True)
    fast, exact = run_case(Case(**kw)), run_case(Case(physics="exact", **kw))
    for k, v in exact.items():
        if k not in ("wall_s", "total_s"):
            assert np.abs(fast[k] - v).max() <= 1e-6 * np.abs(v).max(), k  # (histories: of their peak)


def test_reproduce_requires_a_figure(capsys):
    with pytest.raises(SystemExit) as e:
        cli.main(["reproduce", "--out", "unused"])
    assert e.value.code == 2
    assert "--figure" in capsys.readouterr().err


def test_python_m_ttb_env_studies_has_the_study_commands():
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "ttb_env.studies", "--help"], capture_output=True, text=True,
                       check=True)
    assert "converge" in r.stdout and "reproduce" in r.stdout and "study" in r.stdout and "simulate" not in r.stdout
    r = subprocess.run([sys.executable, "-m", "ttb_env.studies", "reproduce", "--out", "unused"],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "--figure" in r.stderr


def test_cache_is_reused_and_read_without_pickle(tmp_path):
    """``--cache``: an npz file (ttb_env.studies.cases.save_cache), reused by a second batch."""
    from ttb_env.studies import LAST_RUN, run_cases

    cases = [Case(speed=80.0, mr=4, static=False), Case(speed=80.0, mr=4, static=False, history=True)]
    path = tmp_path / "cache.npz"
    first = run_cases(cases, jobs=1, progress=False, cache=path)
    assert LAST_RUN == {"cases": 2, "cached": 0} and path.read_bytes()[:2] == b"PK"
    again = run_cases(cases, jobs=1, progress=False, cache=path)
    assert LAST_RUN == {"cases": 2, "cached": 2}
    for c in cases:
        assert set(again[c]) == set(first[c])
        for k, v in first[c].items():
            assert np.array_equal(again[c][k], v, equal_nan=True), k
    with pytest.raises(ValueError, match="--cache"):
        run_cases(cases, jobs=1, progress=False, cache=tmp_path / "missing" / "cache.npz")
    # an entry written before Case had physics was run by the exact path: it is read as such
    from ttb_env.studies.cases import load_cache, save_cache

    old = {Case(speed=80.0, mr=4, static=False, physics="exact"): first[cases[0]]}
    save_cache(path, old)
    data = dict(np.load(path))
    data["index"] = np.array(str(data["index"][()]).replace(', "physics": "exact"', ""))
    np.savez(path, **data)
    assert "physics" not in str(np.load(path)["index"][()])
    assert list(load_cache(path)) == list(old)
