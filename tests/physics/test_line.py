"""The line data model (ttb_env/line.py): geometry, validation, TOML files, span data, presets."""

import math

import pytest

from ttb_env.io import InputError
from ttb_env.line import (END_MARGIN, LINE_PRESETS, PAPER_APPROACH, Bridge, Line, Track, frequency_limits,
                          l0_min, line_from_dict, line_preset, line_to_dict, load_line, resonance_speeds,
                          save_line, typical_span, viaduct)
from ttb_env.params import BridgeParams, TrackParams, TrainParams, VEHICLE_PRESETS


def _line():
    """Hand-laid line: 100 m track, 20 m span (2 m joint), 50 m track, 3 x 24 m viaduct (1 m joints), 80 m track."""
    return Line((Track(100.0), Bridge(gap=2.0), Track(50.0, kf=1e8),
                 *viaduct(3, 24.0, gap=1.0, I=5.0, mass=30000.0), Track(80.0)))


# --------------------------------------------------------------------------- geometry


def test_positions_and_total_length():
    line = _line()
    assert line.length == 100 + 22 + 50 + 3 * 25 + 80 == 327.0
    starts = [p.x_start for p in line.placed]
    assert starts == [0.0, 100.0, 122.0, 172.0, 197.0, 222.0, 247.0]
    assert [(p.x_start, p.x_end) for p in line.bridges] == [(100.0, 120.0), (172.0, 196.0), (197.0, 221.0),
                                                              (222.0, 246.0)]
    for a, b in zip(line.placed, line.placed[1:]):  # contiguous: no overlap, no hole
        assert a.x_next == b.x_start and a.x_start < a.x_end <= a.x_next
    assert line.placed[-1].x_next == line.length


def test_segment_at_boundaries():
    line = _line()
    at = lambda x: line.segment_at(x).index  # noqa: E731
    assert at(0.0) == 0 and at(99.999) == 0
    assert at(100.0) == 1                     # a boundary belongs to the segment starting there
    assert at(120.0) == 1 and at(121.5) == 1  # the joint belongs to the span before it
    assert at(122.0) == 2
    assert at(196.5) == 3 and at(197.0) == 4
    assert at(327.0) == 6                     # the line's end belongs to the last segment
    for bad in (-1e-9, 327.0 + 1e-9):
        with pytest.raises(ValueError, match=r"Line.segment_at.x = .* valid range is \[0, 327\]"):
            line.segment_at(bad)
    with pytest.raises(ValueError, match=r"Line.segment_at.x = nan is invalid: valid range is a finite"):
        line.segment_at(math.nan)


def test_on_bridge_next_bridge_and_bridges_between():
    line = _line()
    assert line.on_bridge(99.9) is None and line.on_bridge(100.0).index == 1 and line.on_bridge(120.0).index == 1
    assert line.on_bridge(121.0) is None       # in the joint: off the deck
    assert line.next_bridge(121.0).index == 3 and line.next_bridge(0.0).index == 1
    assert line.next_bridge(246.5) is None
    idx = lambda a, b: [p.index for p in line.bridges_between(a, b)]  # noqa: E731
    assert idx(0.0, 99.0) == [] and idx(0.0, 100.0) == [1]   # touching counts
    assert idx(120.0, 172.0) == [1, 3]
    assert idx(121.0, 171.0) == []                           # joint and track only
    assert idx(150.0, 400.0) == [3, 4, 5]
    assert idx(200.0, 200.0) == [4]
    with pytest.raises(ValueError, match="Line.bridges_between.x1"):
        line.bridges_between(10.0, 5.0)


def test_viaducts_and_frequencies():
    line = _line()
    (v,) = line.viaducts()
    assert v.n == 3 and v.x_start == 172.0 and v.x_end == 246.0
    assert [p.index for p in v.spans] == [3, 4, 5]
    assert len(line.viaducts(min_spans=1)) == 2 and line.viaducts(min_spans=4) == ()
    f = line.frequencies()
    assert f[0] == pytest.approx(BridgeParams().frequency(1), rel=1e-14)
    assert f[1] == f[2] == f[3] == pytest.approx((math.pi / 24) ** 2 * math.sqrt(29.43e9 * 5.0 / 30000) / (2 * math.pi))


