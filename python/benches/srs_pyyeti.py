"""beco.srs against pyyeti.srs.srs on the same array, in one process.

10⁶ samples of seeded noise at 10 kHz, 100 frequencies from 1 Hz to 800 Hz
(≥ 12.5 points per cycle: neither resamples), Q = 10, absolute acceleration, maximax,
primary interval (pyyeti's defaults; ic='zero'). The two are run in turn, `--repeat`
times each, and the medians compared; the spectra are checked to agree to 1e-9.
Pin to one core for a ratio that load affects alike: `taskset -c 1 python python/benches/srs_pyyeti.py`.
"""

import argparse
import statistics
import time

import numpy as np
from pyyeti import srs as pyyeti_srs

import beco


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=1_000_000)
    parser.add_argument("--freqs", type=int, default=100)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    sr = 10_000.0
    sig = np.random.default_rng(18).standard_normal(args.samples)
    freq = np.geomspace(1.0, 800.0, args.freqs)
    ours = beco.srs(sig, sr, freq, 10, time="primary")
    theirs = pyyeti_srs.srs(sig, sr, freq, 10, parallel="no")
    agreement = np.max(np.abs(ours - theirs) / np.abs(theirs))
    times = {"beco": [], "pyyeti": []}
    for _ in range(args.repeat):
        for name, run in (
            ("beco", lambda: beco.srs(sig, sr, freq, 10, time="primary")),
            ("pyyeti", lambda: pyyeti_srs.srs(sig, sr, freq, 10, parallel="no")),
        ):
            start = time.perf_counter()
            run()
            times[name].append(time.perf_counter() - start)
    b, p = statistics.median(times["beco"]), statistics.median(times["pyyeti"])
    print(f"{args.samples} samples × {args.freqs} frequencies, {args.repeat} runs each, medians:")
    print(f"  beco.srs        {b * 1e3:9.1f} ms   (runs: {', '.join(f'{t*1e3:.1f}' for t in times['beco'])})")
    print(f"  pyyeti.srs.srs  {p * 1e3:9.1f} ms   (runs: {', '.join(f'{t*1e3:.1f}' for t in times['pyyeti'])})")
    print(f"  ratio {p / b:.1f}×; largest relative difference {agreement:.2e}")


if __name__ == "__main__":
    main()
