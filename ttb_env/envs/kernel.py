"""Compiled environment interval: one control step of ``N`` envs in one numba call.

The vector environment's numpy path (:meth:`TrainTrackBridgeVectorEnv._step_core_numpy`)
costs ~150 small numpy calls per env step: mapping the commands to ``k, c``, rebuilding
the vehicle blocks, the solver steps, the ISO 2631 ``Wk`` filter, the running metrics,
the rewards and the observation.  At the sizes of these envs every call is dominated by
its overhead, so :func:`interval` does all of it in one compiled loop per env:

1. commands ``u`` -> ``k = k0 (1 + u (k_max/k0 - 1))`` (``u >= 0``) or ``k0 (1 + u (1 - k_min/k0))``
   (likewise ``c``) and, where they changed, the vehicle blocks of
   :meth:`~ttb_env.solver.batched.BatchedCMSSolver._build_train_blocks` (same formulas);
2. ``n_sub`` Newmark steps by :func:`ttb_env.kernels._nb_env_step`, each followed by the
   single env's per-sample bookkeeping (velocity estimates, ``Wk`` filter in direct form II
   transposed as ``scipy.signal.sosfilt``, records, sums, peaks, deck acceleration and
   displacement, smallest contact force), stopping at a non-finite state;
3. the reward terms, safety flags, episode end and the observation, as
   :meth:`TrainTrackBridgeEnv.step` defines them.

Only available with numba; the numpy path stays the reference (tested equal).  The compiled
functions themselves live in :mod:`ttb_env.kernels` with the solver's (numba's cache checks only
the file a function is defined in, so every kernel that calls another must share its file).
"""

from __future__ import annotations

import math

import numpy as np

from ..kernels import OUT_BAD_ACTION, OUT_FIELDS, _nb_blocks, _nb_inv, interval, interval_parallel  # noqa: F401


def num_threads() -> int:
    """numba's thread count (1 without numba)."""
    try:
        import numba

        return int(numba.get_num_threads())
    except ImportError:  # pragma: no cover
        return 1


def config_vector(env_cfg: dict, proto, consts) -> np.ndarray:
    """The ``cfg`` array of :func:`interval` from an env configuration and its prototype env."""
    A_SCALE, RATE_SCALE, SPEED_SCALE, VEL_HP_HZ, VEL_SCALE = consts
    return np.array([proto.k_range[0], proto.k_range[1], proto.c_range[0], proto.c_range[1],
                     env_cfg["stroke_limit"], env_cfg["a_ref"], env_cfg["w_pitch"], env_cfg["w_stroke"],
                     env_cfg["w_effort"], env_cfg["safety_stroke_factor"], env_cfg["safety_penalty"],
                     1.0 if env_cfg["reward_weighting"] == "Wk" else 0.0, proto.L_pivot, proto.x_end_last,
                     1.0 if env_cfg["velocity_estimates"] else 0.0, 1.0 if env_cfg["full_state"] else 0.0,
                     2.0 * math.pi * VEL_HP_HZ, A_SCALE, RATE_SCALE, SPEED_SCALE, VEL_SCALE], float)
