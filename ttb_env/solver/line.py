"""The substructure solver over a line of several spans (method.md §9).

:class:`LineSolver` is :class:`~ttb_env.solver.cms.CMSSolver` (same coupling, same Newmark
kernel, same vehicles and irregularity) on the track model of a line
(:class:`~ttb_env.physics.line_track.LineTrackModel`).  With the ``"ring"`` rail only the spans near
the train are in the model: when the set changes between two steps, the spans that leave are
dropped (their slots zeroed), those that enter start at rest in free slots, the rail and the
vehicles keep their state, and the accelerations are made consistent with the new equations
(Eq. 30 solved for ``q''``, as at the start).  Nothing else is re-anchored: the ring's modes do not
depend on where the train is.

:func:`simulate_line` runs a passage and records what a line study needs (every span's mid-span
deflection, the vehicles, the contact forces).
"""

from __future__ import annotations

import time as _time
from dataclasses import dataclass

import numpy as np

from ..line import LineScenario
from ..physics.line_track import LineTrackModel
from .cms import CMSSolver
from .passage import passage_steps


class LineSolver(CMSSolver):
    """Steppable substructure solver of a train over a :class:`~ttb_env.line.Line`.

    Parameters
    ----------
    scenario : LineScenario
        Line, train, speed, start position, solver settings and rail model.
    irregularity : None, callable or (x, r), optional
        Vertical rail irregularity ``r(x)`` [m] along the line (line coordinates), positive downwards.
    irregularity_ramp : float, optional
        Fade-in time [s] of the irregularity (as :class:`~ttb_env.solver.cms.CMSSolver`).
    model : LineTrackModel, optional
        Reuse the spans' blocks and configurations of an earlier solver of the same scenario
        (they do not depend on speed, train position or irregularity).
    switch_every : int, optional
        The spans in the model change only at steps that are multiples of it (the configuration the
        train needs at the end of that block of steps); 1 = at any step.

    Attributes
    ----------
    model : LineTrackModel
        Spans, rail basis and the cached configurations.
    tb : LineConfiguration
        The configuration in use (the spans in the model now).
    switches : int
        Changes of configuration since the last reset.

    Everything else as :class:`~ttb_env.solver.cms.CMSSolver`; ``x`` arguments are line coordinates [m].
    """

    def __init__(self, scenario: LineScenario, irregularity=None, irregularity_ramp: float = 0.0,
                 model: LineTrackModel | None = None, switch_every: int = 1):
        if not isinstance(scenario, LineScenario):
            raise ValueError(f"LineSolver: scenario = {scenario!r} is invalid: valid is a LineScenario")
        if model is not None and model.scenario is not scenario and not _same_track(model.scenario, scenario):
            raise ValueError("LineSolver: model is invalid: valid is a LineTrackModel of the same line, rail model, "
                             "mb, mr, n_quad, train length, lead and trail")
        if isinstance(switch_every, bool) or not isinstance(switch_every, (int, np.integer)) or switch_every < 1:
            raise ValueError(f"switch_every = {switch_every!r} is invalid: valid range is integers >= 1")
        self.switch_every = int(switch_every)
        self.scenario = scenario
        self.model = model or LineTrackModel(scenario)
        self._key = None
        self._use(self.model.active_key(scenario.x0))
        self._setup_train(irregularity, irregularity_ramp, self.tb.nB)
        self._build_train_blocks()
        self.reset()

    # ---------------------------------------------------------------- configurations

    def front(self, k: int) -> float:
        """Line coordinate [m] of the first axle at step ``k``."""
        return self.x0 + self.speed * (self.t_start + k * self.dt)

    def _use(self, key) -> None:
        if key == self._key:
            return
        self._key = key
        self.tb = self.model.configuration(key)
        if hasattr(self, "_a"):  # after _setup_train
            self._prepare_track_kernel()
        self._cache_start = None

    def _switch(self, key) -> None:
        """Spans leave and enter between steps: zero the slots that change owner, keep everything else,
        and solve Eq. (30) for consistent accelerations."""
        for sl in self.model.changed_slots(self.tb.key, key):
            for a in (self.q, self.qd, self.qdd):
                a[sl] = 0.0
        self._use(key)
        self.qdd = self._initial_acceleration()
        self.switches += 1

    def reset(self):
        """Back to the initial state at ``t_start`` with the spans in the model there."""
        self._use(self.model.active_key(self.front(0)))
        self.switches = 0
        super().reset()

    def step(self, n_steps: int = 1):
        """Advance ``n_steps`` Newmark steps of ``dt``, changing the spans in the model where the train
        position asks for it (before the step that reaches the new position); returns ``self``."""
        for _ in range(int(n_steps)):
            self.update_spans()
            super().step(1)
        return self

    def update_spans(self) -> bool:
        """At a block start (a step index that is a multiple of ``switch_every``), change to the spans the
        train needs at the block's end; returns whether it changed.  :meth:`step` calls it before every step;
        call it earlier to switch before a change of suspension settings (as the compiled env does)."""
        m = self.switch_every
        if self.step_index % m:
            return False
        key = self.model.active_key(self.front(self.step_index + m))
        if key == self._key:
            return False
        self._switch(key)
        return True

    def static_state(self, t=None) -> np.ndarray:
        """Static equilibrium ``q`` with the train where it is at ``t`` [s] (default now), with the spans the train
        needs there in the model (their slots as in that configuration), shape (n,)."""
        t = self.t if t is None else t
        k = int(round((t - self.t_start) / self.dt))
        key = self.model.active_key(self.front(k))
        if key == self._key:
            return super().static_state(t)
        tb = self.tb
        self.tb = self.model.configuration(key)
        try:
            return super().static_state(t)
        finally:
            self.tb = tb

    # ---------------------------------------------------------------- outputs

    def span_displacement(self, xi: float = 0.5) -> np.ndarray:
        """Deflection [m] of every span of the line at the fraction ``xi`` of its length (0 for a span not in
        the model), shape (n_spans,)."""
        out = np.zeros(len(self.model.spans))
        for j in self.tb.active:
            s = self.model.spans[j]
            out[j] = s.modes(np.array(xi * s.bridge.lb)) @ self.q[self.model.slot(j)]
        return out


