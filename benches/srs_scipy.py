#!/usr/bin/env python3
"""The SRS bench of `benches/srs.rs`, in Python, side by side.

Run `cargo bench --bench srs` first: it writes the signal (10^6 samples at 10 kHz,
seeded Gaussian noise) to target/srs_bench_signal.csv, the Rust absacc SRS to
target/srs_bench_rust.csv, and criterion's timings under target/criterion/srs/.
This script times, on the same signal, the 92 frequencies f_k = 10·2^(k/12) Hz
(10 Hz to 2 kHz) and Q = 10:

- a per-frequency scipy.signal.lfilter loop with Smallwood's absolute-acceleration
  coefficients (absacc only, primary only: less than the Rust run computes);
- pyyeti's srs.srs (absacce, maximax, time='total', no upsampling), on one process and,
  when pyyeti chooses to, in parallel;

then prints the ratios to the Rust medians and the largest difference of the spectra.
Needs numpy and scipy (pip install scipy); pyyeti is optional (pip install pyyeti).
"""

import json
import pathlib
import time

import numpy as np
from scipy import signal as sps

ROOT = pathlib.Path(__file__).resolve().parent.parent
TARGET = ROOT / "target"
Q = 10.0
REPEATS = 3


def smallwood_absacc(q, dt, wn):
    """Smallwood's ramp-invariant absolute-acceleration filter (b, a)."""
    zeta = 1.0 / (2.0 * q)
    wd = wn * np.sqrt(1.0 - zeta * zeta)
    e = np.exp(-zeta * wn * dt)
    k = dt * wd
    c = e * np.cos(k)
    sp = e * np.sin(k) / k
    return np.array([1.0 - sp, 2.0 * (sp - c), e * e - sp]), np.array([1.0, -2.0 * c, e * e])


def scipy_loop(x, dt, frequency_hz):
    out = np.empty(len(frequency_hz))
    for j, f in enumerate(frequency_hz):
        b, a = smallwood_absacc(Q, dt, 2.0 * np.pi * f)
        y = sps.lfilter(b, a, x)
        out[j] = max(y.max(), -y.min())
    return out


def best_of(fn):
    times, result = [], None
    for _ in range(REPEATS):
        start = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - start)
    return min(times), result


def criterion_median_s(name):
    path = TARGET / "criterion" / "srs" / name / "new" / "estimates.json"
    return json.loads(path.read_text())["median"]["point_estimate"] * 1e-9


def db(a, b):
    return np.max(np.abs(20.0 * np.log10(a / b)))


def main():
    data = np.loadtxt(TARGET / "srs_bench_signal.csv", delimiter=",", skiprows=1)
    t, x = data[:, 0], data[:, 1]
    dt = (t[-1] - t[0]) / (len(t) - 1)
    frequency_hz = 10.0 * 2.0 ** (np.arange(92) / 12.0)
    rust = np.loadtxt(TARGET / "srs_bench_rust.csv", delimiter=",", skiprows=1)
    assert np.allclose(rust[:, 0], frequency_hz)
    rust_all = criterion_median_s("1e6_samples_92_freqs_all_cores")
    rust_one = criterion_median_s("1e6_samples_92_freqs_one_core")
    print(f"signal: {len(x)} samples, dt {dt:g} s; {len(frequency_hz)} frequencies, Q {Q:g}")
    print(f"rust (criterion median): all cores {rust_all * 1e3:.1f} ms, one core {rust_one * 1e3:.1f} ms")

    scipy_s, scipy_srs = best_of(lambda: scipy_loop(x, dt, frequency_hz))
    print(
        f"scipy lfilter loop (absacc, one core): {scipy_s * 1e3:.0f} ms; "
        f"rust is {scipy_s / rust_one:.1f}x faster on one core, {scipy_s / rust_all:.1f}x on all; "
        f"spectra differ by at most {db(scipy_srs, rust[:, 1]):.4f} dB (primary only vs total)"
    )
    try:
        from pyyeti import srs as yeti
    except ImportError:
        print("pyyeti not installed: skipped")
        return
    for parallel in ("no", "yes"):
        run = lambda: yeti.srs(x, 1.0 / dt, frequency_hz, Q, rolloff=None, time="total", parallel=parallel)
        yeti_s, yeti_srs = best_of(run)
        print(
            f"pyyeti srs.srs (parallel={parallel!r}): {yeti_s * 1e3:.0f} ms; "
            f"rust is {yeti_s / rust_one:.1f}x faster on one core, {yeti_s / rust_all:.1f}x on all; "
            f"spectra differ by at most {db(yeti_srs, rust[:, 1]):.4f} dB"
        )


if __name__ == "__main__":
    main()
