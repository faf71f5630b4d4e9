"""A railway line: plain track and simply supported bridge spans in a row, under one continuous rail.

The data model of a line with several bridges and viaducts (issue 16, point 1): validated,
immutable parameters and the geometry derived from them, and :class:`LineScenario` (a train over a
line), which the line solvers (``ttb_env.solver.line``, ``ttb_env.solver.batched_line``,
``ttb_env.solver.fem_line``) and the line environments take; ``docs/lines.md`` describes the model, the
rules and the presets, ``docs/method.md`` §9 the method.

Every field is in SI units (m, kg, N, s) and every object is validated on construction: a bad
value raises :class:`ValueError` naming the field, its value and the valid range, as in
:mod:`ttb_env.params`.

Coordinates: ``x`` [m] along the line from its start (the left clamped end of the rail);
segments follow each other without overlap or hole, so their positions derive from the order
and the lengths alone.  For a one-bridge line the paper's ``x`` (from the left bridge support)
is the line's ``x`` minus the first segment's length.

Objects
-------
``Track``      plain track: the rail on its bed (``kf``, ``cf``) on rigid ground, a length
``Bridge``     a simply supported span (its own ``lb``, ``E``, ``I``, mass, damping), the rail
               bed on its deck (``kf``, ``cf``), and the joint ``gap`` to the next segment
``Line``       the ordered segments and the rail shared by all of them (``rail_EI``, ...)
``Placed``     a segment with its position on a line
``Viaduct``    two or more equal spans in a row on a line
``LineScenario`` a train over a line: speed, start, solver settings, rail model (clamped or ring)

Functions: :func:`viaduct` (n equal spans), :func:`typical_span` (a representative span of a
high-speed line), :func:`frequency_limits` (EN 1991-2 Fig. 6.10), :func:`resonance_speeds`,
:func:`l0_min`.  Files: :func:`save_line` / :func:`load_line` (TOML).
Presets: :data:`LINE_PRESETS` (``paper``, ``viaduct-10x24``, ``default``).
"""

from __future__ import annotations

import bisect
import dataclasses
import math
import numbers
import os
from dataclasses import dataclass, field
from typing import Any

from .params import (DT_MAX_FRACTION_OF_PERIOD, DT_MIN_STEPS_PER_RAIL_EXCITATION, V_MAX, WRONG_UNITS, BridgeParams,
                     SolverParams, TrackParams, TrainParams, _fail, _finite, _nonneg, _plausible, _positive)

__all__ = ["Track", "Bridge", "Line", "Placed", "Viaduct", "viaduct", "typical_span", "frequency_limits",
           "resonance_speeds", "en1991_damping_ratio", "l0_min", "line_to_dict", "line_from_dict", "save_line",
           "load_line", "LINE_PRESETS", "line_preset", "L_MAX", "END_MARGIN", "GAP_MAX", "SEGMENTS_MAX",
           "SEGMENT_TYPES", "SPAN_ANCHORS", "TYPICAL_E", "PAPER_APPROACH", "LineScenario", "RAIL_MODELS",
           "psi_extent", "PSI_DECAY"]

_TRACK = TrackParams()  # the paper's rail and rail bed (both rails together): the defaults below

L_MAX = 1e5          #: longest line accepted [m] (100 km; a longer one is probably in other units)
GAP_MAX = 100.0      #: longest joint after a span [m] (longer: a Track segment)
SEGMENTS_MAX = 100_000  #: most segments in a line
#: largest line file read [bytes]: SEGMENTS_MAX tables of a few hundred bytes each (parsed before any check)
LINE_FILE_MAX_BYTES = 64 * 2**20
#: Margin [m] beyond Eq. (3) of the first and last segment: each is at least ``l0_min + END_MARGIN``
#: long (the same 1 m as ``ttb_env.envs.config.approach_length_auto``).
END_MARGIN = 1.0


def l0_min(rail_EI: float, kf: float) -> float:
    """Shortest rail beyond a bridge that stands for an infinite one, Eq. (3): ``2 pi (4 EI / kf)^(1/4)`` [m]."""
    return 2.0 * math.pi * (4.0 * rail_EI / kf) ** 0.25


# --------------------------------------------------------------------------- segments


@dataclass(frozen=True)
class Track:
    """Plain track: the rail on its viscoelastic bed on rigid ground (paper Eq. 2, outside the bridge).

    Attributes
    ----------
    length : float
        Length of the segment [m], in ``(0, 1e5]``.
    kf : float
        Rail-bed stiffness per unit length [N/m²] (both rails together).
    cf : float
        Rail-bed damping per unit length [N s/m²].
    """

    length: float
    kf: float = _TRACK.kf
    cf: float = _TRACK.cf
    kind: str = field(default="track", init=False)

    def __post_init__(self):
        _positive(self, "length", "m", L_MAX, WRONG_UNITS)
        _plausible(self, "kf")
        _plausible(self, "cf")

    @property
    def extent(self) -> float:
        """Length the segment takes on the line [m]."""
        return self.length


