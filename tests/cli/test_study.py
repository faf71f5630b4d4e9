"""`ttb study NAME` (ttb_env/cli/study.py, the studies of ttb_env/studies/): each study runs on a tiny case and its
output holds what the docs conclude from it; the command lists the studies, passes their options on, names a bad one."""

import csv

import pytest

from ttb_env.cli import main
from ttb_env.cli.study import STUDIES


def _rows(out: str, first: str):
    return [[c.strip() for c in ln.strip("|").split("|")] for ln in out.splitlines() if ln.startswith(f"| {first}")]


def test_study_help_lists_the_studies(capsys):
    with pytest.raises(SystemExit) as e:
        main(["study", "--help"])
    out = capsys.readouterr().out
    assert e.value.code == 0 and all(f"ttb study {name}" in out for name in STUDIES)


@pytest.mark.parametrize("name", sorted(STUDIES))
def test_study_help_is_the_study_s_own(name, capsys):
    with pytest.raises(SystemExit) as e:
        main(["study", name, "--help"])
    assert e.value.code == 0 and f"usage: ttb study {name}" in capsys.readouterr().out


def test_study_unknown_name_is_named(capsys):
    with pytest.raises(SystemExit) as e:
        main(["study", "nope"])
    assert e.value.code == 2 and "nope" in capsys.readouterr().err


def test_entry_transient_the_env_start_removes_the_entry_transient(tmp_path, capsys):
    """The paper's rigid-ground entry shakes the car body on the approach; the env's static start does not."""
    png = tmp_path / "entry.png"
    assert main(["study", "entry-transient", "--quick", "--modes-per-m", "0.5", "--out", str(png)]) == 0
    peaks = {}
    for ln in capsys.readouterr().out.splitlines():
        cells = ln.split()
        if len(cells) == 8 and cells[2] in ("paper", "paper-long", "env"):
            peaks[cells[2]] = float(cells[4])  # the peak car-body acceleration on the approach
    assert sorted(peaks) == ["env", "paper", "paper-long"]
    assert peaks["env"] < 0.5 * min(peaks["paper"], peaks["paper-long"])
    assert png.stat().st_size > 0


def test_line_transient_nothing_happens_where_spans_enter(tmp_path, capsys):
    """Spans kept 10 m or 80 m ahead: the car body's acceleration is the same (the spans enter at other times)."""
    png = tmp_path / "line.png"
    assert main(["study", "line-transient", "--speeds", "90", "--plot", str(png)]) == 0
    (row,) = _rows(capsys.readouterr().out, "90")
    flat_delta, irregular_delta = float(row[5]), float(row[6])
    assert flat_delta < 1e-3 and irregular_delta < 1e-3
    assert png.stat().st_size > 0


def test_fe_line_agreement_one_span_the_solvers_agree():
    """The study's passage on a one-span line: the FE line solver and the substructure line solver (clamped and ring
    rails) give the same mid-span peak."""
    from ttb_env.line import Line, Track, typical_span
    from ttb_env.studies import fe_line_agreement as F

    line, train = Line((Track(70.0), typical_span(15.0), Track(40.0))), F.make_train()
    fe = F.run(line, train, 50.0, "fe", None, 1e-3, h=1.0)
    for rail in ("clamped", "ring"):
        r = F.run(line, train, 50.0, rail, None, 1e-3, mb=6)
        assert r["steps"] == fe["steps"] > 100 and r["peaks"] == pytest.approx(fe["peaks"], rel=0.01), rail


@pytest.mark.slow
def test_fe_line_agreement_quick_the_solvers_agree(tmp_path, capsys):
    """The substructure line solver (clamped and ring rails) and the FE line solver give the same span peaks."""
    assert main(["study", "fe-line-agreement", "--quick", "--out-dir", str(tmp_path)]) == 0
    rows = list(csv.DictReader((tmp_path / "fe_line_agreement_quick.csv").open()))
    spans = [k for k in rows[0] if k.startswith("peak_span")]
    assert len(spans) == 6
    by = {(r["setting"], r["track"]): [float(r[k]) for k in spans] for r in rows}
    for track in ("smooth", "german-low"):
        fe = by["fe", track]
        for label in ("clamped", "ring", "ring-fine"):
            assert by[label, track] == pytest.approx(fe, rel=0.05), (label, track)
    assert (tmp_path / "viaduct_dmf_quick.png").stat().st_size > 0


def test_fe_line_agreement_writes_its_tables_between_the_markers(tmp_path):
    from ttb_env.studies.fe_line_agreement import BEGIN, END, update_docs

    doc = tmp_path / "lines.md"
    doc.write_text(f"before\n{BEGIN}\nold tables\n{END}\nafter\n")
    update_docs(doc, "new tables")
    assert doc.read_text() == f"before\n{BEGIN}\n\nnew tables\n\n{END}\nafter\n"
    doc.write_text("no markers\n")
    with pytest.raises(SystemExit, match="--update-docs"):
        update_docs(doc, "new tables")
