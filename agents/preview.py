"""A preview law over the surveyed track (the v2 and v3 ids): skyhook plus a feed-forward of the track input.

:class:`PreviewSkyhook` (name ``preview-sh``) is the continuous skyhook of :mod:`agents.baselines` with one more
term: each controlled body-carrying element also counteracts the force its spring passes from the track to
the body.  Quarter-car view of one element (displacements positive downwards, the env's convention): the
spring pushes the body with ``-k (z_body - z_bogie)``, whose track part ``+k z_bogie`` a fully active element
would cancel.  The bogie follows the track below it (the primary suspension is stiff: ~6 Hz against the body's
~0.9 Hz), so ``z_bogie ~ w``, the surveyed profile under that bogie (the mean of its wheelsets: the survey at
the bogie's centre).  The damper's compression force ``c v_rel`` is asked to be

    F* = c_sky v_b + g_ff k0 w_hp(t + t_lead)

(``v_b``: the body point's estimated velocity, skyhook's; ``w_hp``: ``w`` high-passed at ``f_hp``, because the
body must follow the long waves; ``t_lead``: the input that far ahead, from the preview, against the actuator's
lag and the control interval) and, a damper being a damper, gets ``c = F* / v_rel`` clipped to ``c_range`` where
``F* v_rel > 0``, else its softest setting (the clipped-optimal rule).

Where the bogie is: the observation gives the survey from each car's leading wheelset ahead
(:attr:`~ttb_env.envs.observation.ObservationLayout.track`); a bogie centre lies behind it (the front bogie half a
wheelbase, the rear one a bogie distance more), so the law keeps the survey's value at the leading wheelset
against the distance travelled (the speed integrated over the control steps) and reads its past there.  Before
the train has travelled that far the input is taken as the first value seen.

The law reads only what the v2 observation gives (the track preview, the strokes, the accelerations, the speed);
on an env without the track preview it is refused.  Gains tuned on training seeds only
(:func:`agents.baselines.tune`, :data:`GRID`; ``docs/baselines.md``).
"""

from __future__ import annotations

import math

import numpy as np

from agents.baselines import Layout, Skyhook
from ttb_env.io import NotApplicable


