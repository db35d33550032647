#!/usr/bin/env bash
# The Slurm array end to end on this machine: starts a one-node Slurm cluster (munge,
# slurmctld and slurmd as root, every file of theirs in a temporary folder, nothing
# under /etc changed), submits contrib/slurm/batch.sbatch as a 4-task array over the
# shipped records and contrib/slurm/merge.sbatch after it, and checks that the merged
# summary (summary.csv, summary.json) and record folders are byte for byte those of one
# `beco batch` over the same records. The daemons are stopped on every exit.
#
# Exit codes: 0 passed; 1 failed; 77 skipped, with the reason on the last line
# (not root, Slurm cannot be installed, the daemons do not come up here).
# Environment: BECO (the beco binary; default target/release/beco, built if missing),
# BECO_SLURM_PORT (slurmctld's port, slurmd takes the next; default 16817),
# BECO_SLURM_KEEP=1 keeps the temporary folder.
set -euo pipefail
cd "$(dirname "$0")/../.."
repo=$PWD

SKIP=77
skip() {
  echo "test_one_node: SKIPPED: $*"
  exit "$SKIP"
}
fail() {
  echo "test_one_node: FAILED: $*"
  exit 1
}

[ "$(id -u)" -eq 0 ] || skip "needs root to run the Slurm daemons"

packages="slurmctld slurmd slurm-client munge"
if ! command -v slurmctld >/dev/null || ! command -v slurmd >/dev/null \
  || ! command -v sbatch >/dev/null || ! command -v munged >/dev/null; then
  command -v apt-get >/dev/null || skip "Slurm is not installed and there is no apt-get to install it"
  echo "test_one_node: installing $packages"
  install() { DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $packages; }
  if ! install >/tmp/beco-slurm-apt.log 2>&1; then
    if ! { apt-get update -qq && install; } >>/tmp/beco-slurm-apt.log 2>&1; then
      tail -5 /tmp/beco-slurm-apt.log
      skip "apt-get cannot install $packages (log: /tmp/beco-slurm-apt.log)"
    fi
  fi
fi

BECO=${BECO:-$repo/target/release/beco}
if [ ! -x "$BECO" ]; then
  cargo build --release --quiet --bin beco
fi
export BECO

work=$(mktemp -d /tmp/beco-slurm.XXXXXX)
chmod 755 "$work"
pids=()
cleanup() {
  local status=$?
  for pid in "${pids[@]}"; do
    kill "$pid" 2>/dev/null || true
  done
  for pid in "${pids[@]}"; do
    wait "$pid" 2>/dev/null || true
  done
  if [ "${BECO_SLURM_KEEP:-0}" = 1 ]; then
    echo "test_one_node: kept $work"
  else
    rm -rf "$work"
  fi
  exit "$status"
}
trap cleanup EXIT
trap 'exit 1' INT TERM