@dataclass(frozen=True)
class Bridge:
    """A simply supported uniform Euler–Bernoulli span (paper Eq. 1) and the rail bed on its deck.

    The span's fields and their bounds are those of :class:`~ttb_env.params.BridgeParams` (span at
    most 500 m).  After the span's far support comes a joint of length ``gap`` (a pier head or an
    abutment between two bearings): there the rail lies on the deck's bed on rigid support.

    Attributes
    ----------
    lb : float
        Span length ``l_b`` (support to support) [m].
    E : float
        Young's modulus ``E_b`` [Pa].
    I : float
        Second moment of area ``I_b`` [m⁴].
    mass : float
        Mass per unit length ``rho_b A_b`` [kg/m] (deck, ballast and track equipment).
    damping : float
        Viscous damping per unit length ``c_b A_b`` [N s/m²]; the damping ratio of mode ``i`` is
        ``damping / (2 mass omega_i)`` (:attr:`damping_ratio` for mode 1).
    kf : float
        Rail-bed stiffness per unit length on the deck [N/m²] (acts on ``u_r - u_b``, Eq. 2).
    cf : float
        Rail-bed damping per unit length on the deck [N s/m²].
    gap : float
        Length of the joint from this span's far support to the next segment [m], in ``[0, 100]``.
    """

    lb: float = 20.0
    E: float = 29.43e9
    I: float = 3.81
    mass: float = 34088.0
    damping: float = 0.0
    kf: float = _TRACK.kf
    cf: float = _TRACK.cf
    gap: float = 0.0
    kind: str = field(default="bridge", init=False)

    def __post_init__(self):
        try:
            p = BridgeParams(self.lb, self.E, self.I, self.mass, self.damping)
        except ValueError as exc:  # the same rule, named after this class
            msg = str(exc)
            if msg.startswith("BridgeParams."):
                msg = "Bridge." + msg[len("BridgeParams."):]
            raise ValueError(msg) from None
        for name in ("lb", "E", "I", "mass", "damping"):
            object.__setattr__(self, name, getattr(p, name))
        _plausible(self, "kf")
        _plausible(self, "cf")
        _nonneg(self, "gap", "m", GAP_MAX)

    @property
    def params(self) -> BridgeParams:
        """The span as the solver's :class:`~ttb_env.params.BridgeParams`."""
        return BridgeParams(self.lb, self.E, self.I, self.mass, self.damping)

    @property
    def EI(self) -> float:
        """Flexural rigidity ``E_b I_b`` [N m²]."""
        return self.E * self.I

    @property
    def extent(self) -> float:
        """Length the segment takes on the line, span plus joint [m]."""
        return self.lb + self.gap

    def frequency(self, i: int = 1) -> float:
        """Natural frequency of mode ``i`` [Hz] (:meth:`BridgeParams.frequency`)."""
        return self.params.frequency(i)

    @property
    def damping_ratio(self) -> float:
        """Damping ratio of mode 1, ``damping / (2 mass omega_1)`` [-]."""
        return self.damping / (2.0 * self.mass * 2.0 * math.pi * self.frequency(1))

    def same_span(self, other: "Bridge") -> bool:
        """Whether ``other`` has the same span: ``lb``, ``E``, ``I``, mass and damping (bed and gap aside)."""
        return isinstance(other, Bridge) and self.params == other.params


SEGMENT_TYPES = {"track": Track, "bridge": Bridge}


def viaduct(n: int, span: float = 24.0, gap: float = 0.0, **fields) -> tuple:
    """``n`` equal simply supported spans in a row: a tuple of ``n`` :class:`Bridge` segments.

    ``span`` is each span's ``lb`` [m]; ``gap`` [m] the joint after every span (the last one's
    included); ``fields`` the other :class:`Bridge` fields (``E``, ``I``, ``mass``, ``damping``,
    ``kf``, ``cf``).  Splice the result into a line's segments: ``(Track(200), *viaduct(10), Track(200))``.
    """
    if isinstance(n, bool) or not isinstance(n, numbers.Integral) or not 1 <= n <= SEGMENTS_MAX:
        _fail("viaduct", "n", n, f"an integer in [1, {SEGMENTS_MAX}]")
    b = Bridge(lb=span, gap=gap, **fields)
    return (b,) * int(n)


# --------------------------------------------------------------------------- span data


def frequency_limits(L: float) -> tuple:
    """EN 1991-2:2003 §6.4.4, Fig. 6.10: ``(lower, upper)`` limits of a span's first natural frequency [Hz].

    Upper ``94.76 L^-0.748``; lower ``80 / L`` for ``4 <= L <= 20`` m and ``23.58 L^-0.592`` for
    ``20 < L <= 100`` m (``L`` the span [m]).  Within them the code's simplified dynamic checks
    apply; outside them a dynamic analysis is required.
    """
    v = _finite("frequency_limits", "L", L)
    if not 4.0 <= v <= 100.0:
        _fail("frequency_limits", "L", L, "[4, 100] [m] (the range of EN 1991-2 Fig. 6.10)")
    lower = 80.0 / v if v <= 20.0 else 23.58 * v ** -0.592
    return lower, 94.76 * v ** -0.748


