"""Mean and standard error of correlated samples, and the impeller's torque and power from a run."""
import math

import numpy as np
import pytest

from openmmdem.analysis.loads import mean_and_sem


def _ar1(rng, phi, n, m=1):
    e = rng.standard_normal((m, n))
    x = np.empty((m, n))
    x[:, 0] = e[:, 0] / math.sqrt(1 - phi ** 2)
    for t in range(1, n):
        x[:, t] = phi * x[:, t - 1] + e[:, t]
    return x


def test_tau_int_of_an_ar1_series_matches_theory():
    rng = np.random.default_rng(0)
    for phi in (0.0, 0.5, 0.9):
        x = _ar1(rng, phi, 40000)[0]
        r = mean_and_sem(x, dt=1e-3)
        tau = (1 + phi) / (1 - phi)          # 1 + 2 sum phi^t
        assert r["tau_int"] == pytest.approx(tau, rel=0.15), phi
        assert r["tau_int_s"] == pytest.approx(r["tau_int"] * 1e-3)
        # the SEM is the true one, sqrt(tau var / n), not the naive std / sqrt(n)
        true_sem = math.sqrt(tau / (1 - phi ** 2) / len(x))
        assert r["sem"] == pytest.approx(true_sem, rel=0.15) and r["reliable"]


def test_sem_covers_the_true_mean_as_often_as_it_should():
    rng = np.random.default_rng(1)
    xs = _ar1(rng, 0.8, 3000, m=300)
    inside = [abs(mean_and_sem(x)["mean"]) < 2 * mean_and_sem(x)["sem"] for x in xs]
    assert 0.88 < np.mean(inside) < 0.99          # 95% for a Gaussian mean
    naive = [abs(x.mean()) < 2 * x.std(ddof=1) / math.sqrt(len(x)) for x in xs]
    assert np.mean(naive) < 0.6                   # counting correlated samples as independent fails


def test_short_and_empty_series():
    assert math.isnan(mean_and_sem([])["mean"])
    one = mean_and_sem([2.0])
    assert one["mean"] == 2.0 and math.isnan(one["sem"])
    r = mean_and_sem([1.0, np.nan, 3.0, 1.0, 3.0])
    assert r["n"] == 4 and r["mean"] == 2.0 and r["tau_int"] >= 1.0 and not r["reliable"]
