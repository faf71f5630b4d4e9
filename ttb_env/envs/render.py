"""``rgb_array`` rendering: the train on the deformed track and bridge (matplotlib, Agg).

One span (``TrainTrackBridge-v0`` and the other single-span ids): the whole model, approach rail, span
and departure rail.  A line (``Line-v0``, ``Viaduct-v0``: ``task.line`` set): a window of the line that
follows the train (:func:`line_window`), every span in it as a deck with its supports (spans not in the
solver's model drawn undeformed), plain track elsewhere, and an overview strip of the whole line.
"""

from __future__ import annotations

import numpy as np

#: the line's window [m]: from this far behind the last axle to this far ahead of the first
LINE_BEHIND, LINE_AHEAD = 40.0, 60.0
#: drawing levels: rail, deck (deflections are drawn exaggerated about them)
RAIL_Y, DECK_Y = 0.0, -1.2


def render_rgb(env, solver=None, width_px: int = 960, height_px: int = 400) -> np.ndarray:
    """Draw the current state of ``env`` (held by ``solver``, an exact solver of its episode; default
    ``env.solver``); returns an ``(H, W, 3)`` uint8 array.

    Deflections are exaggerated by a power of ten chosen from the largest deflection of the running
    surface in the picture (0.6 m of drawing for it), shown in the legend and the title; over a line the
    decks have their own factor, chosen alike from their deflection (at least the rail's).
    """
    s = env.solver if solver is None else solver
    line = _line_of(env)
    if line is not None:
        return _render_line(env, s, line, width_px, height_px)
    sc = env.scenario
    lb, l0 = sc.bridge.lb, sc.track.l0
    x = np.linspace(-l0, lb + l0, 600)
    ur = _running_surface(s, x)
    xb = np.linspace(0, lb, 200)
    ub = s.bridge_displacement(xb)
    exag = _exaggeration(ur)
    fig = _figure(width_px, height_px)
    ax = fig.add_axes([0.04, 0.12, 0.94, 0.78])
    rail_y, deck_y = RAIL_Y, DECK_Y
    ax.plot(x, rail_y - exag * ur, color="0.25", lw=1.5, label=f"rail running surface (x{exag:.0f})")
    ax.plot(xb, deck_y - exag * ub, color="tab:blue", lw=4, label="bridge deck")
    _ground(ax, -l0, 0)
    _ground(ax, lb, lb + l0)
    for xs in (0.0, lb):
        _support(ax, xs)
    az = _train(ax, s, exag)
    ax.set_xlim(-l0, lb + l0)
    ax.set_ylim(-2.6, 3.2)
    ax.set_yticks([])
    ax.set_xlabel("x [m] (bridge on [0, lb])")
    ax.legend(loc="upper right", fontsize=8, ncol=2)
    ax.set_title(f"t = {s.t:6.3f} s   v = {s.speed:5.1f} m/s   car-1 body acc = {az:+.3f} m/s²   "
                 f"deflections x{exag:.0f}", fontsize=10)
    return _pixels(fig)


# ---------------------------------------------------------------- a line


def _line_of(env):
    """The env's :class:`~ttb_env.line.Line`, or None for one span."""
    task = getattr(env, "task", None)
    line = getattr(task, "line", None)
    if line is None:
        from ..line import LineScenario

        sc = getattr(env, "scenario", None)
        if isinstance(sc, LineScenario):
            line = sc.line
    return line


def line_window(length: float, x_first: float, x_last: float, period: float | None = None,
                behind: float = LINE_BEHIND, ahead: float = LINE_AHEAD) -> tuple:
    """The drawn part ``(lo, hi)`` [m] of a line of ``length`` [m] with the first axle at ``x_first`` and the
    last at ``x_last`` [m]: ``behind`` [m] behind the last axle to ``ahead`` [m] ahead of the first, shifted
    to lie on ``[0, length]`` (the whole line if it is shorter).  The window follows the train: it depends on
    the train's position only, so the train keeps its place in the picture from frame to frame.  With a
    ring rail of circumference ``period`` [m] the margins shrink so that the window is at most one
    circumference (the ring's rail beyond repeats the rail behind the train)."""
    width = (x_first - x_last) + behind + ahead
    if period is not None and width > period:
        f = max(0.0, period - (x_first - x_last)) / (behind + ahead)
        behind, ahead = f * behind, f * ahead
        width = (x_first - x_last) + behind + ahead
    if width >= length:
        return 0.0, float(length)
    lo = min(max(x_last - behind, 0.0), length - width)
    return float(lo), float(lo + width)


