#!/bin/bash
# One task of a `beco batch` job array: the task's shard of the records under ARCHIVE,
# into OUT/shards/task-ID. Submit it as an array, then the merge job after it:
#
#   jid=$(sbatch --parsable --array=0-15 contrib/slurm/batch.sbatch ARCHIVE OUT --spec SPEC [batch flags...])
#   sbatch --dependency=afterok:$jid contrib/slurm/merge.sbatch OUT
#
# beco takes the shard from the array's environment (SLURM_ARRAY_TASK_ID against
# _MIN/_STEP/_COUNT), so any one-range array works: 0-15, 1-16, 0-30:2. Every task must
# see the same ARCHIVE, specs and flags (a shared file system), or the merge refuses.
# A re-submitted array skips the records each shard already has.
#
# A task whose batch ran but lost some records (beco's exit code 4) ends successfully,
# so that the merge still runs; the merge job then exits 4 and its summary lists them.
# beco is taken from $BECO, else from PATH.
#SBATCH --job-name=beco-batch
#SBATCH --cpus-per-task=2
#SBATCH --output=beco-batch-%A_%a.out
set -euo pipefail

if [ $# -lt 2 ] || [ -z "${SLURM_ARRAY_TASK_ID:-}" ]; then
  echo "usage: sbatch --array=0-N batch.sbatch ARCHIVE OUT [beco batch flags...]" >&2
  exit 2
fi
archive=$1
out=$2
shift 2
status=0
"${BECO:-beco}" batch "$archive" --out "$out/shards/task-$SLURM_ARRAY_TASK_ID" \
  --jobs "${SLURM_CPUS_PER_TASK:-1}" "$@" || status=$?
if [ "$status" -eq 4 ]; then
  echo "beco-batch: some records failed in this shard; the merge job lists them" >&2
  exit 0
fi
exit "$status"
