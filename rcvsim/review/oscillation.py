"""How strongly a signal oscillates: the largest sinusoid in a frequency band.

A path-following loop that is close to instability shows a sustained sinusoid in its steering
(and its deviation) at the loop's crossover, well below the sensor-noise chatter, which is
broadband. So "does it oscillate" is measured as the amplitude of the largest spectral peak in
a band, not as an rms (which noise dominates).
"""

from __future__ import annotations

import numpy as np

# Issue 22's measure of a path follower's steering cycle: the largest sinusoid of the steering
# error (command minus the reference's steering) in this band after the first curve (a loop near
# instability cycles at 0.5-2 Hz; from 0.25 Hz it needs 8 s of signal) must stay within the limit.
STEERING_OSC_BAND_HZ = (0.25, 3.0)
STEERING_OSC_LIMIT_RAD = 0.02

# Zero padding of the periodogram: the peak of a sinusoid between bins is found to within
# 1/8 of a bin, where the Hann window's scalloping loss is < 1 % (it is 15 % half-way).
_PADDING = 8


def dominant_oscillation(signal: np.ndarray, *, ts_s: float,
                         band_hz: tuple[float, float]) -> tuple[float, float]:
    """(frequency Hz, amplitude) of the largest sinusoid in band_hz of signal (n,) sampled at ts_s.

    Mean removed, Hann window (its coherent gain 1/2 divided out), zero padded; amplitude is
    the sinusoid's peak value in the signal's unit. Needs at least two periods of the band's
    lowest frequency; returns (nan, nan) for a shorter signal.
    """
    x = np.asarray(signal, dtype=float)
    n = len(x)
    if n * ts_s * band_hz[0] < 2.0 or n < 4:
        return float("nan"), float("nan")
    window = np.hanning(n)
    spectrum = np.abs(np.fft.rfft((x - x.mean()) * window, n=_PADDING * n))
    freqs = np.fft.rfftfreq(_PADDING * n, ts_s)
    inside = (freqs >= band_hz[0]) & (freqs <= band_hz[1])
    if not np.any(inside):
        return float("nan"), float("nan")
    i = np.flatnonzero(inside)[np.argmax(spectrum[inside])]
    return float(freqs[i]), float(2.0 * spectrum[i] / window.sum())
