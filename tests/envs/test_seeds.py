"""ttb_env/seeds.py: one definition of the training, validation and held-out test seed ranges."""

import pytest

from ttb_env import seeds


def test_ranges_are_disjoint_and_documented():
    assert seeds.validation_seeds() == tuple(range(900, 910))
    assert seeds.test_seeds() == tuple(range(1000, 1020))
    assert seeds.test_seeds(10) == tuple(range(1000, 1010))    # docs/baselines.md's held-out table
    assert seeds.test_seeds(25)[:20] == seeds.test_seeds()
    assert [seeds.seed_range(s) for s in (0, 899, 900, 999, 1000, 10_000)] == \
        ["training", "training", "validation", "validation", "test", "test"]
    assert not set(seeds.validation_seeds(100)) & set(seeds.test_seeds(100))


def test_checks():
    assert seeds.check_training_seed(899) == 899 and seeds.is_training_seed(0)
    with pytest.raises(ValueError, match="validation"):
        seeds.check_training_seed(900)
    with pytest.raises(ValueError, match="held-out"):
        seeds.check_training_seed(1000, "--seed")
    for bad in (-1, 1.5, True, None):
        assert not seeds.is_training_seed(bad)
        with pytest.raises(ValueError):
            seeds.check_training_seed(bad)
    for n in (0, 101):
        with pytest.raises(ValueError):
            seeds.validation_seeds(n)
    with pytest.raises(ValueError):
        seeds.test_seeds(0)


def test_users_take_the_seeds_from_here():
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
    from agents import baselines, evaluation

    assert evaluation.HELD_OUT_SEEDS == seeds.test_seeds()
    assert evaluation.VALIDATION_SEEDS == seeds.validation_seeds()
    assert all(seeds.is_training_seed(s) for s, _ in baselines.train_scenarios())
