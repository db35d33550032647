#!/usr/bin/env bash
# The performance targets of issue #15, side by side: each beco measurement and its
# reference (scipy's LAPACK dsyevd, or beco built at an earlier commit) run in turn on
# one pinned core (taskset -c ${CORE:-1}), ROUNDS times (default 3), interleaved, with
# the load (`uptime`) recorded before every measurement. Prints JSON lines and
# `# ...` comments; take medians over the rounds.
#
#   python3 -m pip install numpy scipy
#   cargo bench --no-run --bench modes --bench flight_decode --bench batch --bench srs
#   OLD=/path/to/a/worktree/of/an/earlier/commit bash benches/targets.sh > target/targets.log
#
# OLD (optional) is a worktree whose `cargo build --release --bin beco` and
# `cargo bench --no-run --bench modes --bench flight_decode --bench batch` are done:
# its benches and binary are run beside this tree's as "before". Criterion runs with
# one second of warm-up and three (modes) or five (decode) seconds of measurement.
# The 2000-joint solve is timed by criterion (ten samples) and whole-process as well
# (`beco modes --format csv`: parsing, solve, writing), whose output the residual check
# reads. `beco srs` is timed at the SRS defaults (65 frequencies) and at the older
# 1 Hz-1 kHz grid (120).
set -euo pipefail
cd "$(dirname "$0")/.."
CORE=${CORE:-1}
ROUNDS=${ROUNDS:-3}
OLD=${OLD:-}
PIN=(taskset -c "$CORE" env OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 RAYON_NUM_THREADS=1)
python3 -c "import numpy, scipy" 2>/dev/null || {
    echo "targets.sh: numpy and scipy are needed: python3 -m pip install numpy scipy" >&2
    exit 2
}
bench_bin() { # tree, bench name → newest bench executable
    ls -t "$1"/target/release/deps/"$2"-* 2>/dev/null | grep -v '\.d$' | head -n 1
}
median() { # tree, criterion id → median in seconds
    python3 -c "import json; print(json.load(open('$1/target/criterion/$2/new/estimates.json'))['median']['point_estimate']/1e9)"
}
load() { uptime | sed 's/.*load average: //'; }
report() { # side, id, seconds
    echo "{\"side\": \"$1\", \"id\": \"$2\", \"median_cpu_s\": $3, \"load\": \"$(load)\"}"
}
# A command run REPEATS times: median wall and median CPU (user + system of the child) time, s.
TIMED='
import json, os, resource, statistics, subprocess, sys, time
repeats, out, command = int(sys.argv[1]), sys.argv[2], sys.argv[3:]
wall, cpu = [], []
for _ in range(repeats):
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    with open(out, "w") as sink:
        subprocess.run(command, check=True, stdout=sink)
    wall.append(time.perf_counter() - start)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu.append(after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime)
print(json.dumps({"median_wall_s": statistics.median(wall), "median_cpu_s": statistics.median(cpu)}))
'
timed() { # side, id, repeats, stdout file, command...
    local side=$1 id=$2
    shift 2
    echo "{\"side\": \"$side\", \"id\": \"$id\", \"times\": $("${PIN[@]}" python3 -c "$TIMED" "$@"), \"load\": \"$(load)\"}"
}
sides=(new)
[ -n "$OLD" ] && sides+=(old)
tree_of() { if [ "$1" = new ]; then pwd; else echo "$OLD"; fi; }
CSV=target/srs_bench_signal.csv
[ -f "$CSV" ] || "$(bench_bin . srs)" --bench none_at_all >/dev/null 2>&1 # writes the signal
SPECS=target/bench-specs
[ -f "$SPECS/tree_2000.toml" ] || "$(bench_bin . modes)" --bench none_at_all >/dev/null 2>&1
CRITERION=(--bench --noplot --warm-up-time 1)
export BECO_BENCH_CLOCK=cpu # criterion counts the process CPU time (benches/support/cpu_clock.rs)

