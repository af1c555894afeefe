"""What a study's runs say together: per metric the distribution (median, the 95th percentile
toward the worse side, the worst and the run that produced it), per goal the failure rate with
a Clopper–Pearson confidence interval, and the sensitivity of each metric and failure to each
varied parameter (Spearman's rank correlation). All from the runs' records; SI units.

A goal's rate counts the runs scored on it (a cooperative run is not scored on the tracking
goals, nor a tracking run on the cooperative ones; :data:`sheris.study.record.MODE_GOALS`);
``any`` counts every run.
"""

from __future__ import annotations

import warnings

import numpy as np

from .record import GOALS, METRICS, mode_metrics, passed, study_goals

#: Confidence level of the failure rates' intervals.
CONFIDENCE = 0.95


def distribution(values, ids, worse: str) -> dict | None:
    """``{"n", "median", "p95", "worst", "worst_run"}`` of ``values`` (None skipped); ``p95``
    is the 95th percentile toward the worse side (the 5th when low is worse); None without a
    value."""
    pairs = [(float(v), i) for v, i in zip(values, ids) if v is not None]
    if not pairs:
        return None
    x = np.array([v for v, _ in pairs])
    j = int(np.argmax(x) if worse == "high" else np.argmin(x))
    return {"n": len(x), "median": float(np.median(x)),
            "p95": float(np.percentile(x, 95 if worse == "high" else 5)),
            "worst": float(x[j]), "worst_run": pairs[j][1]}


def failure_rate(failures: int, runs: int, confidence: float = CONFIDENCE) -> dict:
    """``{"failures", "runs", "rate", "low", "high"}``: the exact (Clopper–Pearson) interval of
    the failure probability at ``confidence``; rate and bounds None for no runs."""
    if runs == 0:
        return {"failures": 0, "runs": 0, "rate": None, "low": None, "high": None}
    from scipy.stats import binomtest

    ci = binomtest(failures, runs).proportion_ci(confidence_level=confidence, method="exact")
    return {"failures": failures, "runs": runs, "rate": failures / runs,
            "low": float(ci.low), "high": float(ci.high)}


def parameter_columns(study, records) -> dict:
    """``{name: values}`` of the varied parameters, one column per scalar (an array field one
    per element, ``field[i]``); booleans as 0/1, other choices as their index in ``values``.
    A record without values (its sample failed) gives None."""
    columns: dict = {}
    for v in study.vary:
        choices = list(v.distribution.values)
        rows = [None if r.get("values") is None else r["values"].get(v.field) for r in records]

        def number(x):
            if isinstance(x, bool):
                return float(x)
            if isinstance(x, (int, float)):
                return float(x)
            return float(choices.index(x)) if x in choices else None

        sample = next((x for x in rows if x is not None), None)
        if isinstance(sample, list) and v.distribution.kind != "choice":
            flat = [None if x is None else np.ravel(np.asarray(x, dtype=float)) for x in rows]
            for i in range(len(np.ravel(np.asarray(sample, dtype=float)))):
                columns[f"{v.field}[{i}]"] = [None if f is None else float(f[i]) for f in flat]
        else:
            columns[v.field] = [None if x is None else number(x) for x in rows]
    return columns


def spearman(x, y) -> dict | None:
    """``{"rho", "p", "n"}`` of the pairs where both are given; None when fewer than 3 or
    either side is constant (no ranking to correlate)."""
    pairs = [(a, b) for a, b in zip(x, y) if a is not None and b is not None]
    if len(pairs) < 3:
        return None
    a, b = np.array(pairs, dtype=float).T
    if np.ptp(a) == 0.0 or np.ptp(b) == 0.0:
        return None
    from scipy.stats import spearmanr

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = spearmanr(a, b)
    return {"rho": float(r.statistic), "p": float(r.pvalue), "n": len(pairs)}


def _targets(records, goals, metrics) -> dict:
    """The columns correlated with the parameters: each goal's failure (1; None for a run not
    scored on it) and each metric."""
    fails = [passed(r) for r in records]
    out = {f"fail_{g}": [float(not f[g]) if r.get("values") is not None and g in f else None
                         for f, r in zip(fails, records)] for g in goals}
    out["fail_any"] = [float(not all(f.values())) if r.get("values") is not None else None
                       for f, r in zip(fails, records)]
    for name in metrics:
        out[name] = [None if r.get("metrics") is None else r["metrics"].get(name)
                     for r in records]
    return out


def _group(records, modes) -> dict:
    """The distributions and failure rates of ``records``, runs of ``modes``."""
    goals = study_goals(modes)
    ids = [r["id"] for r in records]
    metrics = {name: distribution([None if r.get("metrics") is None else r["metrics"].get(name)
                                   for r in records], ids, METRICS[name][1])
               for name in mode_metrics(modes)}
    fails = [passed(r) for r in records]
    rates = {g: failure_rate(sum(not f[g] for f in fails if g in f),
                             sum(g in f for f in fails)) for g in goals}
    rates["any"] = failure_rate(sum(not all(f.values()) for f in fails), len(records))
    return {"runs": len(records), "errors": sum(r.get("error") is not None for r in records),
            "metrics": metrics, "failure_rates": rates}


def aggregate(study, records) -> dict:
    """The study's summary (JSON-ready): overall and per run label, the sensitivity table,
    the first errors."""
    records = sorted(records, key=lambda r: (r["sample"], study.labels.index(r["label"])))
    modes = [case.mode for case in study.cases]
    goals = study_goals(modes)
    out = {"study": study.name, "digest": study.digest, "samples": study.samples,
           "runs_expected": study.runs, "confidence": CONFIDENCE,
           "goals": {g: {"metric": GOALS[g].metric,
                         ("min" if GOALS[g].at_least else "max"): GOALS[g].limit}
                     for g in goals},
           **_group(records, modes),
           "by_label": {label: _group([r for r in records if r["label"] == label],
                                      [study.case(label).mode])
                        for label in study.labels},
           "first_errors": [f"{r['id']}: {r['error']}" for r in records if r.get("error")][:5]}
    params = parameter_columns(study, records)
    targets = _targets(records, goals, mode_metrics(modes))
    out["sensitivity"] = {p: {t: spearman(x, y) for t, y in targets.items()}
                          for p, x in params.items()}
    return out
