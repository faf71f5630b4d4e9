"""The best-constant oracle: per scenario, the constant suspension setting with the lowest ``a_w``.

For each benchmark scenario, every point ``(u_k, u_c)`` of a grid of constant commands (the
stiffness and damping commands in [-1, 1], 0 = passive) is held on every controlled element that
carries the car body, of every car, for the whole episode (elements that do not carry it, the
primary ones of ``controlled="all"``, keep the passive command 0, as in the baselines of
``agents.baselines``; with ``controlled="secondary"``, the suites' setting, that is every controlled
element).  The oracle's row (policy ``best-constant``) is, per scenario, the grid point with the
lowest ``a_w`` (``info["a_w"]`` at the end of the episode: ISO 2631-1 ``Wk`` r.m.s. of the worst car)
among the points whose episode has no safety violation (if every point has one: the lowest ``a_w``
of all, and the row keeps ``safety_violation = True``).  Ties go to the first point in grid order
(``u_k`` major).

It is an oracle, not a policy: the setting is chosen *after* seeing the whole episode (its speed,
its irregularity profile, the line), so no causal constant policy can beat it on the grid: any
constant policy on the grid is one of its candidates, and a constant policy chosen without seeing
the episode can at best pick the same point.  A feedback controller that beats it gains something
no constant setting can.  The default grid (5 x 7) holds the passive setting (0, 0) and the softest
(-1, -1), so the oracle is never worse than ``passive`` or ``softest``.

The grid of one scenario runs as one natively batched vector env
(:class:`~ttb_env.envs.vector.TrainTrackBridgeVectorEnv`, one sub-env per grid point), every sub-env
reset with the scenario's reset seed and options, so that each runs exactly the single-env episode
of the benchmark (the vector env equals the single env bit for bit; tested here too).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np

from .suites import BenchScenario

#: the oracle's policy name in every table
ORACLE_NAME = "best-constant"
#: default grid: 5 stiffness x 7 damping commands, evenly spaced over [-1, 1]
DEFAULT_N_K, DEFAULT_N_C = 5, 7

__all__ = [
    "ORACLE_NAME",
    "ConstantCommand",
    "OracleGrid",
    "as_grid",
    "best_constant_episode",
    "constant_action",
    "constant_episodes",
    "grid_episodes",
    "pick_best",
]


def _levels(n, what):
    if isinstance(n, bool) or not isinstance(n, numbers.Integral) or not 1 <= n <= 101:
        raise ValueError(f"{what} = {n!r} is invalid: valid range is an integer in [1, 101] (grid values)")
    if n == 1:
        return (0.0,)
    v = np.linspace(-1.0, 1.0, int(n))
    v[np.abs(v) < 1e-12] = 0.0  # the passive command exactly (and never -0.0)
    return tuple(float(x) for x in v)


@dataclass(frozen=True)
class OracleGrid:
    """The constant commands the oracle tries: every pair of :attr:`u_k` x :attr:`u_c` (each in [-1, 1]).

    Build it with :meth:`regular` (``n_k`` x ``n_c`` evenly spaced values over [-1, 1]; ``n = 1`` gives
    the passive 0 only) or :meth:`parse` (``"5x7"``), or give the values.
    """

    u_k: tuple = _levels(DEFAULT_N_K, "n_k")
    u_c: tuple = _levels(DEFAULT_N_C, "n_c")

    def __post_init__(self):
        for name in ("u_k", "u_c"):
            vals = getattr(self, name)
            if isinstance(vals, (str, bytes)) or not hasattr(vals, "__iter__"):
                raise ValueError(f"OracleGrid: {name} = {vals!r} is invalid: valid is a sequence of commands in [-1, 1]")
            vals = tuple(vals)
            if not vals:
                raise ValueError(f"OracleGrid: {name} = () is invalid: give at least one command in [-1, 1]")
            for v in vals:
                if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v) or not -1 <= v <= 1:
                    raise ValueError(f"OracleGrid: {name} value {v!r} is invalid: valid range is [-1, 1]")
            if len(set(vals)) != len(vals):
                raise ValueError(f"OracleGrid: {name} = {vals!r} is invalid: the values must be distinct")
            object.__setattr__(self, name, tuple(float(v) for v in vals))

    @classmethod
    def regular(cls, n_k: int = DEFAULT_N_K, n_c: int = DEFAULT_N_C) -> OracleGrid:
        """``n_k`` stiffness x ``n_c`` damping commands evenly spaced over [-1, 1] (each in [1, 101])."""
        return cls(_levels(n_k, "n_k"), _levels(n_c, "n_c"))

    @classmethod
    def parse(cls, text: str) -> OracleGrid:
        """``"NKxNC"`` (e.g. ``"5x7"``) -> :meth:`regular` ``(NK, NC)``."""
        parts = str(text).lower().split("x")
        try:
            if len(parts) != 2:
                raise ValueError
            n_k, n_c = int(parts[0]), int(parts[1])
        except ValueError:
            raise ValueError(f"oracle grid = {text!r} is invalid: give NKxNC, e.g. 5x7 (integers in [1, 101])") \
                from None
        return cls.regular(n_k, n_c)

    @property
    def points(self) -> list:
        """Every ``(u_k, u_c)``, ``u_k`` major."""
        return [(k, c) for k in self.u_k for c in self.u_c]

    @property
    def label(self) -> str:
        return f"{len(self.u_k)}x{len(self.u_c)}"

    def to_dict(self) -> dict:
        return {"u_k": list(self.u_k), "u_c": list(self.u_c)}


def as_grid(oracle) -> OracleGrid | None:
    """The ``oracle`` argument of the runner: False / None -> None (no oracle), True -> the default
    grid, an :class:`OracleGrid`, or a ``"NKxNC"`` string."""
    if oracle is None or oracle is False:
        return None
    if oracle is True:
        return OracleGrid()
    if isinstance(oracle, OracleGrid):
        return oracle
    if isinstance(oracle, str):
        return OracleGrid.parse(oracle)
    raise ValueError(f"oracle = {oracle!r} is invalid: valid is True, False, None, an OracleGrid or 'NKxNC'")


def _on_body(task) -> np.ndarray:
    """Whether each controlled element carries the car body (as ``agents.baselines.Layout.on_body``)."""
    vm = task.vehicle_model
    ib = vm.bodies[0][0]
    return np.asarray(vm.B[np.asarray(task.ctrl_idx), ib] != 0)


def constant_action(env, u_k: float, u_c: float) -> np.ndarray:
    """The action (float32, the env's action shape) holding ``u_k`` and ``u_c`` on every controlled element
    that carries a car body, of every car (0 elsewhere); ``env``: a single or vector env of this package
    (wrapped or not)."""
    for name, v in (("u_k", u_k), ("u_c", u_c)):
        if isinstance(v, bool) or not isinstance(v, numbers.Real) or not -1 <= v <= 1:
            raise ValueError(f"{name} = {v!r} is invalid: valid range is [-1, 1]")
    task = env.unwrapped.task if hasattr(env, "unwrapped") else env.task
    on = _on_body(task)
    Nv = int(task.Nv)
    k = np.tile(np.where(on, float(u_k), 0.0), Nv)
    c = np.tile(np.where(on, float(u_c), 0.0), Nv)
    return np.concatenate([k, c]).astype(np.float32)


class ConstantCommand:
    """A policy (SB3 ``predict``) that holds one constant action (:func:`constant_action`).  Called with an
    env it returns itself built for that env: ``ConstantCommand(u_k, u_c)`` is a policy factory for
    :func:`~ttb_env.benchmark.run_suite` (picklable)."""

    def __init__(self, u_k: float, u_c: float, action=None):
        self.u_k, self.u_c, self.action = float(u_k), float(u_c), action

    def __call__(self, env):
        return ConstantCommand(self.u_k, self.u_c, constant_action(env, self.u_k, self.u_c))

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        if self.action is None:
            raise ValueError("ConstantCommand: build it for an env first (call it with the env)")
        obs = np.asarray(obs)
        a = self.action if obs.ndim == 1 else np.tile(self.action, (obs.shape[0], 1))
        return a.copy(), None

    def __repr__(self):
        return f"ConstantCommand(u_k={self.u_k:g}, u_c={self.u_c:g})"


def constant_episodes(env_id: str, commands, seeds, options=None, env_kwargs=None) -> list:
    """One episode per ``(commands[i], seeds[i])``, all in one vector env (:func:`ttb_env.rollout.rollout_batch`):
    sub-env ``i`` holds the constant command ``commands[i] = (u_k, u_c)`` (:func:`constant_action`) from its reset
    with ``seeds[i]`` and ``options``, so each runs that seed's single-env episode; a sub-env whose episode ends
    early (a safety violation) is held while the others run on.  Returns the
    :class:`~ttb_env.rollout.Episode` of each."""
    import gymnasium as gym

    from .. import envs  # noqa: F401  (registers the ids in a worker process)
    from ..rollout import rollout_batch

    venv = gym.make_vec(env_id, num_envs=len(commands), vectorization_mode="vector_entry_point", **(env_kwargs or {}))
    try:
        rows = FixedActions(np.stack([constant_action(venv, k, c) for k, c in commands]))
        return rollout_batch(venv, rows, [int(s) for s in seeds], options)
    finally:
        venv.close()


def grid_episodes(sc: BenchScenario, grid: OracleGrid | None = None) -> list:
    """One episode of scenario ``sc`` per grid point (``u_k`` major), all in one vector env
    (:func:`constant_episodes`); per point the metrics of :func:`~ttb_env.benchmark.metrics.episode_metrics`
    plus ``u_k``, ``u_c`` and ``steps``.

    Every sub-env is reset with ``sc``'s reset seed and options, so each runs the single-env episode of the
    benchmark with that constant action; a sub-env's metrics are those of the step its episode ended (a
    safety violation ends it early; it is then held while the others run on).
    """
    from .metrics import episode_metrics

    pts = (OracleGrid() if grid is None else grid).points
    eps = constant_episodes(sc.env_id, pts, [sc.seed] * len(pts), sc.options, sc.make_kwargs())
    out = []
    for (k, c), ep in zip(pts, eps):
        row = episode_metrics(ep.info, ep.ret)
        row.update(u_k=k, u_c=c, steps=ep.steps)
        out.append(row)
    return out


class FixedActions:
    """A batch policy holding sub-env ``i`` at its constant action ``act[i]`` (shape ``(N, n_act)``)."""

    def __init__(self, act):
        self.act = act

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return self.act, None


def pick_best(rows) -> int:
    """The oracle's choice among the grid's episodes ``rows`` (dicts with ``a_w`` and ``safety_violation``):
    the index of the lowest ``a_w`` among those without a safety violation (if all have one: of all); ties
    go to the first."""
    a_w = np.array([r["a_w"] for r in rows], float)
    safe = np.array([not r["safety_violation"] for r in rows])
    cand = np.where(safe & np.isfinite(a_w), a_w, np.inf)
    if not np.isfinite(cand).any():
        cand = np.where(np.isfinite(a_w), a_w, np.inf)
    return int(np.argmin(cand))


def best_constant_episode(sc: BenchScenario, grid: OracleGrid | None = None) -> dict:
    """The oracle's benchmark row for ``sc``: the metrics of the best grid point (lowest ``a_w`` among those
    without a safety violation; see the module docstring), as policy :data:`ORACLE_NAME`, with ``u_k``,
    ``u_c``, ``oracle_n_safe`` (grid points without a violation) and ``oracle_grid`` (the grid, and the
    ``a_w`` and safety flag of every point, ``u_k`` major: a dict, kept out of the CSV)."""
    grid = OracleGrid() if grid is None else grid
    rows = grid_episodes(sc, grid)
    a_w = np.array([r["a_w"] for r in rows], float)
    safe = np.array([not r["safety_violation"] for r in rows])
    best = pick_best(rows)
    row = {"policy": ORACLE_NAME, "scenario": sc.name}
    row.update({k: v for k, v in rows[best].items() if k not in ("steps",)})
    row["oracle_n_safe"] = int(safe.sum())
    nk, nc = len(grid.u_k), len(grid.u_c)
    row["oracle_grid"] = {**grid.to_dict(), "a_w": a_w.reshape(nk, nc).tolist(),
                          "safe": safe.reshape(nk, nc).tolist()}
    return row
