"""The paired verdict of repeat evaluations: improvement, its standard error and the held-out cases lost."""

import math

import numpy as np
import pytest

from furuta_jax.tuning.noise import heldout_verdict, paired_improvement


def _records(values, failed=()):
    return [{"status": "unsettled" if i in failed else "stabilized", "J": v, "itse": 2 * v} for i, v in enumerate(values)]


def test_paired_improvement_is_the_mean_difference_and_its_standard_error():
    a, b = [1.0, 2.0, 3.0, 4.0], [0.5, 1.7, 2.4, 3.9]
    d = np.array([0.5, 0.3, 0.6, 0.1])
    out = paired_improvement(a, b)
    se = math.sqrt(np.sum((d - d.mean()) ** 2) / 3) / 2  # sample sd (ddof 1) over sqrt(4)
    assert out["mean_improvement"] == pytest.approx(d.mean(), rel=1e-12)
    assert out["standard_error"] == pytest.approx(se, rel=1e-12)
    assert out["relative"] == pytest.approx(d.mean() / 2.5, rel=1e-12)
    assert out["in_standard_errors"] == pytest.approx(d.mean() / se, rel=1e-12)
    assert out["beats_noise"] and d.mean() > 2 * se


def test_a_shift_within_the_seed_spread_does_not_beat_the_noise():
    """Pairing removes the common seed-to-seed spread; unpaired-looking noise of the difference does not pass."""
    common = np.array([0.0, 5.0, -3.0, 8.0])
    assert paired_improvement(10 + common, 9.9 + common)["beats_noise"]  # same shift on every seed: beats it
    out = paired_improvement([1.0, 1.0, 1.0, 1.0], [0.8, 1.3, 0.9, 1.1])  # mean 0, spread 0.22
    assert not out["beats_noise"] and out["mean_improvement"] == pytest.approx(-0.025)


@pytest.mark.parametrize("a, b", [([1.0], [0.5]), ([1.0, 2.0], [1.0]), ([1.0, math.nan], [1.0, 1.0])])
def test_paired_improvement_refuses_what_it_cannot_pair(a, b):
    with pytest.raises(ValueError, match="a and b"):
        paired_improvement(a, b)


def test_heldout_verdict_counts_the_cases_lost_per_seed_and_pairs_the_common_means():
    start = [_records([1.0, 2.0, 3.0]), _records([1.1, 2.1, 3.1], failed={2}), _records([0.9, 2.2, 3.0])]
    tuned = [_records([0.9, 1.9, 2.9]), _records([1.0, 2.0, 9.0]), _records([0.8, 2.1, 2.9])]
    out = heldout_verdict(start, tuned, keys=("J", "itse"))
    assert out["lost_per_seed"] == [[], [], []]
    assert out["failed_per_seed"] == {"start": [0, 1, 0], "tuned": [0, 0, 0]}
    # seed 1: case 2 only the tuned gains stabilize, so it is not in the paired mean
    assert out["means"]["J"]["tuned"] == pytest.approx([1.9, 1.5, 1.9333333333333333])
    assert out["means"]["itse"]["start"] == pytest.approx([4.0, 3.2, 4.0666666666666667])
    assert out["improvement"]["J"]["mean_improvement"] == pytest.approx(0.1)
    # 0.1 on every seed: no spread (a standard error at rounding level), the verdict beats the noise
    assert out["beats_noise"]

    tuned[1] = _records([1.0, 2.0, 9.0], failed={0})
    lost = heldout_verdict(start, tuned)
    assert lost["lost_per_seed"] == [[], [0], []]
    assert not lost["beats_noise"]  # the improvement alone does not pass with a case lost


def test_heldout_verdict_refuses_unpaired_records_and_seeds_without_a_common_case():
    with pytest.raises(ValueError, match="paired"):
        heldout_verdict([_records([1.0])], [_records([1.0, 2.0])])
    with pytest.raises(ValueError, match="seed 0"):
        heldout_verdict([_records([1.0], failed={0})], [_records([1.0])])
