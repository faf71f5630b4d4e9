"""Fixed-seed trajectories of every registered id (single and vector with autoresets) equal those
recorded when it was released (``tests/data/trajectories_*.npz``, written by ``tests/_trajectories.py``:
the v0 ids of the single span at commit 29eb3cb, the line ids at their release).

A registered id never changes behaviour: observations, rewards, flags and every info value of the
compiled env must agree to :data:`RTOL` of each quantity's scale (its largest magnitude over the
rollout); the exact backend (analytic shapes) to the same, the documented distance between the two
physics being ~1e-10.

Why not 1e-12: the rollouts amplify round-off.  The model's build differs in its last bits between
machines (numpy's SIMD kernels of exp, sin, cos: AVX-512 against AVX2) and between orders of summation,
and 300 steps turn that into up to 2.4e-8 of a quantity's scale (measured: the stored files against an
AMD EPYC with AVX-512, any BLAS thread count; the v1 re-recording of 28b2949 measured 3e-8 for a
changed summation order).  The BLAS thread count itself no longer matters (``ttb_env.blas``,
``tests/physics/test_track.py``).  1e-6 leaves 40x that margin and is still far below what any change of the
model, the reward or the observation moves (1e-4 and more).
"""

from pathlib import Path

import numpy as np
import pytest

import _trajectories as T
from ttb_env.envs import ENV_CONFIGS

DATA = Path(__file__).resolve().parents[1] / "data"
RECORDED = {env_id: name for name, ids in T.RELEASES.items() for env_id in ids}
RTOL = 1e-6  #: agreement with the stored trajectories, relative to each quantity's scale (module docstring)


def test_every_registered_id_has_recorded_trajectories():
    assert set(ENV_CONFIGS) == set(RECORDED)


class _Refs(dict):
    """The stored trajectories by file name, each loaded when first asked for."""

    def __missing__(self, name):
        with np.load(DATA / name) as d:
            self[name] = {k: d[k] for k in d.files}
        return self[name]


@pytest.fixture(scope="module")
def refs():
    return _Refs()


def _compare(new, ref, rtol):
    """Every stored array of the rollouts in ``new`` is reproduced; ``new`` may hold info keys added since
    (new metrics of every id), nothing else."""
    prefixes = {n.split("/info/")[0] for n in new}
    stored = {k for k in ref if k.split("/info/")[0] in prefixes}
    assert stored <= set(new), sorted(stored - set(new))
    assert all("/info/" in k for k in set(new) - stored), sorted(set(new) - stored)
    for key in sorted(stored):
        a, b = ref[key], new[key]
        assert a.shape == b.shape, key
        if a.dtype.kind in "bU":
            np.testing.assert_array_equal(b, a, err_msg=key)
            continue
        np.testing.assert_array_equal(np.isnan(b), np.isnan(a), err_msg=key)
        ok = ~np.isnan(a)
        scale = np.abs(a[ok]).max() if ok.any() else 0.0
        np.testing.assert_allclose(b[ok], a[ok], rtol=rtol, atol=rtol * scale, err_msg=key)


@pytest.mark.parametrize("env_id", list(ENV_CONFIGS))
def test_single_env_reproduces_recorded_trajectory(env_id, refs):
    _compare(T.rollout_single(env_id, max_steps=T.SINGLE_MAX.get(env_id)), refs[RECORDED[env_id]], RTOL)


@pytest.mark.parametrize("env_id", list(ENV_CONFIGS))
def test_vector_env_reproduces_recorded_trajectory(env_id, refs):
    _compare(T.rollout_vector(env_id), refs[RECORDED[env_id]], RTOL)


def test_exact_backend_reproduces_recorded_trajectory(refs):
    _compare(T.rollout_single("ttb_env/TrainTrackBridge-v0", backend="exact", max_steps=T.EXACT_STEPS),
             refs["trajectories_29eb3cb.npz"], RTOL)


def test_exact_backend_reproduces_recorded_trajectory_with_suspensions_as_built(refs):
    _compare(T.rollout_single("ttb_env/TrainTrackBridge-v1", backend="exact", max_steps=T.EXACT_STEPS),
             refs["trajectories_v1.npz"], RTOL)


def test_exact_backend_reproduces_recorded_trajectory_with_the_track_ahead(refs):
    _compare(T.rollout_single("ttb_env/TrainTrackBridge-v2", backend="exact", max_steps=T.EXACT_STEPS),
             refs["trajectories_v2.npz"], RTOL)