class PreviewSkyhook(Skyhook):
    """Continuous skyhook plus a clipped feed-forward of the surveyed track input (module docstring).

    Parameters
    ----------
    g_ff : float
        Feed-forward gain [-] on ``k0 w_hp`` (``k0``: the element's passive stiffness [N/m]); 0 is skyhook.
        Tuned defaults (Line-v2, training seeds): ``g_ff = 0.25``, ``f_hp = 1`` Hz, ``t_lead = 0.02`` s.
    f_hp : float
        Cut-off [Hz] of the first-order high-pass of the track input.
    t_lead : float
        How far ahead [s] the input is read (``speed * t_lead`` [m] ahead of the bogie), >= 0.
    c_sky, f_c, u_k, auto_reset
        Skyhook's (:class:`agents.baselines.Skyhook`, continuous).
    """

    #: rows of the survey's history: enough for the rear bogie at >= 5 m/s (its centre ~19 m behind the leading
    #: wheelset, 0.05 m a step)
    HISTORY = 400

    def __init__(self, observation_space, action_space, layout, *, bogie_offsets, k0, g_ff=0.25, f_hp=1.0,
                 t_lead=0.02, c_sky=7.0e4, f_c=0.05, u_k=-1.0, auto_reset=True):
        super().__init__(observation_space, action_space, layout, variant="continuous", c_sky=c_sky, f_c=f_c,
                         u_k=u_k, auto_reset=auto_reset)
        if layout.obs.track.size == 0:
            raise NotApplicable("preview-sh needs the surveyed track in the observation (track_preview_points > 0, "
                             "the v2 and v3 ids such as ttb_env/Line-v3); this env has none")
        for name, value, lo in (("g_ff", g_ff, -math.inf), ("f_hp", f_hp, 0.0), ("t_lead", t_lead, 0.0)):
            if not (math.isfinite(value) and value >= lo):
                raise ValueError(f"{name} = {value!r} is invalid: valid range is [{lo}, inf)")
        self.g_ff, self.f_hp, self.t_lead = float(g_ff), float(f_hp), float(t_lead)
        self.bogie_offsets = np.asarray(bogie_offsets, float)  # (n_ctrl,) [m] behind the leading wheelset
        self.k0 = np.asarray(k0, float)                        # (n_ctrl,) [N/m]
        self._hp_a = 1.0 / (1.0 + 2.0 * math.pi * self.f_hp * layout.dt)
        self._mem = None

    @classmethod
    def from_env(cls, env, **gains):
        u = env.unwrapped
        veh = u.base_scenario.train.vehicle
        lay = Layout.from_env(env)
        if lay.obs.track.size == 0 or veh is None or not hasattr(veh, "wheelbase"):
            raise NotApplicable(f"preview-sh needs the surveyed track in the observation of a car with bogies "
                             f"(track_preview_points > 0, the v2 and v3 ids such as ttb_env/Line-v3); "
                             f"{getattr(u.spec, 'id', type(u).__name__)} has none")
        # a bogie centre behind the leading wheelset: half a wheelbase, plus the pivot distance for the rear one
        offsets = 0.5 * veh.wheelbase + lay.L_pivot * (1.0 - lay.arm)
        k0 = u.vehicle_model.k0[np.asarray(u.ctrl_idx)]
        return cls(env.observation_space, env.action_space, lay, bogie_offsets=offsets, k0=k0, **gains)

    def params(self):
        return {**super().params(), "g_ff": self.g_ff, "f_hp": self.f_hp, "t_lead": self.t_lead}

    def reset(self):
        super().reset()
        self._mem = None

    def _input(self, obs, fresh):
        """The surveyed input under every element's bogie ``t_lead`` ahead [m], (n_envs, Nv, n_ctrl)."""
        lay, sc = self.layout, self.layout.obs
        n, H = obs.shape[0], self.HISTORY
        ahead = obs[:, sc.track] * sc.track_scale              # (n, Nv, K): the survey 0 .. D ahead
        v = obs[:, sc.speed] * sc.speed_scale                  # (n,) [m/s]
        m = self._mem
        if m is None or m["s"].shape[0] != n:
            m = self._mem = {"s": np.zeros(n), "hs": np.zeros((n, H)), "hr": np.zeros((n, H, lay.Nv)),
                             "i": np.zeros(n, np.int64), "hp": np.zeros((n, lay.Nv, lay.n_ctrl)),
                             "w": np.zeros((n, lay.Nv, lay.n_ctrl))}
            fresh = np.ones(n, bool)
        m["s"][fresh] = 0.0
        m["i"][fresh] = 0
        m["s"][~fresh] += v[~fresh] * lay.dt
        rows = np.arange(n)
        k = m["i"] % H
        m["hs"][rows, k] = m["s"]
        m["hr"][rows, k] = ahead[:, :, 0]
        m["i"] += 1
        x = sc.track_x
        out = np.empty((n, lay.Nv, lay.n_ctrl))
        for e in range(n):
            cnt = min(int(m["i"][e]), H)
            order = (np.arange(int(m["i"][e]) - cnt, int(m["i"][e])) % H)
            hs, hr = m["hs"][e, order], m["hr"][e, order]      # distance travelled [m] and survey at 0 ahead
            rel = v[e] * self.t_lead - self.bogie_offsets      # (n_ctrl,) [m] relative to the leading wheelset
            for j in range(lay.Nv):
                past = np.interp(m["s"][e] + rel, hs, hr[:, j])  # (np.interp: the first value before the record)
                out[e, j] = np.where(rel >= 0.0, np.interp(rel, x, ahead[e, j]), past)
        return out

    def _damping(self, obs, st, fresh):
        v_b, v_rel = self._estimate(obs, st, fresh)
        lo, hi = self._bounds()
        w = self._input(obs, fresh)
        m = self._mem
        a = self._hp_a
        hp = np.where(fresh[:, None, None], 0.0, a * (m["hp"] + w - m["w"]))
        m["hp"], m["w"] = hp, w
        force = self.c_sky * v_b + self.g_ff * self.k0 * hp      # asked compression force of the damper [N]
        on = force * v_rel > 0.0
        ratio = np.divide(force, v_rel, out=np.zeros_like(force), where=v_rel != 0.0)
        return np.clip(np.where(on, ratio / self.layout.c0, lo), lo, hi)


#: the points searched (``python -m agents.preview``; Line-v2, training seeds 0-9, skyhook's gains fixed): ``g_ff``
#: -0.5, 0, 0.5, 1, 2 at ``f_hp`` = 0.3 Hz, 0.25 and 1 at 1 Hz; best by return (as :func:`agents.baselines.tune`):
#: the defaults, ``g_ff = 0.25``, ``f_hp = 1`` (docs/baselines.md)
GRID = [{"g_ff": g, "f_hp": 0.3} for g in (-0.5, 0.0, 0.5, 1.0, 2.0)] + [{"g_ff": g, "f_hp": 1.0} for g in (0.25, 1.0)]


def _main(argv=None):
    import argparse

    from agents.baselines import tune

    p = argparse.ArgumentParser(prog="python -m agents.preview", description=__doc__.splitlines()[0])
    p.add_argument("--env", default="ttb_env/Line-v2")
    a = p.parse_args(argv)
    for point in GRID:
        for g, r in tune(PreviewSkyhook, a.env, grid={k: [v] for k, v in point.items()}, verbose=True):
            print(f"{g}: return {r.mean_return:.3f} a_w {r.mean_a_w:.5f}")


if __name__ == "__main__":
    _main()
