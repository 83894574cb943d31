#!/usr/bin/env python3
"""Reference EMG envelope computed by scipy, for tests/emg.rs (`the_envelope_equals_scipy`).

Run once by a developer (not by CI):  pip install numpy scipy && python3 tools/emg_scipy_fixture.py
It writes tests/fixtures/emg/scipy_envelope.csv: a synthetic raw EMG channel (2000 Hz, 1.5 s:
noise bursts modulated like a gait cycle, a DC offset and a slow drift) and, as scipy computes
them with gaitlab's default settings,
  band_v      = filtfilt(*butter(2, [20, 450], 'bandpass', fs=2000), raw - mean(raw))
  envelope_v  = filtfilt(*butter(2, 6, 'lowpass', fs=2000), abs(band_v))
filtfilt with its default padding (odd, 3 * max(len(a), len(b))).
"""
import os
import numpy as np
import scipy
from scipy.signal import butter, filtfilt

RATE = 2000.0
N = 3000

rng = np.random.default_rng(14)
t = np.arange(N) / RATE
burst = np.exp(-((t - 0.35) / 0.08) ** 2) + 0.6 * np.exp(-((t - 1.05) / 0.12) ** 2)
raw = 1e-3 * (0.05 + burst) * rng.standard_normal(N) + 2e-4 + 5e-5 * np.sin(2 * np.pi * 0.7 * t)

b, a = butter(2, [20.0, 450.0], btype="bandpass", fs=RATE)
band = filtfilt(b, a, raw - raw.mean())
b, a = butter(2, 6.0, btype="lowpass", fs=RATE)
envelope = filtfilt(b, a, np.abs(band))

out = os.path.join(os.path.dirname(__file__), "..", "tests", "fixtures", "emg", "scipy_envelope.csv")
with open(out, "w") as f:
    f.write(f"# made by tools/emg_scipy_fixture.py with scipy {scipy.__version__}, numpy {np.__version__}; rate 2000 Hz\n")
    f.write("raw_v,band_v,envelope_v\n")
    for r, bv, e in zip(raw, band, envelope):
        f.write(f"{float(r)!r},{float(bv)!r},{float(e)!r}\n")
print("wrote", os.path.normpath(out))
