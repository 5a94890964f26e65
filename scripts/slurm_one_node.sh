#!/usr/bin/env bash
# Start a one-node Slurm cluster on this (Debian) machine, run a study through it, merge the
# shards and compare with a local run of the same study: the two results.csv must be equal
# byte for byte.
#
#   scripts/slurm_one_node.sh [STUDY.toml] [SHARDS]
#
# Environment: RCMS (rotorcms binary, default target/release/rotorcms, built if missing),
# OUT (work folder, default target/slurm_one_node), CACHE (superelement cache, default
# reductions/cache), KEEP=1 leaves the daemons running. Needs root (apt-get, daemons).
# Only the daemons this script starts are stopped at the end (by their pid files).
set -euo pipefail
cd "$(dirname "$0")/.."
STUDY=${1:-studies/slurm_example.toml}
SHARDS=${2:-4}
RCMS=${RCMS:-target/release/rotorcms}
OUT=${OUT:-target/slurm_one_node}
CACHE=${CACHE:-reductions/cache}
log() { printf '[slurm_one_node %(%H:%M:%S)T] %s\n' -1 "$*"; }

# 1. Packages (Debian's own slurm-wlm and munge).
if ! command -v slurmctld >/dev/null || ! command -v munged >/dev/null; then
  log "installing slurm-wlm and munge"
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq
  apt-get install -y -qq slurm-wlm munge >/dev/null
fi
if [ ! -x "$RCMS" ]; then
  log "building $RCMS"
  cargo build --release
fi

# 2. munge: a key, then the daemon (as the munge user, as the package intends).
STARTED=()
if [ ! -s /etc/munge/munge.key ]; then
  log "creating /etc/munge/munge.key"
  if command -v mungekey >/dev/null; then mungekey --create --force; else dd if=/dev/urandom bs=1 count=1024 of=/etc/munge/munge.key 2>/dev/null; fi
fi
chown munge:munge /etc/munge/munge.key && chmod 400 /etc/munge/munge.key
mkdir -p /run/munge /var/log/munge /var/lib/munge && chown munge:munge /run/munge /var/log/munge /var/lib/munge
if ! munge -n >/dev/null 2>&1; then
  log "starting munged"
  runuser -u munge -- /usr/sbin/munged
  STARTED+=(/run/munge/munged.pid)
  sleep 1
fi
munge -n | unmunge >/dev/null

# 3. slurm.conf for this host: one node with all its CPUs, one partition, no accounting,
#    no cgroups (works in containers).
HOST=$(hostname -s)
CPUS=$(nproc)
MEM=$(awk '/MemTotal/ {printf "%d", $2/1024*0.9}' /proc/meminfo)
mkdir -p /etc/slurm /var/spool/slurmctld /var/spool/slurmd /var/log/slurm
CONF=/etc/slurm/slurm.conf
NEW=$(mktemp)
cat > "$NEW" <<CONF_EOF
# Written by rotorcms scripts/slurm_one_node.sh: a one-node cluster on $HOST.
ClusterName=rotorcms-local
SlurmctldHost=$HOST
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
StateSaveLocation=/var/spool/slurmctld
SlurmdSpoolDir=/var/spool/slurmd
SlurmctldPidFile=/run/slurmctld.pid
SlurmdPidFile=/run/slurmd.pid
SlurmctldLogFile=/var/log/slurm/slurmctld.log
SlurmdLogFile=/var/log/slurm/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
MinJobAge=3600
MpiDefault=none
NodeName=$HOST CPUs=$CPUS RealMemory=$MEM State=UNKNOWN
PartitionName=local Nodes=$HOST Default=YES MaxTime=INFINITE State=UP
CONF_EOF
if ! cmp -s "$NEW" "$CONF"; then
  [ -f "$CONF" ] && cp "$CONF" "$CONF.before_rotorcms"
  mv "$NEW" "$CONF"
else
  rm -f "$NEW"
fi
if ! scontrol ping 2>/dev/null | grep -q UP; then
  log "starting slurmctld"
  slurmctld
  STARTED+=(/run/slurmctld.pid)
fi
if ! pgrep -F /run/slurmd.pid >/dev/null 2>&1; then
  log "starting slurmd"
  slurmd
  STARTED+=(/run/slurmd.pid)
fi
stop() {
  if [ "${KEEP:-0}" != 1 ]; then
    for ((i=${#STARTED[@]}-1; i>=0; i--)); do
      p=${STARTED[$i]}
      [ -s "$p" ] && kill "$(cat "$p")" 2>/dev/null || true
    done
  fi
}
trap stop EXIT
for _ in $(seq 60); do
  state=$(sinfo -h -n "$HOST" -o %T 2>/dev/null || true)
  case "$state" in idle*|mix*|alloc*) break ;; esac
  sleep 1
done
log "node $HOST: ${state:-unknown} ($CPUS CPUs)"
sinfo

# 4. The study through Slurm: scripts, submit, wait for the merge job.
rm -rf "$OUT"
mkdir -p "$OUT"
"$RCMS" study "$STUDY" --slurm --shards "$SHARDS" --out "$OUT/cluster" --cache "$CACHE"
t0=$(date +%s)
bash "$OUT/cluster/slurm/submit.sh"
MERGE=$(cat "$OUT/cluster/slurm/merge_job_id")
while squeue -h -j "$MERGE" 2>/dev/null | grep -q .; do sleep 2; done
t1=$(date +%s)
state=$(scontrol show job "$MERGE" 2>/dev/null | grep -o 'JobState=[A-Z]*' || true)
log "Slurm path done in $((t1 - t0)) s ($state)"
if [ ! -f "$OUT/cluster/results.csv" ]; then
  log "no merged results; logs:"
  tail -n 20 "$OUT"/cluster/slurm/logs/* || true
  exit 1
fi

# 5. The same study locally, and the comparison.
"$RCMS" study "$STUDY" --out "$OUT/local" --cache "$CACHE" > "$OUT/local.log"
t2=$(date +%s)
log "local run done in $((t2 - t1)) s"
if cmp "$OUT/local/results.csv" "$OUT/cluster/results.csv"; then
  log "merged results.csv == local results.csv (byte for byte, $(($(wc -l < "$OUT/local/results.csv") - 1)) variants)"
else
  diff "$OUT/local/results.csv" "$OUT/cluster/results.csv" | head -20
  log "MISMATCH between the merged and the local results"
  exit 1
fi