#: The two published spans :func:`typical_span` interpolates: (span [m], EI [N m²], mass [kg/m]).
#: The paper's 20 m prestressed-concrete span (Biondi et al. 2005 §5, after Cheng et al., its Ref. 13)
#: and the 50 m high-speed-railway span of Xia, Zhang & De Roeck (2003), as tabulated in Cantero's TTB-2D (2022).
SPAN_ANCHORS = ((20.0, 29.43e9 * 3.81, 34088.0), (50.0, 35e9 * 51.3, 69000.0))
TYPICAL_E = 35e9  #: Young's modulus of the typical spans [Pa] (EN 1992-1-1 Table 3.1, C40/50 E_cm)


def _power_law(k):
    (l1, *a), (l2, *b) = SPAN_ANCHORS
    expo = math.log(b[k] / a[k]) / math.log(l2 / l1)
    return lambda L: a[k] * (L / l1) ** expo


def en1991_damping_ratio(L: float) -> float:
    """EN 1991-2 Table 6.6 lower limit of the damping ratio of a prestressed-concrete span [-]:
    ``1 % + 0.07 % (20 - L)`` below 20 m, 1 % from 20 m (``L`` the span [m])."""
    return 0.01 + 0.0007 * max(0.0, 20.0 - L)


def typical_span(lb: float, gap: float = 0.0, **bed) -> Bridge:
    """A representative prestressed-concrete span of a high-speed line, ``10 <= lb <= 60`` m.

    ``EI`` and mass per length follow power laws of the span through :data:`SPAN_ANCHORS` (the
    paper's 20 m span and Xia et al.'s 50 m span: ``EI ~ lb^3.03``, ``mass ~ lb^0.77``), rounded to
    three significant figures; ``E`` = :data:`TYPICAL_E`; the viscous damping gives mode 1 the
    damping ratio of EN 1991-2 Table 6.6 (:func:`en1991_damping_ratio`).  The first frequency then
    lies inside the EN 1991-2 limits (:func:`frequency_limits`) over the whole range.  ``bed``:
    the deck's ``kf`` and ``cf`` (default: those of the paper's track).
    """
    L = _finite("typical_span", "lb", lb)
    if not 10.0 <= L <= 60.0:
        _fail("typical_span", "lb", lb, "[10, 60] [m] (the range the two anchor spans support)")
    ei, m = _power_law(0)(L), _power_law(1)(L)
    sig = lambda x: float(f"{x:.3g}")  # noqa: E731
    I_, m = sig(ei / TYPICAL_E), sig(m)
    f1 = BridgeParams(L, TYPICAL_E, I_, m).frequency(1)
    c = sig(2.0 * en1991_damping_ratio(L) * m * 2.0 * math.pi * f1)
    return Bridge(lb=L, E=TYPICAL_E, I=I_, mass=m, damping=c, gap=gap, **bed)


def resonance_speeds(f1: float, length: float, n: int = 3) -> tuple:
    """``(f1 L / 1, f1 L / 2, ..., f1 L / n)`` [m/s]: the speeds at which a load crosses ``length`` [m]
    in a whole number ``i`` of periods of a ``f1`` [Hz] mode (with ``length`` a viaduct's span: the
    resonance of repeated spans, issue 16; with the train's repeated length: the classic one)."""
    f = _finite("resonance_speeds", "f1", f1)
    L = _finite("resonance_speeds", "length", length)
    if f <= 0 or L <= 0:
        _fail("resonance_speeds", "f1" if f <= 0 else "length", f1 if f <= 0 else length, "(0, inf)")
    if isinstance(n, bool) or not isinstance(n, numbers.Integral) or n < 1:
        _fail("resonance_speeds", "n", n, "an integer >= 1")
    return tuple(f * L / i for i in range(1, int(n) + 1))


# --------------------------------------------------------------------------- the line


@dataclass(frozen=True)
class Placed:
    """A segment of a line with its position.

    Attributes
    ----------
    index : int
        Its index in ``Line.segments``.
    segment : Track | Bridge
    x_start : float
        Start [m] (a bridge's left support).
    x_end : float
        End of the track, or of the deck (the bridge's right support) [m].
    x_next : float
        Start of the next segment [m]: ``x_end`` plus a bridge's ``gap``.
    """

    index: int
    segment: Any
    x_start: float
    x_end: float
    x_next: float

    @property
    def is_bridge(self) -> bool:
        return isinstance(self.segment, Bridge)

    def contains(self, x: float) -> bool:
        """Whether ``x`` [m] lies on the segment's own extent ``[x_start, x_end]`` (a joint excluded)."""
        return self.x_start <= x <= self.x_end


@dataclass(frozen=True)
class Viaduct:
    """Two or more spans of the same span data in a row on a line (joints between them allowed).

    Attributes
    ----------
    spans : tuple of Placed
        The placed spans, in order.
    """

    spans: tuple

    @property
    def n(self) -> int:
        """Number of spans."""
        return len(self.spans)

    @property
    def span(self) -> Bridge:
        """The first span (all have its span data)."""
        return self.spans[0].segment

    @property
    def x_start(self) -> float:
        """Left support of the first span [m]."""
        return self.spans[0].x_start

    @property
    def x_end(self) -> float:
        """Right support of the last span [m]."""
        return self.spans[-1].x_end

    @property
    def f1(self) -> float:
        """First natural frequency of each span [Hz]."""
        return self.span.frequency(1)

    def resonance_speeds(self, n: int = 3) -> tuple:
        """``v_i = f1 lb / i`` [m/s], ``i = 1..n`` (:func:`resonance_speeds` with the span ``lb``)."""
        return resonance_speeds(self.f1, self.span.lb, n)


