r"""Significance tests for comparing estimators: spreads, paired differences, and many tests at once.

Defined in the chapter "Least squares, the bias estimate and its limit" (``book/least_squares.md``)
and used by the estimation chapters and "The comparison, rerun" (``book/comparison.md``).

* :func:`pooled_sd` -- a standard deviation pooled over groups with their own means, and its
  chi-square confidence interval;
* :func:`variance_tests` -- do two independent samples spread alike? The F test, Levene's test
  and the Brown-Forsythe test (Levene's about the median, robust to heavy tails);
* :func:`pitman_morgan` -- the same question for *paired* samples (common random numbers): the
  variances are equal exactly when the sum and the difference are uncorrelated;
* :func:`hotelling_mean_test` -- is the mean of a sample of vectors (estimation errors) zero?
* :func:`holm` -- Holm's step-down adjustment of p-values for multiplicity;
* :class:`TestFamily` -- the tests of one page, declared in number, each verdict asserted as it
  is made and all of them checked together under Holm's correction at the end.

Spreads are compared with tests on variances, never with tests on means.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import special

from magcal_lite._validation import as_count, as_float_array, as_scalar, check_choice

__all__ = [
    "PooledSD",
    "pooled_sd",
    "VarianceTest",
    "variance_tests",
    "PitmanMorgan",
    "pitman_morgan",
    "hotelling_mean_test",
    "holm",
    "TestFamily",
]


def _level(level: float) -> float:
    value = as_scalar(level, "level")
    if not 0 < value < 1:
        raise ValueError(f"level must lie strictly between 0 and 1 (e.g. 0.95); got {value}")
    return value


def _sample(value: ArrayLike, name: str, minimum: int = 2) -> NDArray[np.float64]:
    arr = as_float_array(value, name)
    if arr.ndim != 1 or arr.size < minimum:
        raise ValueError(f"{name} must be a 1-D sample of at least {minimum} values; got shape {arr.shape}")
    return arr


@dataclass(frozen=True)
class PooledSD:
    """A standard deviation pooled over groups, each about its own mean.

    Attributes
    ----------
    sd : float
        :math:`s_p = \\sqrt{\\sum_g (n_g - 1)s_g^2/\\sum_g (n_g - 1)}`, in the unit of the data.
    dof : int
        Degrees of freedom :math:`\\sum_g (n_g - 1)`.
    interval : tuple of float
        Its two-sided confidence interval at ``level``, from :math:`\\nu s_p^2/\\sigma^2 \\sim
        \\chi^2_\\nu` (normal, independent data).
    level : float
    """

    sd: float
    dof: int
    interval: tuple[float, float]
    level: float


def pooled_sd(groups: list[ArrayLike] | tuple[ArrayLike, ...], level: float = 0.95) -> PooledSD:
    r"""Pool the variances of independent groups (each with its own mean) into one sd, with its interval.

    Parameters
    ----------
    groups : sequence of array_like, each 1-D with at least 2 values
    level : float
        Confidence level of the interval (default 0.95).
    """
    if isinstance(groups, np.ndarray) or not isinstance(groups, (list, tuple)) or not groups:
        raise TypeError("groups must be a non-empty list or tuple of 1-D samples")
    lv = _level(level)
    xs = [_sample(g, f"groups[{k}]") for k, g in enumerate(groups)]
    dof = sum(x.size - 1 for x in xs)
    var = sum((x.size - 1) * x.var(ddof=1) for x in xs) / dof
    sd = float(np.sqrt(var))
    # The chi-square quantiles as scipy.stats.chi2.ppf computes them (2 P^-1(dof/2, q)), from
    # scipy.special: importing scipy.stats costs the command line half a second.
    lo = sd * np.sqrt(dof / (2 * special.gammaincinv(dof / 2, 0.5 + lv / 2)))
    hi = sd * np.sqrt(dof / (2 * special.gammaincinv(dof / 2, 0.5 - lv / 2)))
    return PooledSD(sd=sd, dof=int(dof), interval=(float(lo), float(hi)), level=lv)


@dataclass(frozen=True)
class VarianceTest:
    """Do two independent samples spread alike? Three tests of equal variances, two-sided.

    Attributes
    ----------
    ratio : float
        :math:`s_a^2/s_b^2`.
    f_p : float
        The F test (exact for normal data, sensitive to heavy tails).
    levene_p : float
        Levene's test (absolute deviations from the means).
    brown_forsythe_p : float
        The Brown-Forsythe test (absolute deviations from the medians), robust to non-normal data.
    """

    ratio: float
    f_p: float
    levene_p: float
    brown_forsythe_p: float


def variance_tests(a: ArrayLike, b: ArrayLike) -> VarianceTest:
    """Test whether two independent 1-D samples have equal variances (F, Levene, Brown-Forsythe)."""
    x, y = _sample(a, "a"), _sample(b, "b")
    for name, v in (("a", x), ("b", y)):
        if not v.var(ddof=1) > 0:
            raise ValueError(f"{name} must not be constant: its variance is zero, and no test of variances is defined")
    ratio = float(x.var(ddof=1) / y.var(ddof=1))
    d1, d2 = x.size - 1, y.size - 1
    from scipy import stats

    f_p = float(min(1.0, 2 * min(stats.f.cdf(ratio, d1, d2), stats.f.sf(ratio, d1, d2))))
    return VarianceTest(ratio, f_p, float(stats.levene(x, y, center="mean").pvalue),
                        float(stats.levene(x, y, center="median").pvalue))


@dataclass(frozen=True)
class PitmanMorgan:
    """The Pitman-Morgan test of equal variances for paired samples.

    Attributes
    ----------
    ratio : float
        :math:`s_a^2/s_b^2` over the pairs.
    correlation : float
        The correlation :math:`r` of :math:`a + b` with :math:`a - b`; zero exactly when the
        variances are equal.
    p : float
        Two-sided p-value of :math:`t = r\\sqrt{N - 2}/\\sqrt{1 - r^2}` on N - 2 degrees of freedom.
    """

    ratio: float
    correlation: float
    p: float


def pitman_morgan(a: ArrayLike, b: ArrayLike) -> PitmanMorgan:
    r"""Test equal variances of two samples paired trial by trial (e.g. common random numbers).

    :math:`\operatorname{Cov}(a + b, a - b) = \operatorname{Var}a - \operatorname{Var}b`, so the
    variances are equal exactly when the sum and the difference are uncorrelated; the test is the
    usual t test of that correlation. Samples that agree pair by pair (``a == b``) have ratio 1
    and p = 1.
    """
    x, y = _sample(a, "a", 3), _sample(b, "b", 3)
    if x.shape != y.shape:
        raise ValueError(f"a and b must be paired: the same length; got {x.size} and {y.size}")
    ratio = float(x.var(ddof=1) / y.var(ddof=1))
    s, d = x + y, x - y
    if np.ptp(d) == 0 or np.ptp(s) == 0:
        return PitmanMorgan(ratio, 0.0, 1.0)
    r = float(np.corrcoef(s, d)[0, 1])
    n = x.size
    t = r * np.sqrt((n - 2) / max(1.0 - r * r, np.finfo(float).tiny))
    from scipy import stats

    return PitmanMorgan(ratio, r, float(min(1.0, 2 * stats.t.sf(abs(t), n - 2))))


def hotelling_mean_test(errors: ArrayLike) -> float:
    r"""p-value of Hotelling's test that vectors ``errors`` (N, p) have mean zero (e.g. an unbiased estimator).

    :math:`T^2 = N\bar{\mathbf e}^\mathsf{T}S^{-1}\bar{\mathbf e}`, with :math:`S` the sample
    covariance, and :math:`\frac{N - p}{p(N - 1)}T^2 \sim F_{p, N - p}` for normal errors. One test
    for all p components, with their correlations, instead of p tests.
    """
    e = as_float_array(errors, "errors")
    if e.ndim != 2 or e.shape[0] <= e.shape[1]:
        raise ValueError(f"errors must have shape (N, p) with N > p; got {e.shape}")
    n, k = e.shape
    mean = e.mean(axis=0)
    t2 = n * mean @ np.linalg.solve(np.cov(e, rowvar=False).reshape(k, k), mean)
    from scipy import stats

    return float(stats.f.sf((n - k) / (k * (n - 1)) * t2, k, n - k))


def holm(pvalues: ArrayLike) -> NDArray[np.float64]:
    r"""Holm's step-down adjusted p-values, in the order given.

    Sorted ascending, :math:`\tilde p_{(i)} = \max_{j \le i} \min(1, (m - j + 1)p_{(j)})`; a test is
    significant at level alpha, with the family-wise error rate held at alpha, when its adjusted
    p-value is below alpha.
    """
    p = as_float_array(pvalues, "pvalues")
    if p.ndim != 1 or np.any((p < 0) | (p > 1)):
        raise ValueError(f"pvalues must be a 1-D array of probabilities in [0, 1]; got {p}")
    m = p.size
    order = np.argsort(p, kind="stable")
    adjusted = np.minimum(1.0, np.maximum.accumulate((m - np.arange(m)) * p[order]))
    out = np.empty(m)
    out[order] = adjusted
    return out


_CLAIMS = ("significant", "not significant")


@dataclass
class TestFamily:
    """The significance tests of one page, corrected together by Holm's method.

    Declare how many tests the page runs; :meth:`claim` records each test with the verdict the
    text states, and asserts at once a sufficient condition for Holm's verdict over the whole
    family, whatever the other tests give: "significant" needs ``p * n_tests < alpha``
    (then Holm rejects), "not significant" needs ``p >= alpha`` (Holm never rejects it).
    :meth:`check` runs Holm over all of them at the end and asserts that the count is the
    declared one and that every verdict stands. :meth:`record` adds a test whose verdict the
    text takes from Holm's at the end (:meth:`significant`).

    Parameters
    ----------
    n_tests : int
        How many tests the page runs.
    alpha : float
        Family-wise error rate (default 0.05).
    """

    __test__ = False                                   # a helper, not a pytest test class

    n_tests: int
    alpha: float = 0.05
    names: list[str] = field(default_factory=list, init=False)
    pvalues: list[float] = field(default_factory=list, init=False)
    claims: list[str] = field(default_factory=list, init=False)

    def __post_init__(self) -> None:
        self.n_tests = as_count(self.n_tests, "n_tests")
        a = as_scalar(self.alpha, "alpha")
        if not 0 < a < 1:
            raise ValueError(f"alpha must lie strictly between 0 and 1; got {a}")
        self.alpha = a

    def claim(self, name: str, p: float, verdict: str, *, defer: bool = False) -> float:
        """Record test ``name`` with p-value ``p`` and the text's ``verdict``; returns ``p``.

        Raises AssertionError, naming the test, if the verdict is not assured under Holm's
        correction over ``n_tests`` tests, or if the family already holds ``n_tests`` tests.
        With ``defer`` (for a p-value between those sufficient conditions) only :meth:`check`
        decides, once every test of the page is in.
        """
        if not isinstance(name, str) or name in self.names:
            raise ValueError(f"name must be a new string; got {name!r}")
        check_choice(verdict, "verdict", _CLAIMS)
        pv = as_scalar(p, "p")
        if not 0 <= pv <= 1:
            raise ValueError(f"p must be a probability; got {pv}")
        if len(self.names) >= self.n_tests:
            raise AssertionError(f"the page declared {self.n_tests} tests; {name!r} would be one more")
        if not defer and verdict == "significant" and not pv * self.n_tests < self.alpha:
            raise AssertionError(f"{name}: p = {pv:.3g} is not significant after correcting for {self.n_tests} tests")
        if not defer and verdict == "not significant" and not pv >= self.alpha:
            raise AssertionError(f"{name}: p = {pv:.3g} is significant at {self.alpha}, not 'not significant'")
        self.names.append(name)
        self.pvalues.append(pv)
        self.claims.append(verdict)
        return pv

    def record(self, name: str, p: float) -> float:
        """Record test ``name`` without a verdict yet: the text takes Holm's, from :meth:`significant` after :meth:`check`."""
        self.claim(name, p, "not significant", defer=True)
        self.claims[-1] = ""
        return p

    def significant(self, name: str) -> bool:
        """Holm's verdict on test ``name`` over the tests recorded so far (call it after :meth:`check`)."""
        adjusted = self.adjusted()
        if name not in adjusted:
            raise KeyError(f"no test named {name!r}")
        return bool(adjusted[name] < self.alpha)

    def adjusted(self) -> dict[str, float]:
        """Holm-adjusted p-values of the tests recorded so far, by name."""
        return dict(zip(self.names, holm(np.array(self.pvalues)))) if self.names else {}

    def check(self) -> int:
        """Assert that all ``n_tests`` tests ran and that Holm's correction confirms every verdict; returns the count."""
        if len(self.names) != self.n_tests:
            raise AssertionError(f"the page declared {self.n_tests} tests and ran {len(self.names)}")
        for (name, q), verdict in zip(self.adjusted().items(), self.claims):
            if verdict and (q < self.alpha) != (verdict == "significant"):
                raise AssertionError(f"{name}: Holm-adjusted p = {q:.3g} contradicts the verdict {verdict!r}")
        return self.n_tests
