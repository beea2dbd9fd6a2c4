"""rcvsim.review.oscillation against sinusoids of known amplitude and frequency."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rcvsim.review.oscillation import dominant_oscillation

TS_S = 0.05


@pytest.mark.parametrize("freq_hz", [0.3, 0.317, 1.05])
def test_recovers_a_sinusoid_under_broadband_noise(freq_hz, rng):
    """30 s of a 20 mrad sinusoid plus 10 mrad white noise (the steering-chatter scale) and an
    offset: amplitude within 10 % (the noise's share of the peak bin is ~5 %, the scalloping
    left after 8x zero padding < 1 %), frequency within 0.01 Hz (a padded bin is 0.004 Hz)."""
    t = TS_S * np.arange(600)
    signal = 0.05 + 0.02 * np.sin(2 * math.pi * freq_hz * t + 0.4) + rng.normal(0.0, 0.01, t.size)
    freq, amplitude = dominant_oscillation(signal, ts_s=TS_S, band_hz=(0.1, 2.0))
    assert freq == pytest.approx(freq_hz, abs=0.01)
    assert amplitude == pytest.approx(0.02, rel=0.10)


def test_ignores_peaks_outside_the_band():
    t = TS_S * np.arange(600)
    signal = 0.1 * np.sin(2 * math.pi * 4.0 * t) + 0.01 * np.sin(2 * math.pi * 0.5 * t)
    freq, amplitude = dominant_oscillation(signal, ts_s=TS_S, band_hz=(0.1, 2.0))
    assert freq == pytest.approx(0.5, abs=0.01) and amplitude == pytest.approx(0.01, rel=0.05)


def test_too_short_for_the_band_is_nan():
    freq, amplitude = dominant_oscillation(np.zeros(30), ts_s=TS_S, band_hz=(0.1, 2.0))   # 1.5 s < 2 / 0.1 Hz
    assert math.isnan(freq) and math.isnan(amplitude)