@dataclass(frozen=True)
class Line:
    """An ordered sequence of plain-track and bridge segments under one continuous rail.

    The rail (the two rails lumped into one beam, per-rail values doubled) runs over the whole
    line and is clamped at both ends, ``x = 0`` and ``x = length``; its bed is each segment's.

    Rules (checked on construction): at least one segment, at most :data:`SEGMENTS_MAX`; each a
    :class:`Track` or a :class:`Bridge`; total length at most :data:`L_MAX` (100 km); the first and
    the last segment plain track at least ``l0_min + END_MARGIN`` long, ``l0_min`` from Eq. (3)
    with that segment's ``kf`` (the clamped end stands for an infinite rail, with 1 m to spare).
    A train starts and ends on plain track when both end segments are also at least its length
    plus ``2 l0_min`` long (:meth:`check_train`, the environments' rule for the approach today).

    Attributes
    ----------
    segments : tuple of Track | Bridge
        The segments from the start of the line (a list is accepted and stored as a tuple).
    rail_EI : float
        Rail flexural rigidity ``E_r I_r`` [N m²].
    rail_mass : float
        Rail mass per unit length ``rho_r A_r`` [kg/m].
    rail_damping : float
        Rail viscous damping per unit length ``c_r A_r`` [N s/m²].
    name : str
        A label (presets carry theirs).
    """

    segments: tuple
    rail_EI: float = _TRACK.EI
    rail_mass: float = _TRACK.mass
    rail_damping: float = _TRACK.damping
    name: str = ""

    def __post_init__(self):
        segs = self.segments
        if isinstance(segs, (Track, Bridge)) or isinstance(segs, (str, bytes, dict)) or not hasattr(segs, "__iter__"):
            _fail("Line", "segments", segs, "a sequence of Track and Bridge segments")
        segs = tuple(segs)
        object.__setattr__(self, "segments", segs)
        if not 1 <= len(segs) <= SEGMENTS_MAX:
            _fail("Line", "segments", segs if len(segs) < 4 else f"<{len(segs)} segments>",
                  f"1 to {SEGMENTS_MAX} segments")
        for k, s in enumerate(segs):
            if not isinstance(s, (Track, Bridge)):
                _fail("Line", f"segments[{k}]", s, "a Track or a Bridge")
        for name in ("rail_EI", "rail_mass", "rail_damping"):
            _plausible(self, name)
        if not isinstance(self.name, str):
            _fail("Line", "name", self.name, "a string")
        for k in (0, len(segs) - 1):
            s = segs[k]
            where = "starts" if k == 0 else "ends"
            if not isinstance(s, Track):
                _fail("Line", f"segments[{k}]", s, f"a Track (the line {where} on plain track)")
            need = self._end_min(s)
            if s.length < need:
                _fail("Line", f"segments[{k}].length", s.length,
                      f"[{need:.4g}, {L_MAX:g}] [m] (the line {where} on plain track at least l0_min + "
                      f"{END_MARGIN:g} m long; Eq. 3: l0_min = 2 pi (4 rail_EI / kf)^(1/4) = "
                      f"{l0_min(self.rail_EI, s.kf):.4g} m)")
        starts, x = [], 0.0
        for s in segs:
            starts.append(x)
            x += s.extent
        if x > L_MAX:
            _fail("Line", "length", x, f"(0, {L_MAX:g}] [m]{WRONG_UNITS}")
        placed = tuple(Placed(k, s, x0, x0 + (s.lb if isinstance(s, Bridge) else s.length),
                              starts[k + 1] if k + 1 < len(segs) else x)
                       for k, (s, x0) in enumerate(zip(segs, starts)))
        bridges = tuple(p for p in placed if p.is_bridge)
        # derived geometry, kept out of the fields (equality and hashing are the fields')
        object.__setattr__(self, "_length", x)
        object.__setattr__(self, "_starts", tuple(starts))
        object.__setattr__(self, "_placed", placed)
        object.__setattr__(self, "_bridges", bridges)
        object.__setattr__(self, "_b_starts", tuple(p.x_start for p in bridges))
        object.__setattr__(self, "_b_ends", tuple(p.x_end for p in bridges))

    def _end_min(self, s: Track) -> float:
        return l0_min(self.rail_EI, s.kf) + END_MARGIN

    # ---------------------------------------------------------------- geometry

    @property
    def length(self) -> float:
        """Total length [m] (segments and joints)."""
        return self._length

    @property
    def placed(self) -> tuple:
        """Every segment with its position (:class:`Placed`), in order."""
        return self._placed

    @property
    def bridges(self) -> tuple:
        """The bridge spans with their positions (:class:`Placed`), in order (viaduct spans included)."""
        return self._bridges

    def segment_at(self, x: float) -> Placed:
        """The segment at ``x`` [m]: the one with ``x_start <= x < x_next`` (a point in a joint belongs
        to the span before it; a boundary to the segment that starts there; ``x = length`` to the last)."""
        v = _finite("Line.segment_at", "x", x)
        if not 0.0 <= v <= self._length:
            _fail("Line.segment_at", "x", x, f"[0, {self._length:g}] [m]")
        k = bisect.bisect_right(self._starts, v) - 1
        return self._placed[k]

    def on_bridge(self, x: float):
        """The span whose deck ``[x_start, x_end]`` contains ``x`` [m] (supports included), or None."""
        v = _finite("Line.on_bridge", "x", x)
        k = bisect.bisect_left(self._b_ends, v)
        if k < len(self._bridges) and self._bridges[k].x_start <= v:
            return self._bridges[k]
        return None

    def next_bridge(self, x: float):
        """The span ``x`` [m] is on, else the first one ahead of ``x``; None past the last span's deck."""
        v = _finite("Line.next_bridge", "x", x)
        k = bisect.bisect_left(self._b_ends, v)
        return self._bridges[k] if k < len(self._bridges) else None

    def bridges_between(self, x0: float, x1: float) -> tuple:
        """The spans whose deck ``[x_start, x_end]`` meets ``[x0, x1]`` [m] (touching counts), in order."""
        a = _finite("Line.bridges_between", "x0", x0)
        b = _finite("Line.bridges_between", "x1", x1)
        if b < a:
            _fail("Line.bridges_between", "x1", x1, f"[x0 = {a:g}, inf) [m]")
        lo = bisect.bisect_left(self._b_ends, a)      # first deck ending at or after x0
        hi = bisect.bisect_right(self._b_starts, b)   # decks starting at or before x1
        return self._bridges[lo:hi]

    def frequencies(self, i: int = 1) -> tuple:
        """Natural frequency of mode ``i`` of each span [Hz], in the order of :attr:`bridges`."""
        return tuple(p.segment.frequency(i) for p in self._bridges)

    def viaducts(self, min_spans: int = 2) -> tuple:
        """Runs of at least ``min_spans`` consecutive segments that are spans with the same span data
        (:meth:`Bridge.same_span`), as :class:`Viaduct` objects, in order."""
        if isinstance(min_spans, bool) or not isinstance(min_spans, numbers.Integral) or min_spans < 1:
            _fail("Line.viaducts", "min_spans", min_spans, "an integer >= 1")
        out, run = [], []
        for p in self._placed:
            if p.is_bridge and run and run[-1].segment.same_span(p.segment):
                run.append(p)
                continue
            if len(run) >= min_spans:
                out.append(Viaduct(tuple(run)))
            run = [p] if p.is_bridge else []
        if len(run) >= min_spans:
            out.append(Viaduct(tuple(run)))
        return tuple(out)

    # ---------------------------------------------------------------- the train

    @property
    def l0_min_ends(self) -> tuple:
        """Eq. (3)'s ``l0_min`` [m] on the first and on the last segment (their ``kf``)."""
        return (l0_min(self.rail_EI, self.segments[0].kf), l0_min(self.rail_EI, self.segments[-1].kf))

    @property
    def max_train_length(self) -> float:
        """Longest train (first to last axle) [m] that starts and ends on plain track (:meth:`check_train`)."""
        a, b = self.l0_min_ends
        return min(self.segments[0].length - 2.0 * a, self.segments[-1].length - 2.0 * b)

    def check_train(self, train) -> None:
        """Refuse a train (a :class:`~ttb_env.params.TrainParams` or its length [m]) that cannot start and
        end on plain track: both end segments must be at least its length plus ``2 l0_min`` long (its last
        axle ``l0_min`` from the clamp, its first ``l0_min`` before the first bridge; likewise at the end)."""
        length = _finite("Line.check_train", "train", getattr(train, "length", train))
        if length < 0:
            _fail("Line.check_train", "train", train, "a train length >= 0 [m]")
        for k, lm in zip((0, len(self.segments) - 1), self.l0_min_ends):
            need = length + 2.0 * lm
            if self.segments[k].length < need:
                _fail("Line", f"segments[{k}].length", self.segments[k].length,
                      f"[{need:.4g}, {L_MAX:g}] [m] for a {length:.4g} m train (train length + 2 l0_min, "
                      f"l0_min = {lm:.4g} m)")

    def as_single_span(self):
        """``(BridgeParams, TrackParams)`` of a line that is today's model: one span between two equal
        approaches, one rail bed throughout and no joint (``TrackParams.l0`` = the approach length).
        Any other line raises ``ValueError``."""
        s = self.segments
        ok = (len(s) == 3 and isinstance(s[1], Bridge) and s[1].gap == 0.0 and s[0].length == s[2].length
              and s[0].kf == s[1].kf == s[2].kf and s[0].cf == s[1].cf == s[2].cf)
        if not ok:
            _fail("Line", "segments", f"<{len(s)} segments>",
                  "Track(l0), Bridge(gap=0), Track(l0) with one kf and cf, for the single-span model")
        track = TrackParams(self.rail_EI, self.rail_mass, self.rail_damping, s[0].kf, s[0].cf, s[0].length)
        return s[1].params, track

    def replace(self, **changes) -> "Line":
        """Copy with fields replaced (validated again)."""
        return dataclasses.replace(self, **changes)