logs() {
  for f in "$work"/*.log "$work"/jobs/*; do
    [ -f "$f" ] || continue
    echo "----- $f"
    tail -20 "$f"
  done
}

# munge: a fresh key and a private socket.
mkdir -p "$work/munge" "$work/state" "$work/spool" "$work/jobs"
chmod 700 "$work/munge"
dd if=/dev/urandom of="$work/munge/munge.key" bs=1024 count=1 status=none
chmod 400 "$work/munge/munge.key"
socket=$work/munge/munge.socket
munged --foreground --force --socket="$socket" --key-file="$work/munge/munge.key" \
  --log-file="$work/munged.log" --pid-file="$work/munge/munged.pid" \
  --seed-file="$work/munge/munged.seed" >"$work/munged.out.log" 2>&1 &
pids+=($!)
for _ in $(seq 50); do
  [ -S "$socket" ] && break
  sleep 0.1
done
[ -S "$socket" ] || { logs; skip "munged did not start"; }

host=$(hostname -s)
port=${BECO_SLURM_PORT:-16817}
export SLURM_CONF=$work/slurm.conf
cat >"$SLURM_CONF" <<EOF
# One-node cluster for contrib/slurm/test_one_node.sh: no cgroups, no accounting.
ClusterName=beco-test
SlurmctldHost=$host(127.0.0.1)
SlurmctldPort=$port
SlurmdPort=$((port + 1))
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$socket
SlurmUser=root
SlurmdUser=root
StateSaveLocation=$work/state
SlurmdSpoolDir=$work/spool
SlurmctldPidFile=$work/slurmctld.pid
SlurmdPidFile=$work/slurmd.pid
SlurmctldLogFile=$work/slurmctld.log
SlurmdLogFile=$work/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
SchedulerType=sched/builtin
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
ReturnToService=2
MpiDefault=none
MailProg=/bin/true
NodeName=$host NodeAddr=127.0.0.1 CPUs=$(nproc) State=UNKNOWN
PartitionName=beco Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF

slurmctld -D -i -f "$SLURM_CONF" >"$work/slurmctld.out.log" 2>&1 &
pids+=($!)
slurmd -D -f "$SLURM_CONF" -N "$host" >"$work/slurmd.out.log" 2>&1 &
pids+=($!)
state=
for _ in $(seq 120); do
  state=$(sinfo -h -n "$host" -o %t 2>/dev/null || true)
  case $state in idle | mix | alloc) break ;; esac
  sleep 0.5
done
case $state in
  idle | mix | alloc) echo "test_one_node: one-node Slurm up ($(sinfo -V), node $host: $state)" ;;
  *) logs; skip "the Slurm node did not come up (state '${state:-none}')" ;;
esac

flags=(--spec specs/ranger_final.toml --target specs/surveyor_final.toml)
echo "test_one_node: single-machine batch"
"$BECO" batch flight_data "${flags[@]}" --out "$work/single" --jobs 2 2>"$work/single.log" \
  || fail "the single-machine batch failed: $(tail -3 "$work/single.log")"

out=$work/array
array=$(sbatch --parsable --array=0-3 --cpus-per-task=1 --output="$work/jobs/%x-%A_%a.out" \
  contrib/slurm/batch.sbatch flight_data "$out" "${flags[@]}") \
  || { logs; fail "sbatch of the array was refused"; }
echo "test_one_node: array job $array (4 tasks) submitted; merge after it"
# sbatch --wait exits 0 even for a merge job cancelled by a failed dependency, so the
# jobs' states are read back as well.
timeout 300 sbatch --wait --parsable --dependency="afterok:$array" \
  --output="$work/jobs/%x-%j.out" contrib/slurm/merge.sbatch "$out" >"$work/merge.id" \
  || { logs; fail "the merge job did not complete in 300 s"; }
merge=$(cat "$work/merge.id")
states=$(for id in "$array" "$merge"; do scontrol show job -o "$id"; done \
  | grep -oE '^JobId=[0-9]+ (ArrayJobId=[0-9]+ ArrayTaskId=[0-9]+ )?|JobState=[A-Z_]+' \
  | paste -d ' ' - - || true)
echo "$states"
if [ "$(grep -c 'JobState=COMPLETED' <<<"$states")" -ne 5 ]; then
  logs
  fail "the 4 array tasks and the merge job did not all complete"
fi
shards=$(ls "$out/shards" | tr '\n' ' ')
[ "$(ls "$out/shards" | wc -l)" -eq 4 ] || fail "expected 4 shard folders, found: $shards"
for task in 0 1 2 3; do
  grep -q "shard $((task + 1))/4 from the Slurm array task $task of 0-3" \
    "$work/jobs/beco-batch-${array}_$task.out" \
    || { logs; fail "task $task did not take shard $((task + 1))/4 from the array"; }
done
for file in summary.csv summary.json; do
  cmp "$work/single/$file" "$out/$file" || fail "merged $file differs from the single-machine one"
done
diff -r "$work/single/records" "$out/records" >/dev/null \
  || fail "merged record folders differ from the single-machine ones"
records=$(($(wc -l <"$out/summary.csv") - 1))
echo "test_one_node: passed: 4 tasks ($shards) merged to the single-machine summary, byte for byte ($records records)"
