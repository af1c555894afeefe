"""The aggregates against independent computations: numpy by hand for the distributions and
the rank correlations, the binomial distribution summed exactly for the intervals."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from sheris.study import loads
from sheris.study.aggregate import aggregate, distribution, failure_rate, spearman
from sheris.study.record import METRICS

from .conftest import SMALL


def _ranks(x):
    """Average ranks (ties share the mean of their places), by hand."""
    x = np.asarray(x, dtype=float)
    order = np.argsort(x, kind="stable")
    ranks = np.empty(len(x))
    i = 0
    while i < len(x):
        j = i
        while j + 1 < len(x) and x[order[j + 1]] == x[order[i]]:
            j += 1
        ranks[order[i:j + 1]] = (i + j) / 2.0 + 1.0
        i = j + 1
    return ranks


def _pearson(a, b):
    a, b = a - a.mean(), b - b.mean()
    return float((a * b).sum() / math.sqrt((a * a).sum() * (b * b).sum()))


@settings(max_examples=30, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 6), st.floats(-1e3, 1e3, allow_nan=False)),
                min_size=3, max_size=40))
def test_spearman_is_the_correlation_of_the_ranks(pairs):
    x = [float(a) for a, _ in pairs]
    y = [b for _, b in pairs]
    got = spearman(x, y)
    if np.ptp(x) == 0 or np.ptp(y) == 0:
        assert got is None
        return
    want = _pearson(_ranks(x), _ranks(y))
    assert got["rho"] == pytest.approx(want, abs=1e-9)
    assert got["n"] == len(pairs)


def test_spearman_skips_missing_pairs_and_sees_monotone_relations():
    x = [1.0, 2.0, None, 3.0, 4.0, 5.0]
    y = [1.0, 8.0, 3.0, 27.0, None, 125.0]
    assert spearman(x, y) == {"rho": pytest.approx(1.0), "p": pytest.approx(0.0, abs=1e-6),
                              "n": 4}
    assert spearman(x, [-v if v is not None else None for v in y])["rho"] == pytest.approx(-1)
    assert spearman([1.0, 2.0], [3.0, 4.0]) is None


@settings(max_examples=30, deadline=None)
@given(st.lists(st.one_of(st.none(), st.floats(-1e6, 1e6, allow_nan=False)), min_size=1,
                max_size=50), st.sampled_from(["high", "low"]))
def test_distribution_by_hand(values, worse):
    ids = [f"run-{i}" for i in range(len(values))]
    got = distribution(values, ids, worse)
    given_ = [(v, i) for v, i in zip(values, ids) if v is not None]
    if not given_:
        assert got is None
        return
    x = np.sort([v for v, _ in given_])
    n = len(x)
    q = 0.95 if worse == "high" else 0.05
    pos = q * (n - 1)  # numpy's default (linear) percentile, by hand
    lo = int(math.floor(pos))
    p = x[lo] + (x[min(lo + 1, n - 1)] - x[lo]) * (pos - lo)
    med = x[n // 2] if n % 2 else 0.5 * (x[n // 2 - 1] + x[n // 2])
    worst = x[-1] if worse == "high" else x[0]
    assert got["n"] == n
    assert got["median"] == pytest.approx(med, rel=1e-12, abs=1e-9)
    assert got["p95"] == pytest.approx(p, rel=1e-12, abs=1e-9)
    assert got["worst"] == worst
    assert dict(given_)[got["worst"]] is not None
    first = next(i for v, i in given_ if v == worst)  # the first run with the worst value
    assert got["worst_run"] == first


def _binom_cdf(k, n, p):
    return sum(math.comb(n, i) * p ** i * (1 - p) ** (n - i) for i in range(k + 1))


def _clopper_pearson(k, n, alpha=0.05):
    """By bisection on the binomial tails, independent of scipy's beta quantiles."""
    def solve(f, lo=0.0, hi=1.0):  # f increasing in p, root in [lo, hi]
        for _ in range(80):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if f(mid) < 0 else (lo, mid)
        return 0.5 * (lo + hi)
    low = 0.0 if k == 0 else solve(lambda p: (1 - _binom_cdf(k - 1, n, p)) - alpha / 2)
    high = 1.0 if k == n else solve(lambda p: alpha / 2 - _binom_cdf(k, n, p))
    return low, high


