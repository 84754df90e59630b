"""sysid.monitor: mean NIS against its chi-square interval."""
from __future__ import annotations

import numpy as np

from sysid.estimators.monitor import NisMonitor, RateMeter


def test_consistent_nis_is_inside_and_inflated_nis_is_outside() -> None:
    rng = np.random.default_rng(3)
    good, bad = NisMonitor(p=1, window=100), NisMonitor(p=1, window=100)
    for value in rng.chisquare(1, size=300):
        good.add(value)
        bad.add(4.0 * value)
    assert good.summary()['nis_consistent'] is True
    assert bad.summary()['nis_consistent'] is False
    assert good.summary()['nis_window'] == 100
    low, high = good.interval()
    assert low < 1.0 < high


def test_empty_monitor_reports_none() -> None:
    assert NisMonitor(p=2).summary()['nis_mean'] == 'none'


def test_rate_meter_counts_per_second_between_readings() -> None:
    meter = RateMeter()
    assert meter.rate(0, 10.0) == 0.0
    assert meter.rate(50, 10.5) == 100.0
    assert meter.rate(50, 11.5) == 0.0
