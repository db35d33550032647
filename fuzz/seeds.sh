#!/usr/bin/env bash
# Builds the seed corpora of the fuzz targets under fuzz/corpus/TARGET/ (not committed)
# from the shipped records and specs, records made by `beco synth` (both MCAP schemas,
# with and without summary... as synth writes them, CSV, WAV), the MCAP conformance
# fixtures in $BECO_SHARED_DIR/mcap_conformance (read from there, never copied into the
# repository), a deconvolved torque (a force file) and small manifests.
# Usage: fuzz/seeds.sh [path/to/beco]   (default: target/release/beco, built if missing)
set -euo pipefail
cd "$(dirname "$0")/.."
beco="${1:-target/release/beco}"
[ -x "$beco" ] || cargo build --release --bin beco
shared="${BECO_SHARED_DIR:-$(cd .. && pwd)/shared}"
corpus=fuzz/corpus
rm -rf "$corpus"
mkdir -p "$corpus"/{spec,mcap,mcap_structured,wav,csv,force,manifest}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

cp specs/*.toml "$corpus/spec/"
cp components/*.toml "$corpus/spec/" 2>/dev/null || true
cp flight_data/*.mcap "$corpus/mcap/"
if [ -d "$shared/mcap_conformance" ]; then
  find "$shared/mcap_conformance" -name '*.mcap' | while read -r f; do
    cp "$f" "$corpus/mcap/conformance-$(echo "${f#"$shared"/mcap_conformance/}" | tr '/' '_')"
  done
else
  echo "note: $shared/mcap_conformance is missing; the mcap corpus has the shipped records only" >&2
fi
spec=specs/ranger_final.toml
short=(--duration 0.05 --onset 0.01 --rate 2000)
"$beco" synth "$spec" "${short[@]}" --schema sample --out "$tmp/sample.mcap" >/dev/null 2>&1
"$beco" synth "$spec" "${short[@]}" --schema block --out "$tmp/block.mcap" >/dev/null 2>&1
"$beco" synth "$spec" "${short[@]}" --out "$tmp/short.csv" >/dev/null 2>&1
"$beco" synth "$spec" "${short[@]}" --out "$tmp/short.wav" >/dev/null 2>&1
cp "$tmp/sample.mcap" "$tmp/block.mcap" "$corpus/mcap/"
cp "$tmp/short.csv" "$corpus/csv/"
cp "$tmp/short.wav" "$corpus/wav/"
"$beco" deconvolve "$tmp/short.csv" --spec "$spec" --out "$tmp/torque.csv" >/dev/null 2>&1 || true
[ -f "$tmp/torque.csv" ] && cp "$tmp/torque.csv" "$corpus/force/deconvolved.csv"
printf 'time_s,torque_41_in_lb\n0,0\n0.001,100\n0.002,50\n0.003,0\n' > "$corpus/force/simple.csv"
printf 'path,map,channels,full_scale_g,start_time_s\nr.mcap,ch11=/tlm/a11;ch12=/tlm/a12,,0.25,0\n"b, c.wav",,ch12;ch11,10,1.5\n# a comment\n' \
  > "$corpus/manifest/manifest.csv"
printf 'path\nflight_data/ranger_vi.mcap\n' > "$corpus/manifest/plain.csv"
# Structured MCAP: a few byte strings that choose each layout and schema.
for seed in 0 1 2 4 5 6; do
  printf "\\x$(printf %02x "$seed")\\x03\\x02\\x00\\x01\\x02\\x10\\x00\\x00\\x00\\x00\\x00\\x00\\x00\\x01\\x00\\x04\\x01\\x000.01" \
    > "$corpus/mcap_structured/layout-$seed"
done
for target in "$corpus"/*; do
  echo "$(basename "$target"): $(ls "$target" | wc -l) seed(s)"
done