def _same_track(a: LineScenario, b: LineScenario) -> bool:
    keys = ("line", "rail", "ring_length", "lead", "trail")
    return (all(getattr(a, k) == getattr(b, k) for k in keys) and a.P == b.P
            and (a.solver.mb, a.solver.mr, a.solver.n_quad) == (b.solver.mb, b.solver.mr, b.solver.n_quad)
            and a.train.length == b.train.length)


@dataclass
class LineResult:
    """Time histories of a passage over a line (SI units).

    Attributes
    ----------
    t : ndarray (nt,)
        Time [s].
    u_mid : ndarray (nt, n_spans)
        Mid-span deflection of every span [m] (0 while a span is not in the model).
    vd, va : ndarray (nt, Nv, n_i)
        Vehicle internal DOFs and their accelerations [m, rad; m/s², rad/s²].
    contact : ndarray (nt, Na)
        Wheel–rail contact forces [N], downward on the rail.
    switches : int
        Changes of the spans in the model.
    wall_time_s : float
        Integration wall time [s].
    """

    solver: LineSolver
    t: np.ndarray
    u_mid: np.ndarray
    vd: np.ndarray
    va: np.ndarray
    contact: np.ndarray
    switches: int
    wall_time_s: float

    def body_acceleration(self, vehicle: int = 0, body: int = 0, ahead: float = 0.0) -> np.ndarray:
        """Vertical acceleration [m/s²] of a point ``ahead`` [m] of a body's centre (body 0 = car body), (nt,)."""
        return self.va[:, vehicle, :] @ self.solver.vehicle.body_point_row(body, ahead)


def simulate_line(scenario: LineScenario, irregularity=None, duration: float | None = None,
                  irregularity_ramp: float = 0.0, model: LineTrackModel | None = None,
                  switch_every: int = 1) -> LineResult:
    """Run a passage over the line (until the last axle leaves it, or ``duration`` [s]); the other arguments
    as :class:`LineSolver`'s."""
    s = LineSolver(scenario, irregularity, irregularity_ramp, model, switch_every)
    n = passage_steps(s, duration)
    nS = len(s.model.spans)
    U, C = np.empty((n + 1, nS)), np.empty((n + 1, s.Na))
    D, A = (np.empty((n + 1, s.Nv, s.n_i)) for _ in range(2))

    def record(k):
        U[k], C[k] = s.span_displacement(), s.contact_forces()
        vd, _, va = s.vehicle_state()
        D[k], A[k] = vd, va

    record(0)
    t0 = _time.perf_counter()
    for k in range(1, n + 1):
        s.step()
        record(k)
    wall = _time.perf_counter() - t0
    return LineResult(s, s.t_start + s.dt * np.arange(n + 1), U, D, A, C, s.switches, wall)
