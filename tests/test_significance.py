"""Tests of magcal_lite.significance: pooled sd, variance tests, Pitman-Morgan, Holm, TestFamily."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from magcal_lite import significance as sig


def test_pooled_sd_and_its_interval_cover_the_truth():
    rng = np.random.default_rng(0)
    covered = 0
    for _ in range(400):
        groups = [rng.normal(mu, 2.0, 10) for mu in (0.0, 5.0, -3.0)]
        p = sig.pooled_sd(groups)
        covered += p.interval[0] < 2.0 < p.interval[1]
    assert p.dof == 27 and 0.92 < covered / 400 < 0.98               # a 95 % interval
    same = sig.pooled_sd([np.array([1.0, 2.0, 3.0]), np.array([10.0, 11.0, 12.0])])
    assert np.isclose(same.sd, 1.0)
    with pytest.raises(TypeError, match="groups"):
        sig.pooled_sd(np.ones((2, 5)))
    with pytest.raises(ValueError, match="level"):
        sig.pooled_sd([np.ones(3)], level=95)
    with pytest.raises(ValueError, match="groups\\[0\\]"):
        sig.pooled_sd([np.ones(1)])


@pytest.mark.parametrize("level", [0.95, 0.9])
def test_pooled_sd_interval_is_the_chi_square_interval(level):
    groups = [np.array([1.0, 2.0, 4.0]), np.array([0.0, 3.0])]          # dof = 2 + 1
    p = sig.pooled_sd(groups, level=level)
    ss = 14 / 3 + 9 / 2                                                  # the groups' sums of squares
    assert p.dof == 3 and np.isclose(p.sd, np.sqrt(ss / 3), rtol=1e-14)
    lo = np.sqrt(ss / stats.chi2.ppf((1 + level) / 2, 3))               # nu s^2 / chi2 quantiles
    hi = np.sqrt(ss / stats.chi2.ppf((1 - level) / 2, 3))
    np.testing.assert_allclose(p.interval, (lo, hi), rtol=1e-10)


def test_variance_tests_find_a_real_difference_and_not_a_false_one():
    rng = np.random.default_rng(1)
    a, b, c = rng.normal(0, 1, 200), rng.normal(3, 1, 300), rng.normal(0, 2, 200)
    same, differ = sig.variance_tests(a, b), sig.variance_tests(a, c)
    assert min(same.f_p, same.levene_p, same.brown_forsythe_p) > 0.01     # means differ, spreads do not
    assert max(differ.f_p, differ.levene_p, differ.brown_forsythe_p) < 1e-6 and differ.ratio < 0.5
    assert np.isclose(same.brown_forsythe_p, stats.levene(a, b, center="median").pvalue)
    with pytest.raises(ValueError, match="a must"):
        sig.variance_tests([1.0], b)
    near = sig.variance_tests(a, 1.0001 * a)                              # ratio 1: two-sided p is 1, not 1/2
    assert near.f_p > 0.99 and np.isclose(near.f_p, sig.variance_tests(1.0001 * a, a).f_p, rtol=1e-6)
    with pytest.raises(ValueError, match="b must not be constant"):          # not a NaN ratio with f_p = 1
        sig.variance_tests(a, [2.0, 2.0, 2.0])


def test_pitman_morgan_is_a_paired_variance_test():
    rng = np.random.default_rng(2)
    common = rng.normal(0, 1, 1000)
    a = common + rng.normal(0, 0.1, 1000)
    b = common + rng.normal(0, 0.1, 1000)
    c = 1.05 * common + rng.normal(0, 0.1, 1000)                      # 10 % more variance
    assert sig.pitman_morgan(a, b).p > 0.01
    paired, unpaired = sig.pitman_morgan(c, a), sig.variance_tests(c, a)
    assert paired.p < 1e-6 < 0.05 < unpaired.f_p                     # pairing sees what the F test cannot
    assert sig.pitman_morgan(a, a) == sig.PitmanMorgan(1.0, 0.0, 1.0)
    with pytest.raises(ValueError, match="paired"):
        sig.pitman_morgan(a, b[:10])


def test_holm_against_a_worked_example():
    np.testing.assert_allclose(sig.holm([0.01, 0.04, 0.03, 0.005]), [0.03, 0.06, 0.06, 0.02])
    assert sig.holm([0.5]).tolist() == [0.5] and sig.holm([0.9, 0.3]).tolist() == [0.9, 0.6]
    with pytest.raises(ValueError, match="pvalues"):
        sig.holm([1.5])


def test_test_family_asserts_verdicts_and_their_count():
    fam = sig.TestFamily(3)
    fam.claim("a", 0.001, "significant")
    with pytest.raises(AssertionError, match="not significant after correcting"):
        fam.claim("b", 0.02, "significant")                          # 0.02 * 3 > 0.05
    with pytest.raises(AssertionError, match="is significant at"):
        fam.claim("b", 0.02, "not significant")
    fam.claim("b", 0.2, "not significant")
    with pytest.raises(AssertionError, match="declared 3 tests and ran 2"):
        fam.check()
    fam.claim("c", 0.7, "not significant")
    assert fam.check() == 3 and set(fam.adjusted()) == {"a", "b", "c"}
    with pytest.raises(AssertionError, match="one more"):
        fam.claim("d", 0.9, "not significant")
    with pytest.raises(ValueError, match="verdict"):
        sig.TestFamily(2).claim("x", 0.1, "maybe")
    with pytest.raises(ValueError, match="name"):
        fam.claim("a", 0.9, "not significant")


def test_test_family_records_tests_whose_verdict_holm_gives():
    fam = sig.TestFamily(3)
    fam.claim("a", 0.001, "significant")
    fam.record("b", 0.02)
    fam.record("c", 0.3)
    assert fam.check() == 3
    assert fam.significant("a") and fam.significant("b") and not fam.significant("c")    # 0.02 x 2 < 0.05
    with pytest.raises(KeyError, match="no test"):
        fam.significant("z")
