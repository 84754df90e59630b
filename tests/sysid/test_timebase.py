"""The one time base: ns <-> s, stamps, sample indices and the delay-to-samples rule."""
from __future__ import annotations

import pytest

from sysid.errors import ConfigError
from sysid.timebase import (
    from_stamp,
    iso_utc,
    NS_PER_S,
    sample_index,
    sample_stamp_ns,
    split_samples,
    to_ns,
    to_seconds,
    to_stamp,
    whole_samples,
)


def test_ns_and_seconds_round_trip_to_the_nanosecond() -> None:
    assert to_seconds(1_585_866_235_112_000_000) == 1585866235.112
    assert to_ns(0.1) == 100_000_000 and to_ns(1585866235.112) == 1_585_866_235_112_000_000
    for ns in (0, 1, 999_999_999, 1_000_000_000, 1_700_000_000_123_456_789):
        assert from_stamp(*to_stamp(ns)) == ns
    assert to_stamp(1_500_000_001) == (1, 500_000_001)
    assert NS_PER_S == 10 ** 9


def test_sample_stamps_and_indices_agree_on_the_grid() -> None:
    # 3 * 0.1 is 0.30000000000000004 in floats; the stamp is still whole nanoseconds.
    assert sample_stamp_ns(3, 0.1) == 300_000_000
    for k in (0, 1, 7, 30, 12345, 10 ** 7):
        assert sample_index(sample_stamp_ns(k, 0.1), 0.1) == k
    assert sample_index(149_000_000, 0.1) == 1 and sample_index(151_000_000, 0.1) == 2


@pytest.mark.parametrize(('duration', 'dt', 'whole', 'fraction'), [
    (3.0, 0.1, 30, 0.0),                      # 3.0 / 0.1 = 29.999999999999996 in floats
    (3.0000000000000004, 0.1, 30, 0.0),
    (2.9999999999, 0.1, 30, 0.0),             # within 1e-9 sample of a whole number
    (0.25, 0.1, 2, 0.05),
    (0.0, 0.1, 0, 0.0),
])
def test_split_samples_rule(duration: float, dt: float, whole: int, fraction: float) -> None:
    d, frac = split_samples(duration, dt)
    assert d == whole and frac == pytest.approx(fraction, abs=1e-12)


def test_whole_samples_refuses_fractions_and_negative_durations() -> None:
    assert whole_samples('model.input_delay', 1.5, 0.5) == 3
    assert whole_samples('model.input_delay', 3.0, 0.1) == 30
    for bad in (0.7, -0.5, float('nan'), float('inf')):
        with pytest.raises(ConfigError, match='model.input_delay must be a non-negative '
                                              'multiple of Ts = 0.5 s'):
            whole_samples('model.input_delay', bad, 0.5)


def test_iso_utc_rounds_like_the_seconds() -> None:
    assert iso_utc(1585866235.1119) == '2020-04-02T22:23:55.112Z'
