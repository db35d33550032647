#!/bin/bash
# Merges the shards that batch.sbatch wrote under OUT/shards into OUT (summary.csv,
# summary.json, records/): byte for byte what one `beco batch` over the whole archive
# writes. Submit it after the array:
#
#   sbatch --dependency=afterok:$jid contrib/slurm/merge.sbatch OUT
#
# It is cancelled when a task of the array fails (--kill-on-invalid-dep), and refuses
# to merge when a shard is missing, given twice or of another batch (delete stale
# OUT/shards/task-* of an earlier array of another size). Exit code 4: the merge is
# complete but some records failed (listed in the summary).
#SBATCH --job-name=beco-merge
#SBATCH --kill-on-invalid-dep=yes
#SBATCH --output=beco-merge-%j.out
set -euo pipefail

if [ $# -ne 1 ]; then
  echo "usage: sbatch --dependency=afterok:JOBID merge.sbatch OUT" >&2
  exit 2
fi
out=$1
shopt -s nullglob
shards=("$out"/shards/task-*)
if [ ${#shards[@]} -eq 0 ]; then
  echo "beco-merge: no shards under $out/shards" >&2
  exit 3
fi
exec "${BECO:-beco}" batch --merge "${shards[@]}" --out "$out"