# --------------------------------------------------------------------------- a passage over a line

RAIL_MODELS = ("clamped", "ring")  #: rail bases of the line solver (``docs/method.md`` §9)
#: The pseudo-static shapes of a span are cut where ``e^(-lam d)`` (their decay) is below ``e^-PSI_DECAY``.
PSI_DECAY = 40.0
LEAD_DEFAULT = 40.0   #: default ``LineScenario.lead`` [m]
TRAIL_DEFAULT = 40.0  #: default ``LineScenario.trail`` [m]


def psi_extent(rail_EI: float, kf: float) -> float:
    """Length [m] beyond each support over which a span's pseudo-static shapes are kept:
    ``PSI_DECAY / lam`` with ``lam = (kf / 4 rail_EI)^(1/4)`` (28.6 m for the paper's rail and bed;
    beyond it they are below ``e^-40`` of their value at the support)."""
    return PSI_DECAY / (kf / (4.0 * rail_EI)) ** 0.25


@dataclass(frozen=True)
class LineScenario:
    """A train passing over a :class:`Line`: what the line solver (``ttb_env.solver.line``) simulates.

    Attributes
    ----------
    line : Line
        The line; its rail bed must be one ``kf``, ``cf`` along the whole line (the rail modes are
        those of a uniform bed).
    train : TrainParams
        The train (default: the paper's five sprung-mass vehicles).
    speed : float
        Train speed ``v`` [m/s], in ``[0, V_MAX]``.
    x_start : float or None
        Line coordinate ``x`` [m] of the first axle at ``t = 0``, in ``[-1e3, line.length]``; ``None`` = 0
        (the paper's convention: the first axle at the rail's left end, the others on rigid ground).
    solver : SolverParams
        ``mb`` modes per span, ``mr`` rail modes, ``dt``, ``initial`` and ``n_quad`` as for one bridge
        (``window`` must be ``"rail"``).
    rail : str
        ``"clamped"``: the rail of the whole line, clamped at both ends, in its clamped–clamped modes
        (one span between two approaches is then exactly the paper's model); ``"ring"``: the rail in
        the Fourier modes of a ring of circumference ``ring_length`` laid along the line (periodic,
        standing for an infinite rail), and only the spans near the train in the model (see
        ``lead``, ``trail``), so that the cost does not grow with the line.
    ring_length : float or None
        Circumference ``P`` [m] of the ring (``rail = "ring"``); ``None`` = :meth:`ring_length_min`
        rounded up to 10 m.  Must be at least :meth:`ring_length_min`.
    lead, trail : float
        With ``rail = "ring"``: a span is in the model while its pseudo-static support
        (``[x_start - L_psi, x_end + L_psi]``, :func:`psi_extent`) meets
        ``[x_last_axle - trail, x_first_axle + lead]`` [m]; each at least ``l0_min`` (Eq. 3).
    """

    line: Line
    train: Any = None
    speed: float = 20.0
    x_start: Any = None
    solver: Any = None
    rail: str = "clamped"
    ring_length: Any = None
    lead: float = LEAD_DEFAULT
    trail: float = TRAIL_DEFAULT

    def __post_init__(self):
        if not isinstance(self.line, Line):
            _fail("LineScenario", "line", self.line, "a Line")
        if self.train is None:
            object.__setattr__(self, "train", TrainParams())
        if self.solver is None:
            object.__setattr__(self, "solver", SolverParams())
        if not isinstance(self.train, TrainParams):
            _fail("LineScenario", "train", self.train, "a TrainParams")
        if not isinstance(self.solver, SolverParams):
            _fail("LineScenario", "solver", self.solver, "a SolverParams")
        _nonneg(self, "speed", "m/s", V_MAX)
        line, sp = self.line, self.solver
        if self.x_start is not None:
            v = _finite("LineScenario", "x_start", self.x_start)
            if not -1e3 <= v <= line.length:
                _fail("LineScenario", "x_start", v, f"[-1000, {line.length:g}] [m]")
            object.__setattr__(self, "x_start", v)
        if self.rail not in RAIL_MODELS:
            _fail("LineScenario", "rail", self.rail, f"one of {list(RAIL_MODELS)}")
        if sp.window != "rail":
            _fail("LineScenario", "solver.window", sp.window, "'rail' (Eq. 32's bridge window is for one span)")
        s0 = line.segments[0]
        for k, s in enumerate(line.segments):
            for name in ("kf", "cf"):
                if getattr(s, name) != getattr(s0, name):
                    _fail("LineScenario", f"line.segments[{k}].{name}", getattr(s, name),
                          f"{getattr(s0, name):g} (segments[0].{name}): the line solver takes one rail bed along "
                          f"the line")
        lmin = l0_min(line.rail_EI, s0.kf)
        for name in ("lead", "trail"):
            _positive(self, name, "m", L_MAX)
            if getattr(self, name) < lmin:
                _fail("LineScenario", name, getattr(self, name), f"[{lmin:.4g}, {L_MAX:g}] [m] (at least l0_min, Eq. 3)")
        if self.ring_length is not None:
            P = _finite("LineScenario", "ring_length", self.ring_length)
            need = self.ring_length_min()
            if not need <= P <= L_MAX:
                _fail("LineScenario", "ring_length", P,
                      f"[{need:.4g}, {L_MAX:g}] [m] (train length + lead + trail + twice the longest span with its "
                      f"pseudo-static support)")
            object.__setattr__(self, "ring_length", P)
        if line.bridges:
            f_top = max(p.segment.frequency(sp.mb) for p in line.bridges)
            dt_max = DT_MAX_FRACTION_OF_PERIOD / f_top
            if sp.dt > dt_max:
                _fail("SolverParams", "dt", sp.dt, f"(0, {dt_max:.4g}] [s] (half the period of span mode "
                                                   f"mb={sp.mb}, {f_top:.4g} Hz; lower mb or dt)")
        if self.speed > 0:
            k_top = self.rail_wavenumber_max()
            f_ex = self.speed * k_top / (2.0 * math.pi)
            dt_max = 1.0 / (DT_MIN_STEPS_PER_RAIL_EXCITATION * f_ex)
            if sp.dt > dt_max:
                _fail("SolverParams", "dt", sp.dt,
                      f"(0, {dt_max:.4g}] [s] at v = {self.speed:g} m/s ({DT_MIN_STEPS_PER_RAIL_EXCITATION} steps "
                      f"per period of the {f_ex:.4g} Hz at which an axle excites rail mode mr={sp.mr}; lower mr or dt)")

    @property
    def x0(self) -> float:
        """Line coordinate of the first axle at ``t = 0`` [m]."""
        return 0.0 if self.x_start is None else self.x_start

    @property
    def axle_window(self) -> tuple:
        """``(0, length)`` [m]: an axle loads the rail while on the line (Eq. 6), else rests on rigid ground."""
        return (0.0, self.line.length)

    @property
    def L_psi(self) -> float:
        """Extent [m] of the spans' pseudo-static shapes beyond their supports (:func:`psi_extent`)."""
        return psi_extent(self.line.rail_EI, self.line.segments[0].kf)

    def ring_length_min(self) -> float:
        """Shortest ring [m]: train length + lead + trail + 2 (longest span + 2 L_psi), so that the spans
        in the model never overlap on the ring."""
        lb_max = max((p.segment.lb for p in self.line.bridges), default=0.0)
        return self.train.length + self.lead + self.trail + 2.0 * (lb_max + 2.0 * self.L_psi)

    @property
    def P(self) -> float:
        """Ring circumference [m] in use (``rail = "ring"``)."""
        if self.ring_length is not None:
            return self.ring_length
        return 10.0 * math.ceil(self.ring_length_min() / 10.0)

    def rail_wavenumber_max(self) -> float:
        """Wavenumber [1/m] of the highest rail mode kept: ``(mr + 1/2) pi / L`` clamped (``L`` the line's
        length), ``2 pi floor(mr / 2) / P`` on the ring (at least its first harmonic)."""
        mr = self.solver.mr
        if self.rail == "clamped":
            return (mr + 0.5) * math.pi / self.line.length
        return 2.0 * math.pi * max(1, mr // 2) / self.P

    def replace(self, **changes) -> "LineScenario":
        """Copy with fields replaced (validated again)."""
        return dataclasses.replace(self, **changes)


# --------------------------------------------------------------------------- TOML files

_TOP_KEYS = ("name", "rail", "segments")
_RAIL_KEYS = {"EI": "rail_EI", "mass": "rail_mass", "damping": "rail_damping"}
REPEAT_KEY = "repeat"


def _seg_fields(cls) -> list:
    return [f.name for f in dataclasses.fields(cls) if f.init]


def line_to_dict(line: Line) -> dict:
    """Plain nested dict of a line (TOML-ready): ``name``, ``rail`` (``EI``, ``mass``, ``damping``) and
    ``segments`` (tables with ``kind``; a run of equal consecutive segments becomes one table with
    ``repeat = n``)."""
    segs, k, s = [], 0, line.segments
    while k < len(s):
        n = 1
        while k + n < len(s) and s[k + n] == s[k]:
            n += 1
        d = {"kind": s[k].kind}
        if n > 1:
            d[REPEAT_KEY] = n
        d.update({name: getattr(s[k], name) for name in _seg_fields(type(s[k]))})
        segs.append(d)
        k += n
    return {"name": line.name, "rail": {key: getattr(line, attr) for key, attr in _RAIL_KEYS.items()},
            "segments": segs}


def line_from_dict(d: dict) -> Line:
    """Inverse of :func:`line_to_dict`; unknown keys, a missing ``segments`` or ``kind`` and empty content
    raise ``ValueError`` naming the key."""
    if not isinstance(d, dict) or not d:
        raise ValueError(f"line: no content; valid keys are {list(_TOP_KEYS)}")
    unknown = sorted(set(d) - set(_TOP_KEYS))
    if unknown:
        raise ValueError(f"line: unknown key(s) {unknown}; valid keys are {list(_TOP_KEYS)}")
    kw = {}
    if "name" in d:
        kw["name"] = d["name"]
    rail = d.get("rail", {})
    if not isinstance(rail, dict):
        raise ValueError(f"line: rail = {rail!r} is invalid: valid is a table of keys {list(_RAIL_KEYS)}")
    unknown = sorted(set(rail) - set(_RAIL_KEYS))
    if unknown:
        raise ValueError(f"line: rail: unknown key(s) {unknown}; valid keys are {list(_RAIL_KEYS)}")
    kw.update({_RAIL_KEYS[k]: v for k, v in rail.items()})
    if "segments" not in d:
        raise ValueError("line: segments is missing: give at least one [[segments]] table")
    tables = d["segments"]
    if not isinstance(tables, list) or not tables or not all(isinstance(t, dict) for t in tables):
        raise ValueError(f"line: segments = {tables!r} is invalid: valid is a non-empty array of tables "
                         f"([[segments]])")
    if len(tables) > SEGMENTS_MAX:
        raise ValueError(f"line: segments holds {len(tables)} tables, more than the {SEGMENTS_MAX} segments of a "
                         f"line")
    segs = []
    for k, t in enumerate(tables):
        where = f"line: segments[{k}]"
        t = dict(t)
        kind = t.pop("kind", None)
        if kind not in SEGMENT_TYPES:
            raise ValueError(f"{where}: kind = {kind!r} is invalid: valid is one of {list(SEGMENT_TYPES)}")
        cls = SEGMENT_TYPES[kind]
        n = t.pop(REPEAT_KEY, 1)
        if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= SEGMENTS_MAX:
            raise ValueError(f"{where}: {REPEAT_KEY} = {n!r} is invalid: valid is an integer in [1, {SEGMENTS_MAX}]")
        if len(segs) + n > SEGMENTS_MAX:  # (before the repeats are built: a small file may ask for 1e9)
            raise ValueError(f"{where}: {REPEAT_KEY} = {n!r} is invalid: the line would have {len(segs) + n} "
                             f"segments or more, valid is at most {SEGMENTS_MAX}")
        names = _seg_fields(cls)
        unknown = sorted(set(t) - set(names))
        if unknown:
            raise ValueError(f"{where} ({kind}): unknown key(s) {unknown}; valid keys are "
                             f"{['kind', REPEAT_KEY] + names}")
        try:
            seg = cls(**t)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{where}: {exc}") from None
        segs.extend([seg] * n)
    return Line(tuple(segs), **kw)


def save_line(line: Line, path) -> None:
    """Write a line to a TOML file atomically (:func:`ttb_env.io.atomic_write_text`)."""
    import tomli_w

    from .io import atomic_write_text

    if not isinstance(line, Line):
        _fail("save_line", "line", line, "a Line")
    atomic_write_text(path, tomli_w.dumps(line_to_dict(line)))


def load_line(path) -> Line:
    """Read a line from a TOML file written by :func:`save_line` (or by hand); a missing, unreadable,
    corrupt or invalid file raises :class:`ttb_env.io.InputError` (a ``ValueError``) naming the file."""
    from .io import InputError, read_toml

    name = os.fspath(path)
    d = read_toml(name, "line file", max_bytes=LINE_FILE_MAX_BYTES)
    try:
        return line_from_dict(d)
    except ValueError as exc:
        raise InputError(f"{name}: {exc}") from None


# --------------------------------------------------------------------------- presets

#: Approach length of today's default environment [m]: ``approach_length_auto(train length, l0_min)``
#: of ``ttb_env/envs/config.py`` = ``max(40, ceil(L_train + 2 l0_min + 1))`` with two ICE3 coaches,
#: ``L_train = 24.775 + 19.875 = 44.65`` m (car length, then the first to last axle of one car), and
#: ``l0_min = 2 pi (4 * 8.6e6 / 1.316e8)^(1/4) = 4.4927`` m: ``ceil(54.635) = 55``.
PAPER_APPROACH = 55.0


def _paper() -> Line:
    return Line((Track(PAPER_APPROACH), Bridge(), Track(PAPER_APPROACH)), name="paper")


def _viaduct_10x24() -> Line:
    span = typical_span(24.0, gap=1.0)
    return Line((Track(200.0), *(span,) * 10, Track(200.0)), name="viaduct-10x24")


def _default() -> Line:
    return Line((
        Track(300.0),
        typical_span(15.0),
        Track(500.0),
        typical_span(25.0),
        Track(650.0),
        *(typical_span(30.0, gap=1.0),) * 12,
        Track(1000.0),
        typical_span(40.0),
        Track(400.0),
    ), name="default")


#: Preset lines by name (immutable objects); sources and data in ``docs/lines.md``.
LINE_PRESETS = {"paper": _paper(), "viaduct-10x24": _viaduct_10x24(), "default": _default()}


def line_preset(name: str) -> Line:
    """The preset line ``name`` (a key of :data:`LINE_PRESETS`)."""
    if name not in LINE_PRESETS:
        raise ValueError(f"line = {name!r} is invalid: valid presets are {sorted(LINE_PRESETS)}")
    return LINE_PRESETS[name]