def line_caption(line, x_first: float) -> str:
    """Where the first axle (at ``x_first`` [m]) is: ``"on span k/n, lb = ... m"`` or the distance to the next
    span (spans numbered from 1 along the line)."""
    spans = line.bridges
    n = len(spans)
    if n == 0:
        return "plain track (no span)"
    ends = np.array([p.x_end for p in spans])
    k = int(np.searchsorted(ends, x_first))  # first deck ending at or after x_first
    if k == n:
        return "past the last span"
    p = spans[k]
    if p.x_start <= x_first:
        return f"on span {k + 1}/{n}, lb = {p.segment.lb:g} m"
    return f"next span {k + 1}/{n} in {p.x_start - x_first:.1f} m (lb = {p.segment.lb:g} m)"


def _render_line(env, s, line, width_px, height_px):
    sc = env.scenario
    xa = s.axle_positions(s.t)
    x_first, x_last = float(xa.max()), float(xa.min())
    period = sc.P if getattr(sc, "rail", None) == "ring" else None
    lo, hi = line_window(line.length, x_first, x_last, period)
    x = np.linspace(lo, hi, max(600, int(np.ceil((hi - lo) / 0.1)) + 1))  # 0.1 m: irregularity wavelengths >= 1 m
    ur = _running_surface(s, x)
    exag = _exaggeration(ur)
    spans = line.bridges
    active = set(getattr(getattr(s, "tb", None), "active", range(len(spans))))
    shown = [(j, p) for j, p in enumerate(spans) if p.x_end >= lo and p.x_start <= hi]

    fig = _figure(width_px, height_px)
    ax = fig.add_axes([0.04, 0.28, 0.94, 0.62])
    ax.plot(x, RAIL_Y - exag * ur, color="0.25", lw=1.5, label=f"rail running surface (x{exag:.0f})")
    decks = []
    for j, p in shown:
        xb = np.linspace(p.x_start, p.x_end, 200)
        decks.append((j, p, xb, s.bridge_displacement(xb) if j in active else np.zeros_like(xb)))
    # the decks' own factor (their deflection is often well below the irregularity's amplitude), at least the rail's
    # and with 0.1 mm as the smallest deflection scale (a span that has just entered is nearly at rest)
    deck_exag = max(exag, _exaggeration(np.concatenate([ub for *_, ub in decks] + [[1e-4]])))
    labels = {True: f"bridge deck (x{deck_exag:.0f})", False: "span not in the model (undeformed)"}
    start = lo
    for j, p, xb, ub in decks:
        on = j in active
        ax.plot(xb, DECK_Y - deck_exag * ub, color="tab:blue" if on else "lightsteelblue", lw=4,
                label=labels.pop(on, None))
        for xs in (p.x_start, p.x_end):
            _support(ax, xs)
        ax.text(0.5 * (p.x_start + p.x_end), DECK_Y - 1.2, f"{j + 1}", ha="center", va="center", fontsize=7,
                color="0.3", clip_on=True)
        if p.x_start > start:
            _ground(ax, start, p.x_start)
        start = max(start, p.x_end)
    if hi > start:
        _ground(ax, start, hi)
    az = _train(ax, s, exag)
    ax.set_xlim(lo, hi)
    ax.set_ylim(-2.6, 3.2)
    ax.set_yticks([])
    ax.set_xlabel(f"x [m] along the line '{line.name}' ({line.length:g} m; spans numbered from 1)", fontsize=9)
    ax.legend(loc="upper right", fontsize=8, ncol=3)
    ax.set_title(f"t = {s.t:6.3f} s   v = {s.speed:5.1f} m/s   car-1 body acc = {az:+.3f} m/s²   "
                 f"{line_caption(line, x_first)}   deflections: rail x{exag:.0f}, decks x{deck_exag:.0f}", fontsize=10)
    _overview(fig.add_axes([0.04, 0.05, 0.94, 0.06]), line, lo, hi, x_first, x_last)
    return _pixels(fig)