for round in $(seq "$ROUNDS"); do
    echo "# round $round: $(uptime)"
    for side in "${sides[@]}"; do
        tree=$(tree_of "$side")
        filter='shipped/(solve|plan_solve)/47|tree/solve/(500|1000|2000)$'
        [ "$side" = new ] && filter="$filter|lowest13/lanczos/(2000|100000)"
        echo "# modes bench ($side): $(load)"
        (cd "$tree" && "${PIN[@]}" "$(bench_bin . modes)" "${CRITERION[@]}" --measurement-time 3 "$filter" >/dev/null 2>&1)
        for id in shipped/solve/47 shipped/plan_solve/47 tree/solve/500 tree/solve/1000 tree/solve/2000 \
            lowest13/lanczos/2000 lowest13/lanczos/100000; do
            [ "$side" = old ] && [[ "$id" =~ plan_solve|lowest13|/500 ]] && continue
            report "$side" "$id" "$(median "$tree" "$id")"
        done
    done
    echo "# dsyevd: $(load)"
    "${PIN[@]}" python3 benches/peers.py eigen
    for side in "${sides[@]}"; do
        beco="$(tree_of "$side")/target/release/beco"
        timed "$side" "beco modes tree_2000.toml --format csv (whole process)" 1 \
            "target/modes_2000_$side.csv" "$beco" modes "$SPECS/tree_2000.toml" --format csv
    done
    for side in "${sides[@]}"; do
        tree=$(tree_of "$side")
        echo "# decode bench ($side): $(load)"
        (cd "$tree" && "${PIN[@]}" "$(bench_bin . flight_decode)" "${CRITERION[@]}" --measurement-time 5 'block_uncompressed|block_zstd|sample_uncompressed' >/dev/null 2>&1)
        for id in block_uncompressed block_zstd sample_uncompressed; do
            s=$(median "$tree" "flight_decode/$id")
            report "$side" "flight_decode/$id (2e5 samples)" "$s"
        done
    done
    echo "# srs bench (new: what \`beco srs\` spends, part by part): $(load)"
    "${PIN[@]}" "$(bench_bin . srs)" "${CRITERION[@]}" --measurement-time 3 \
        'srs/1e6_samples_default_grid_one_core|csv/' >/dev/null 2>&1
    for id in srs/1e6_samples_default_grid_one_core csv/load_1e6_rows csv/parse_cells_alone_1e6_rows; do
        report new "$id" "$(median . "$id")"
    done
    for side in "${sides[@]}"; do
        beco="$(tree_of "$side")/target/release/beco"
        # The command as a user types it: the SRS defaults every command shares
        # (`shock::SrsSettings::DEFAULT`: 5-200 Hz at 1/12 octave, 65 frequencies).
        timed "$side" "beco srs target/srs_bench_signal.csv (1e6 samples, default grid, whole process)" 7 \
            /dev/null "$beco" srs "$CSV"
    done
    for side in "${sides[@]}"; do
        beco="$(tree_of "$side")/target/release/beco"
        # 1 Hz to a tenth of the 10 kHz rate at 1/12 octave (the SRS default before
        # `--fmin/--fmax` were one setting for every command): 120 frequencies, 121
        # where --fmax is itself one of them.
        timed "$side" "beco srs target/srs_bench_signal.csv (1e6 samples, whole process)" 7 \
            /dev/null "$beco" srs "$CSV" --fmin 1 --fmax 1000
    done
    for side in "${sides[@]}"; do
        tree=$(tree_of "$side")
        echo "# batch bench ($side, 100 records, CPU per record): $(load)"
        (cd "$tree" && BECO_BATCH_RECORDS=100 "${PIN[@]}" "$(bench_bin . batch)" 2>&1 | grep -- '--jobs 1' | sed "s/^/# $side /")
    done
done
for side in "${sides[@]}"; do
    "${PIN[@]}" python3 benches/peers.py residual "$SPECS/tree_2000.toml" "target/modes_2000_$side.csv"
done
beco=target/release/beco
for n in 500 1000; do
    "$beco" modes "$SPECS/tree_$n.toml" --format csv > "target/modes_${n}_new.csv"
    python3 benches/peers.py residual "$SPECS/tree_$n.toml" "target/modes_${n}_new.csv"
done
"$beco" modes "$SPECS/tree_2000.toml" --count 13 --method lanczos --format csv > target/modes_2000_lanczos.csv
python3 benches/peers.py match target/modes_2000_new.csv target/modes_2000_lanczos.csv
