"""Shared helpers: the repository's shipped specs and records, and a spec's K and M
assembled here from the TOML file itself (independently of beco)."""

import pathlib
import subprocess
import tomllib

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
# The release binary that `cargo build --release` makes; tests that run it skip without it.
BECO = ROOT / "target" / "release" / "beco"


def cli(*args):
    """Run the beco binary in the repository root; its stdout, the test failed on a non-zero exit."""
    if not BECO.exists():
        pytest.skip(f"{BECO} is not built (cargo build --release)")
    run = subprocess.run([str(BECO), *map(str, args)], cwd=ROOT, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    return run.stdout


def assemble(spec_path, stiffness_scale=None):
    """(ids, K, M) of a spec without components: K in in·lb/rad, M = inertia/g; each
    spring `(a, b)` of `stiffness_scale` scaled by its factor."""
    spec = tomllib.loads(pathlib.Path(spec_path).read_text())
    g = spec.get("units", {}).get("g", 386.0)
    ids = [j["id"] for j in spec["joints"]]
    index = {j: i for i, j in enumerate(ids)}
    n = len(ids)
    K = np.zeros((n, n))
    for s in spec["springs"]:
        a, b = (index[j] for j in s["between"])
        k = s["k"] * (stiffness_scale or {}).get(tuple(s["between"]), 1.0)
        K[a, a] += k
        K[b, b] += k
        K[a, b] -= k
        K[b, a] -= k
    M = np.array([j["inertia"] / g for j in spec["joints"]])
    return np.array(ids), K, M