def _overview(ax, line, lo, hi, x_first, x_last):
    """The whole line as a thin bar: plain track tan, spans blue, the drawn window framed, the train red."""
    L = line.length
    ax.broken_barh([(0.0, L)], (0.35, 0.3), color="tan", alpha=0.6, lw=0)
    ax.broken_barh([(p.x_start, p.segment.lb) for p in line.bridges], (0.15, 0.7), color="tab:blue", alpha=0.55,
                   lw=0)
    ax.broken_barh([(lo, hi - lo)], (0.0, 1.0), facecolor="none", edgecolor="k", lw=1)
    ax.broken_barh([(x_last, max(x_first - x_last, 0.0))], (0.25, 0.5), color="tab:red", lw=0)
    ax.plot([x_first], [0.5], ">", color="tab:red", ms=4)
    ax.set_xlim(0.0, L)
    ax.set_ylim(0.0, 1.0)
    ax.set_yticks([])
    ax.tick_params(axis="x", labelsize=7, length=2, pad=1)
    for side in ("top", "right", "left"):
        ax.spines[side].set_visible(False)


# ---------------------------------------------------------------- shared pieces


def _figure(width_px, height_px):
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width_px / 100, height_px / 100), dpi=100)
    FigureCanvasAgg(fig)
    return fig


def _pixels(fig) -> np.ndarray:
    fig.canvas.draw()
    buf = np.asarray(fig.canvas.buffer_rgba())
    return buf[..., :3].copy()


def _running_surface(s, x):
    """Rail deflection plus the irregularity (faded in as the solver does) at ``x`` [m]."""
    ur = s.rail_displacement(x)
    if s.profile is not None and s._has_irr:  # running surface = rail deflection + irregularity (faded in)
        ramp = 1.0 if s.ramp == 0 else float(np.clip(np.sin(np.pi * (s.t - s.t_start) / (2 * s.ramp)) ** 2, 0, 1)
                                              if s.t - s.t_start < s.ramp else 1.0)
        ur = ur + ramp * s.profile(x)
    return ur


def _exaggeration(ur):
    umax = max(np.abs(ur).max(), 1e-6)
    return 10 ** np.floor(np.log10(0.6 / umax))  # 0.6 m of drawing for the largest deflection


def _ground(ax, x0, x1):
    ax.fill_between([x0, x1], DECK_Y - 0.6, RAIL_Y - 0.35, color="tan", alpha=0.5, lw=0)


def _support(ax, xs):
    ax.plot([xs - 0.6, xs, xs + 0.6, xs - 0.6], [DECK_Y - 0.9, DECK_Y - 0.25, DECK_Y - 0.9, DECK_Y - 0.9],
            color="k", lw=1)


def _train(ax, s, exag):
    """Axles on the running surface and car bodies (bounce and pitch, exaggerated); returns the first car
    body's vertical acceleration [m/s²]."""
    xa = s.axle_positions(s.t)
    va, _ = s.axle_state()
    vi, _, acc = s.vehicle_state()
    vm = s.vehicle
    for j in range(s.Nv):
        idx = slice(j * s.n_a, (j + 1) * s.n_a)
        ax.plot(xa[idx], RAIL_Y - exag * va[idx] + 0.12, "o", color="k", ms=5)
        ib, ip, off = vm.bodies[0]
        xc = xa[j * s.n_a] - off
        half = 0.5 * (max(vm.axle_offsets) + 4.0)
        z = vi[j, ib] - vm.v_static[ib]
        th = vi[j, ip] - vm.v_static[ip] if ip is not None else 0.0
        xs_ = np.array([xc - half, xc + half])
        ys = 1.6 - exag * (z + (xs_ - xc) * th)
        ax.fill_between(xs_, ys - 0.9, ys, color="tab:red" if j == 0 else "tab:orange", alpha=0.8, lw=0)
    return acc[0, vm.bodies[0][0]]