def test_resonance_speeds_closed_form_hand_case():
    """The paper's span: f1 = (pi / 20)^2 sqrt(29.43e9 * 3.81 / 34088) / 2 pi = 7.12224 Hz (by hand),
    v_i = f1 * 20 / i = 142.445, 71.222, 47.482 m/s."""
    line = Line((Track(30.0), *viaduct(4, 20.0), Track(30.0)))
    (v,) = line.viaducts()
    assert v.f1 == pytest.approx(7.12224, rel=1e-5)
    assert v.resonance_speeds() == pytest.approx((142.445, 71.2224, 47.4816), rel=1e-5)
    assert resonance_speeds(5.0, 24.0, 4) == (120.0, 60.0, 40.0, 30.0)
    with pytest.raises(ValueError, match="resonance_speeds.f1"):
        resonance_speeds(0.0, 24.0)


# --------------------------------------------------------------------------- validation


@pytest.mark.parametrize("cls,name,value", [
    (Track, "length", 0.0), (Track, "length", -5.0), (Track, "length", 2e5), (Track, "length", math.nan),
    (Track, "kf", 0.0), (Track, "cf", -1.0), (Track, "length", "long"),
    (Bridge, "lb", 0.0), (Bridge, "lb", 600.0), (Bridge, "E", 1e6), (Bridge, "I", -1.0),
    (Bridge, "mass", 0.0), (Bridge, "damping", -1.0), (Bridge, "kf", -1.0), (Bridge, "cf", -1.0),
    (Bridge, "gap", -0.5), (Bridge, "gap", 150.0), (Bridge, "lb", True),
])
def test_segment_fields_named_in_errors(cls, name, value):
    kw = {"length": 10.0} if cls is Track else {}
    kw[name] = value
    with pytest.raises(ValueError) as e:
        cls(**kw)
    assert str(e.value).startswith(f"{cls.__name__}.{name} = ") and "valid range" in str(e.value)


def test_line_rules_named_in_errors():
    t, b = Track(50.0), Bridge()
    with pytest.raises(ValueError, match=r"Line.segments = \(\) is invalid: valid range is 1 to"):
        Line(())
    with pytest.raises(ValueError, match=r"Line.segments\[0\] = Bridge.*a Track \(the line starts"):
        Line((b, t))
    with pytest.raises(ValueError, match=r"Line.segments\[2\] = Bridge.*a Track \(the line ends"):
        Line((t, b, b))
    with pytest.raises(ValueError, match=r"Line.segments\[1\] = 'x' is invalid"):
        Line((t, "x", t))
    with pytest.raises(ValueError, match="Line.segments = "):
        Line(t)
    lm = l0_min(TrackParams().EI, TrackParams().kf)
    Line((Track(lm + END_MARGIN), b, Track(lm + END_MARGIN)))  # the shortest ends accepted
    with pytest.raises(ValueError, match=r"Line.segments\[0\].length = 5.0 is invalid: valid range is \[5.493"):
        Line((Track(5.0), b, t))
    with pytest.raises(ValueError, match=r"Line.segments\[2\].length = 5.0 .*= 4.493 m\)"):
        Line((t, b, Track(5.0)))
    with pytest.raises(ValueError, match=r"Line.segments\[2\].length = 10.0"):  # a softer bed needs more
        Line((t, b, Track(10.0, kf=1e6)))
    with pytest.raises(ValueError, match=r"Line.length = 100020.0 is invalid: valid range is \(0, 100000\]"):
        Line((Track(5e4), b, Track(5e4)))
    for name, value in (("rail_EI", 0.0), ("rail_EI", 1e11), ("rail_mass", -1.0), ("rail_damping", -1.0)):
        with pytest.raises(ValueError, match=rf"^Line.{name} = .* valid range is"):
            Line((t,), **{name: value})
    with pytest.raises(ValueError, match="Line.name = 3"):
        Line((t,), name=3)
    with pytest.raises(ValueError, match="viaduct.n = 0"):
        viaduct(0)


