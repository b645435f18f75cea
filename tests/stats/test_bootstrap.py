"""bocurriculum.stats.bootstrap: the seeded percentile bootstraps of a mean and of a paired
difference over test episodes."""

from __future__ import annotations

import numpy as np
import pytest

from bocurriculum.stats import bootstrap_mean, paired_bootstrap


def test_paired_bootstrap_covers_known_difference_and_is_deterministic():
    rng = np.random.default_rng(1)
    base = rng.normal(400, 150, size=300)  # large shared per-episode variation
    a = base + 25.0 + rng.normal(0, 10, size=300)
    b = base + rng.normal(0, 10, size=300)
    mean, lo, hi = paired_bootstrap(a, b, n_boot=4000, seed=3)
    assert lo < 25.0 < hi
    assert lo < mean < hi
    assert hi - lo < 5.0  # pairing removes the shared variation
    assert paired_bootstrap(a, b, n_boot=4000, seed=3) == (mean, lo, hi)
    assert paired_bootstrap(a, b, n_boot=4000, seed=4) != (mean, lo, hi)
    # a Generator is accepted as well
    g1 = paired_bootstrap(a, b, 500, np.random.default_rng(9))
    assert g1 == paired_bootstrap(a, b, 500, np.random.default_rng(9))


def test_paired_bootstrap_rejects_bad_input():
    with pytest.raises(ValueError, match="same length"):
        paired_bootstrap([1, 2, 3], [1, 2])
    with pytest.raises(ValueError, match="empty"):
        paired_bootstrap([], [])
    with pytest.raises(ValueError, match="finite"):
        paired_bootstrap([1.0, np.nan], [0.0, 0.0])
    with pytest.raises(ValueError, match="n_boot"):
        paired_bootstrap([1.0], [0.0], n_boot=0)
    with pytest.raises(ValueError, match="seed"):
        paired_bootstrap([1.0], [0.0], seed=-1)


def test_bootstrap_mean_single_value_is_degenerate():
    assert bootstrap_mean([5.0], 100, 0) == (5.0, 5.0, 5.0)


def test_bootstrap_mean_interval_is_95_percent_wide():
    # Independent reference: for n = 400 normal values the percentile-bootstrap interval of
    # the mean is about mean +- 1.96 s / sqrt(n) (s with ddof 0); 80% would be 0.65x as wide.
    x = np.random.default_rng(5).normal(0.0, 10.0, size=400)
    mean, lo, hi = bootstrap_mean(x, n_boot=20_000, seed=0)
    half = 1.959964 * x.std() / np.sqrt(x.size)
    assert (hi - lo) / 2 == pytest.approx(half, rel=0.05)
    assert mean == pytest.approx(x.mean())
