#!/usr/bin/env bash
# The README's speed table, side by side: each beco bench and its peer run in turn on
# one pinned core (taskset -c ${CORE:-1}), ROUNDS times (default 3), the load
# (`uptime`) recorded beside every measurement. Criterion's medians are read from
# target/criterion/*/new/estimates.json; the peers print JSON lines.
#
#   python3 -m pip install numpy scipy pyyeti
#   bash benches/side_by_side.sh > target/side_by_side.log
#
# Needs numpy and scipy (the peers say so and stop when they are missing).
set -euo pipefail
cd "$(dirname "$0")/.."
CORE=${CORE:-1}
ROUNDS=${ROUNDS:-3}
PIN=(taskset -c "$CORE" env OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 RAYON_NUM_THREADS=1)
python3 -c "import numpy, scipy" 2>/dev/null || {
    echo "side_by_side.sh: numpy and scipy are needed: python3 -m pip install numpy scipy pyyeti" >&2
    exit 2
}
cargo bench --no-run --bench modes --bench srs --bench flight_decode >/dev/null 2>&1

median() { # criterion group/function/parameter → median in seconds
    python3 -c "import json,sys; print(json.load(open('target/criterion/$1/new/estimates.json'))['median']['point_estimate']/1e9)"
}

for round in $(seq "$ROUNDS"); do
    echo "# round $round: $(uptime)"
    "${PIN[@]}" cargo bench --bench modes -- --noplot 'shipped/(solve|plan_solve)|tree/solve/(500|1000|2000)|lowest13' >/dev/null 2>&1
    for id in shipped/solve/47 shipped/plan_solve/47 shipped/solve/66 shipped/plan_solve/66 \
        tree/solve/500 tree/solve/1000 tree/solve/2000 \
        lowest13/lanczos/1000 lowest13/lanczos/2000 lowest13/lanczos/100000; do
        echo "{\"beco\": \"$id\", \"median_s\": $(median "$id"), \"uptime\": \"$(uptime)\"}"
    done
    echo "# peers: $(uptime)"
    "${PIN[@]}" python3 benches/peers.py eigen
    "${PIN[@]}" cargo bench --bench srs -- --noplot >/dev/null 2>&1
    echo "# srs peers: $(uptime)"
    "${PIN[@]}" python3 benches/srs_scipy.py | tail -n 6
done