def test_train_fits_on_the_end_segments():
    line = LINE_PRESETS["paper"]
    two_ice3 = TrainParams(VEHICLE_PRESETS["ice3"][0], 2, 24.775)
    line.check_train(two_ice3)  # 55 >= 44.65 + 2 * 4.49
    assert line.max_train_length == pytest.approx(55.0 - 2 * 4.492680211742219)
    with pytest.raises(ValueError, match=r"Line.segments\[0\].length = 55.0 .*for a 69.42 m train"):
        line.check_train(TrainParams(VEHICLE_PRESETS["ice3"][0], 3, 24.775))
    for name in ("viaduct-10x24", "default"):  # four ICE3 coaches (Line-v0's longest train) fit
        LINE_PRESETS[name].check_train(TrainParams(VEHICLE_PRESETS["ice3"][0], 4, 24.775))


# --------------------------------------------------------------------------- files


def test_toml_round_trip(tmp_path):
    lines = [*LINE_PRESETS.values(), _line(), Line((Track(20.0, kf=5e7, cf=1e4),), rail_EI=7e6, rail_damping=2.0)]
    for k, line in enumerate(lines):
        p = tmp_path / f"line{k}.toml"
        save_line(line, p)
        back = load_line(p)
        assert back == line and back.length == line.length and back.name == line.name
    text = (tmp_path / "line2.toml").read_text()
    assert "repeat = 12" in text and text.count("[[segments]]") == 9  # the 12-span viaduct in one table
    assert [f.name for f in tmp_path.iterdir() if f.name.startswith(".")] == []  # no temporary file left


def test_hand_written_toml_and_rejections(tmp_path):
    p = tmp_path / "hand.toml"
    p.write_text('name = "two spans"\n[rail]\nEI = 8.6e6\n'
                 '[[segments]]\nkind = "track"\nlength = 60\n'
                 '[[segments]]\nkind = "bridge"\nrepeat = 2\nlb = 24\nI = 5\ngap = 0.5\n'
                 '[[segments]]\nkind = "track"\nlength = 60\n')
    line = load_line(p)
    assert line.length == 60 + 2 * 24.5 + 60 and len(line.bridges) == 2 and line.name == "two spans"
    cases = {
        "": r"no content; valid keys are \['name', 'rail', 'segments'\]",
        "speed = 3\n": r"unknown key\(s\) \['speed'\]",
        "[rail]\nEI = 1e6\nkf = 3\n": r"rail: unknown key\(s\) \['kf'\]",
        'name = "x"\n': "segments is missing",
        '[[segments]]\nkind = "track"\nlength = 60\nspan = 3\n':
            r"segments\[0\] \(track\): unknown key\(s\) \['span'\]",
        '[[segments]]\nlength = 60\n': r"segments\[0\]: kind = None is invalid",
        '[[segments]]\nkind = "tunnel"\nlength = 60\n': r"kind = 'tunnel' is invalid",
        '[[segments]]\nkind = "track"\nrepeat = 0\nlength = 60\n': "repeat = 0 is invalid",
        '[[segments]]\nkind = "track"\nlength = -60\n': r"segments\[0\]: Track.length = -60.0 is invalid",
        "segments = 3\n": "segments = 3 is invalid",
        "not toml ==": "not a valid TOML file",
        # issue 34, point 9: kN m^2 given as N m^2; a deck's mass in t/m
        '[rail]\nEI = 8600\n[[segments]]\nkind = "track"\nlength = 60\n':
            r"Line.rail_EI = 8600.0 is invalid: .*probably in other units",
        '[[segments]]\nkind = "track"\nlength = 60\n[[segments]]\nkind = "bridge"\nlb = 24\nmass = 34\n':
            r"segments\[1\]: Bridge.mass = 34.0 is invalid: .*probably in other units",
    }
    for text, pattern in cases.items():
        p.write_text(text)
        with pytest.raises(InputError, match=pattern) as e:
            load_line(p)
        assert str(p) in str(e.value)
    with pytest.raises(InputError, match="does not exist"):
        load_line(tmp_path / "missing.toml")
    with pytest.raises(ValueError, match="no content"):
        line_from_dict({})
    assert line_from_dict(line_to_dict(line)) == line


# --------------------------------------------------------------------------- span data and presets


def test_frequency_limits_formulae():
    assert frequency_limits(10.0) == pytest.approx((8.0, 94.76 * 10 ** -0.748))
    assert frequency_limits(20.0)[0] == 4.0 and frequency_limits(40.0)[0] == pytest.approx(23.58 * 40 ** -0.592)
    with pytest.raises(ValueError, match="frequency_limits.L"):
        frequency_limits(120.0)


