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
line. `residual SPEC CSV` checks `beco modes SPEC --format csv` the same way (and its
orthogonality); `match DENSE LANCZOS` compares two such files' ω². The SRS peer is
benches/srs_scipy.py; `benches/side_by_side.sh` runs them in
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
    """Median wall time and median CPU time of this process (time.process_time: what
    the call computed, without the time other work held the core), s."""
    wall, cpu = [], []
    for _ in range(repeats):
        start, start_cpu = time.perf_counter(), time.process_time()
        function()
        wall.append(time.perf_counter() - start)
        cpu.append(time.process_time() - start_cpu)
    return float(np.median(wall)), float(np.median(cpu))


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
        seconds, cpu_seconds = median_time(eigh, repeats)
        values, vectors = eigh()
        residual = np.linalg.norm(a @ vectors - vectors * values, axis=0).max() / np.linalg.norm(a, 2)
        print(json.dumps({"peer": "scipy.linalg.eigh(driver=evd)", "input": path.name,
                          "n": n, "median_s": seconds, "median_cpu_s": cpu_seconds, "residual": float(residual)}))
        sys.stdout.flush()


def read_modes_csv(path):
    """ω² (rad²/s²) and the shapes (joints × modes) of `beco modes --format csv`."""
    import csv

    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    phi_columns = [c for c in rows[0] if c.startswith("phi_")]
    omega2 = np.array([(2 * np.pi * float(r["frequency_hz"])) ** 2 for r in rows])
    shapes = np.array([[float(r[c]) for c in phi_columns] for r in rows]).T
    return omega2, shapes


def residual(spec_path, modes_csv):
    """beco's dense modes checked in scipy: max_j ||A u_j - w_j^2 u_j|| / ||A||_2 and
    max |U^T U - I| with u = sqrt(m) phi on the joints with inertia."""
    spec = tomllib.loads(pathlib.Path(spec_path).read_text())
    g = spec.get("units", {}).get("g", G_IN_S2)
    m = np.array([j["inertia"] / g for j in spec["joints"]])
    a = standard_matrix(pathlib.Path(spec_path))
    omega2, shapes = read_modes_csv(modes_csv)
    u = shapes[m > 0] * np.sqrt(m[m > 0])[:, None]
    res = np.linalg.norm(a @ u - u * omega2, axis=0).max() / np.linalg.norm(a, 2)
    ortho = np.abs(u.T @ u - np.eye(u.shape[1])).max()
    print(json.dumps({"check": "beco modes residual", "input": pathlib.Path(spec_path).name,
                      "modes": len(omega2), "residual": float(res),
                      "orthogonality": float(ortho)}))


def match(dense_csv, lanczos_csv):
    """Largest relative difference in w^2 of the elastic modes both files list."""
    dense, _ = read_modes_csv(dense_csv)
    sparse, _ = read_modes_csv(lanczos_csv)
    k = min(len(dense), len(sparse))
    elastic = dense[:k] > 0
    diff = np.abs(dense[:k] - sparse[:k])[elastic] / dense[:k][elastic]
    print(json.dumps({"check": "lanczos against dense, omega2", "modes": int(elastic.sum()),
                      "max_relative_difference": float(diff.max())}))


if __name__ == "__main__":
    what = sys.argv[1] if len(sys.argv) > 1 else "eigen"
    if what == "eigen":
        eigen()
    elif what == "residual" and len(sys.argv) == 4:
        residual(sys.argv[2], sys.argv[3])
    elif what == "match" and len(sys.argv) == 4:
        match(sys.argv[2], sys.argv[3])
    else:
        sys.exit("usage: peers.py eigen | residual SPEC MODES_CSV | match DENSE_CSV LANCZOS_CSV "
                 "(the SRS peer is benches/srs_scipy.py)")
