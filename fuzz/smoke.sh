#!/usr/bin/env bash
# A bounded run of every cargo-fuzz target on its seed corpus (fuzz/seeds.sh), as CI
# runs it: SECONDS each (default 20, or $FUZZ_SECONDS), an input that takes over 20 s
# or a run past 4 GiB counts as a crash, and each run is killed if it is still going
# 120 s after its time. A crash, leak, timeout or out-of-memory fails the script (exit
# 1) with the target, libFuzzer's report and the input saved under fuzz/artifacts/TARGET/.
# Prints, per target, libFuzzer's execution count and peak RSS.
# Usage: fuzz/smoke.sh [SECONDS] [path/to/beco]
# Only a stable toolchain is needed: RUSTC_BOOTSTRAP=1 lets it take the sanitizer
# flags cargo-fuzz passes (the fuzz crate is its own workspace; nothing else sees it).
set -euo pipefail
cd "$(dirname "$0")/.."
seconds="${1:-${FUZZ_SECONDS:-20}}"
export RUSTC_BOOTSTRAP=1
command -v cargo-fuzz >/dev/null 2>&1 || cargo install --locked cargo-fuzz
bash fuzz/seeds.sh "${2:-target/release/beco}"
cargo fuzz build -O
log=$(mktemp)
trap 'rm -f "$log"' EXIT
for target in $(cargo fuzz list); do
  status=0
  timeout --kill-after=10 $((seconds + 120)) cargo fuzz run -O "$target" "fuzz/corpus/$target" -- \
    -max_total_time="$seconds" -rss_limit_mb=4096 -timeout=20 -print_final_stats=1 \
    >"$log" 2>&1 || status=$?
  grep -E '^(stat::number_of_executed_units|stat::peak_rss_mb|Done)' "$log" | sed "s/^/$target: /" || true
  if [ "$status" != 0 ]; then
    [ "$status" = 124 ] && echo "$target: killed, still running $((seconds + 120)) s after it began"
    echo "$target: FAILED (exit $status); libFuzzer's report:"
    grep -E -A1 'panicked at|ERROR: libFuzzer|SUMMARY' "$log" || true
    echo "--- the end of its log:"
    tail -n 40 "$log"
    input=$(sed -n 's/.*Test unit written to //p' "$log" | tail -n 1)
    echo "$target: FAILED on the input ${input:-(none saved)}; replay it with"
    echo "  RUSTC_BOOTSTRAP=1 cargo fuzz run -O $target ${input:-fuzz/artifacts/$target/FILE}"
    exit 1
  fi
done