@pytest.mark.parametrize("k, n", [(0, 10), (1, 10), (5, 10), (10, 10), (3, 200), (0, 1),
                                  (37, 1000)])
def test_clopper_pearson_by_bisection(k, n):
    got = failure_rate(k, n)
    low, high = _clopper_pearson(k, n)
    assert got["rate"] == k / n and got["failures"] == k and got["runs"] == n
    assert got["low"] == pytest.approx(low, abs=1e-9)
    assert got["high"] == pytest.approx(high, abs=1e-9)


@pytest.mark.parametrize("n", [10, 40])
@pytest.mark.parametrize("p", [0.01, 0.05, 0.3, 0.5, 0.9])
def test_the_interval_covers_the_true_rate(n, p):
    """The exact coverage (summed over every outcome, no sampling) is at least 95 %."""
    coverage = 0.0
    for k in range(n + 1):
        r = failure_rate(k, n)
        if r["low"] <= p <= r["high"]:
            coverage += math.comb(n, k) * p ** k * (1 - p) ** (n - k)
    assert coverage >= 0.95


def test_no_runs_no_rate():
    assert failure_rate(0, 0) == {"failures": 0, "runs": 0, "rate": None, "low": None,
                                  "high": None}


def _record(rid, label, k, tip_rms, rcm, violations, stiffness, error=None):
    metrics = None if error else {name: 0.0 for name in METRICS} | {
        "tip_rms": tip_rms, "rcm_max": rcm, "violations": violations}
    return {"id": rid, "label": label, "sample": k, "error": error, "metrics": metrics,
            "values": {"robot.tool.mount.xyz": [k * 1e-6, 0.0, -k * 1e-6],
                       "sim.sclera_stiffness": stiffness, "sim.eye_rotation": bool(k % 2)}}


def test_aggregate_of_known_records():
    study = loads(SMALL.replace("samples = 3", "samples = 4"))
    records = []
    for k in range(4):  # tip RMS grows with the stiffness; the circle's 4th run fails to run
        records.append(_record(f"teleop-adversarial-{k:05d}", "teleop-adversarial", k,
                               10e-6 * (k + 1), 30e-6, 0, 100.0 + k))
        records.append(_record(f"circle-{k:05d}", "circle", k, 5e-6 * (k + 1), 60e-6 * (k % 2),
                               k, 100.0 + k, error="boom" if k == 3 else None))
    s = aggregate(study, records)
    assert s["runs"] == 8 and s["errors"] == 1
    assert s["failure_rates"]["tip_rms"]["failures"] == 3  # 30, 40 um; the error
    assert s["failure_rates"]["rcm"]["failures"] == 2      # circle-00001; the error
    assert s["failure_rates"]["violations"]["failures"] == 3  # circle 1, 2; the error
    assert s["failure_rates"]["any"]["failures"] == 5  # teleop 2, 3; circle 1, 2, 3
    assert s["by_label"]["circle"]["failure_rates"]["any"]["failures"] == 3
    assert s["metrics"]["tip_rms"]["worst"] == pytest.approx(40e-6)
    assert s["metrics"]["tip_rms"]["worst_run"] == "teleop-adversarial-00003"
    assert s["metrics"]["tip_rms"]["n"] == 7
    sens = s["sensitivity"]
    assert set(sens) == {"robot.tool.mount.xyz[0]", "robot.tool.mount.xyz[1]",
                         "robot.tool.mount.xyz[2]", "sim.sclera_stiffness", "sim.eye_rotation"}
    assert sens["robot.tool.mount.xyz[1]"]["tip_rms"] is None  # constant: no ranking
    x = [100.0 + r["sample"] for r in records if r["metrics"]]
    y = [r["metrics"]["tip_rms"] for r in records if r["metrics"]]
    assert sens["sim.sclera_stiffness"]["tip_rms"]["rho"] == pytest.approx(
        _pearson(_ranks(x), _ranks(y)))
    assert sens["robot.tool.mount.xyz[2]"]["tip_rms"]["rho"] == pytest.approx(
        -sens["robot.tool.mount.xyz[0]"]["tip_rms"]["rho"])
    assert s["first_errors"] == ["circle-00003: boom"]