@pytest.mark.parametrize("name", sorted(LINE_PRESETS))
def test_preset_spans_within_en1991_2_limits(name):
    for p in LINE_PRESETS[name].bridges:
        lo, hi = frequency_limits(p.segment.lb)
        assert lo < p.segment.frequency(1) < hi, (name, p.segment)


def test_typical_span_rule():
    for L in range(10, 61, 2):  # inside the EN 1991-2 limits over the rule's whole range
        b = typical_span(float(L))
        lo, hi = frequency_limits(b.lb)
        assert lo < b.frequency(1) < hi and b.damping_ratio == pytest.approx(0.01 + 0.0007 * max(0, 20 - L),
                                                                            rel=2e-3)
    # the rule passes through its two anchors (to its 3-figure rounding)
    a, b = typical_span(20.0), typical_span(50.0)
    assert a.EI == pytest.approx(29.43e9 * 3.81, rel=5e-3) and a.mass == pytest.approx(34088.0, rel=5e-3)
    assert b.EI == pytest.approx(35e9 * 51.3, rel=5e-3) and b.mass == pytest.approx(69000.0, rel=5e-3)
    with pytest.raises(ValueError, match="typical_span.lb"):
        typical_span(80.0)


def test_presets_shape():
    via = LINE_PRESETS["viaduct-10x24"]
    (v,) = via.viaducts()
    assert v.n == 10 and v.span.lb == 24.0 and len(via.bridges) == 10
    assert v.resonance_speeds() == pytest.approx(tuple(v.f1 * 24.0 / i for i in (1, 2, 3)))
    d = LINE_PRESETS["default"]
    singles = {p.segment.lb for p in d.bridges} - {p.segment.lb for w in d.viaducts() for p in w.spans}
    assert len(singles) >= 3 and len(d.viaducts()) >= 1 and d.viaducts()[0].n == 12
    # >= 3 km, and >= 30 s at 90 m/s even for an episode that ends as the last span is left behind
    assert d.length >= 3000.0 and d.bridges[-1].x_end / 90.0 >= 30.0
    for a, b in zip(d.segments, d.segments[1:]):  # plain track between the bridges
        assert isinstance(a, Track) or isinstance(b, Track) or a.same_span(b)
    assert line_preset("paper") is LINE_PRESETS["paper"]
    with pytest.raises(ValueError, match="valid presets are"):
        line_preset("nope")


def test_paper_preset_is_todays_default_env_geometry():
    from ttb_env.envs.task import Task

    sc = Task().base_scenario
    line = LINE_PRESETS["paper"]
    bridge, track = line.as_single_span()
    assert bridge == sc.bridge and track == sc.track and track.l0 == PAPER_APPROACH == 55.0
    assert line.length == sc.bridge.lb + 2 * sc.track.l0
    (p,) = line.bridges
    assert (p.x_start, p.x_end) == (sc.track.l0, sc.track.l0 + sc.bridge.lb)  # paper x = line x - l0
    with pytest.raises(ValueError, match="single-span model"):
        LINE_PRESETS["default"].as_single_span()


def test_a_small_line_file_cannot_build_a_huge_line(tmp_path, monkeypatch):
    """Issue 34, point 4: 6 000 tables of repeat = 100000 (348 KB) reached 4.9 GB before the segment limit was
    checked; the repeats are now counted before they are built, the tables and the file's size before parsing."""
    import tracemalloc

    import ttb_env.line as L

    p = tmp_path / "huge.toml"
    p.write_text('[[segments]]\nkind = "track"\nrepeat = 100000\nlength = 60\n' * 6000)
    tracemalloc.start()
    with pytest.raises(InputError, match=r"segments\[1\]: repeat = 100000 is invalid: the line would have 200000 "
                                         r"segments or more, valid is at most 100000"):
        load_line(p)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 100 * 2**20  # (the parsed tables, ~10 MB; not 6e8 segments)
    p.write_text('[[segments]]\nkind = "track"\nlength = 60\n' * (L.SEGMENTS_MAX + 1))
    with pytest.raises(InputError, match=r"segments holds 100001 tables, more than the 100000 segments"):
        load_line(p)
    monkeypatch.setattr(L, "LINE_FILE_MAX_BYTES", 1000)
    with pytest.raises(InputError, match=r"line file .* is \d+ bytes, more than the 1000 valid"):
        load_line(p)
