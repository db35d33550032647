#!/usr/bin/env python3
"""Peers of the Rust benches, on the same inputs, for the README's speed table.

    python3 -m pip install numpy scipy pyyeti     # once
    cargo bench --bench modes --no-run            # or any run: writes target/bench-specs/
    taskset -c 1 env OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 python3 benches/peers.py eigen

`eigen`: LAPACK dsyevd (scipy.linalg.eigh, driver="evd") on the mass-scaled stiffness
D^-1/2 K D^-1/2 of the shipped Ranger/Surveyor models and of the bench's random trees
(target/bench-specs/tree_N.toml, written by `cargo bench --bench modes`), with the
residual max_j ||A u_j - l_j u_j|| / ||A||_2. The time is the eigh call alone (the
matrix is built outside the clock), median of several runs. Prints one JSON object per
line. The SRS peer is benches/srs_scipy.py; `benches/side_by_side.sh` runs them in
turn with the Rust benches, pinned, and records the load.
"""

import json
import pathlib
import sys
import time

try:
    import numpy as np
    import scipy.linalg
except ImportError as error:  # pragma: no cover - the message is the point
    sys.exit(
        f"benches/peers.py needs numpy and scipy ({error}); install them with\n"
        "    python3 -m pip install numpy scipy pyyeti"
    )

try:
    import tomllib
except ImportError:  # Python < 3.11
    sys.exit("benches/peers.py needs Python 3.11 or later (tomllib)")

ROOT = pathlib.Path(__file__).resolve().parent.parent
G_IN_S2 = 386.0


def standard_matrix(spec_path):
    """D^-1/2 K D^-1/2 of a joints-and-springs spec (weight inertias / g), massless
    joints condensed statically."""
    spec = tomllib.loads(spec_path.read_text())
    g = spec.get("units", {}).get("g", G_IN_S2)
    ids = [j["id"] for j in spec["joints"]]
    index = {i: n for n, i in enumerate(ids)}
    n = len(ids)
    k = np.zeros((n, n))
    for s in spec["springs"]:
        a, b = (index[x] for x in s["between"])
        k[a, a] += s["k"]
        k[b, b] += s["k"]
        k[a, b] -= s["k"]
        k[b, a] -= s["k"]
    m = np.array([j["inertia"] / g for j in spec["joints"]])
    massive = m > 0
    if not massive.all():
        k00 = k[np.ix_(~massive, ~massive)]
        k0m = k[np.ix_(~massive, massive)]
        k = k[np.ix_(massive, massive)] - k0m.T @ np.linalg.solve(k00, k0m)
        m = m[massive]
    s = 1.0 / np.sqrt(m)
    return k * s[:, None] * s[None, :]


def median_time(function, repeats):
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return float(np.median(times))


def eigen():
    specs = [ROOT / "specs" / "ranger_final.toml", ROOT / "specs" / "surveyor_final.toml"]
    trees = sorted((ROOT / "target" / "bench-specs").glob("tree_*.toml"),
                   key=lambda p: int(p.stem.split("_")[1]))
    if not trees:
        sys.exit("no target/bench-specs/tree_*.toml: run `cargo bench --bench modes` first")
    for path in specs + trees:
        a = standard_matrix(path)
        n = a.shape[0]
        repeats = 200 if n < 100 else (10 if n <= 1000 else 5)
        eigh = lambda: scipy.linalg.eigh(a, driver="evd", check_finite=False)
        seconds = median_time(eigh, repeats)
        values, vectors = eigh()
        residual = np.linalg.norm(a @ vectors - vectors * values, axis=0).max() / np.linalg.norm(a, 2)
        print(json.dumps({"peer": "scipy.linalg.eigh(driver=evd)", "input": path.name,
                          "n": n, "median_s": seconds, "residual": float(residual)}))
        sys.stdout.flush()


if __name__ == "__main__":
    what = sys.argv[1] if len(sys.argv) > 1 else "eigen"
    if what != "eigen":
        sys.exit(f"unknown peer set {what!r}: eigen (the SRS peer is benches/srs_scipy.py)")
    eigen()
