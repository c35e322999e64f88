#!/usr/bin/env bash
# Runs deploy/slurm-array.sh for real on a one-node Slurm cluster on this machine (Debian's
# slurm-wlm, installed here; needs root) with 3 array tasks, and checks that the merged report
# equals one unsharded run byte for byte.
#
#   deploy/slurm-local-test.sh [SCENARIOS (default scenarios/library)] [-- extra batch options]
set -euo pipefail
cd "$(dirname "$0")/.."
scenarios=${1:-scenarios/library}
shift || true
[[ ${1:-} == "--" ]] && shift
crossloop=$(readlink -f target/release/crossloop)
[[ -x $crossloop ]] || cargo build --release
export CROSSLOOP=$crossloop

if ! command -v slurmctld >/dev/null; then
    DEBIAN_FRONTEND=noninteractive apt-get install -y -q slurm-wlm munge >/dev/null
fi
host=$(hostname -s)
cpus=$(nproc)
mkdir -p /etc/slurm /var/spool/slurmctld /var/spool/slurmd /var/log/slurm /run/munge
cat > /etc/slurm/slurm.conf <<CONF
ClusterName=crossloop-local
SlurmctldHost=$host
AuthType=auth/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
ReturnToService=2
SlurmctldPidFile=/run/slurmctld.pid
SlurmdPidFile=/run/slurmd.pid
StateSaveLocation=/var/spool/slurmctld
SlurmdSpoolDir=/var/spool/slurmd
SlurmctldLogFile=/var/log/slurm/slurmctld.log
SlurmdLogFile=/var/log/slurm/slurmd.log
SlurmUser=root
JobAcctGatherType=jobacct_gather/none
NodeName=$host CPUs=$cpus State=UNKNOWN
PartitionName=local Nodes=$host Default=YES MaxTime=INFINITE State=UP
CONF
[[ -s /etc/munge/munge.key ]] || (mungekey --create 2>/dev/null || /usr/sbin/create-munge-key -f)
chown -R munge:munge /etc/munge /run/munge /var/lib/munge /var/log/munge 2>/dev/null || true
pgrep -x munged >/dev/null || runuser -u munge -- munged
pgrep -x slurmctld >/dev/null || slurmctld
pgrep -x slurmd >/dev/null || slurmd
for _ in $(seq 30); do sinfo -h -o %T 2>/dev/null | grep -qE "idle|mixed" && break; sleep 1; done
sinfo

results=$(mktemp -d /tmp/crossloop-slurm.XXXX)
out=$(deploy/slurm-array.sh "$scenarios" "$results" 3 -- "$@")
echo "$out"
merge=${out##* }
for _ in $(seq 1800); do
    state=$(squeue -h -j "$merge" -o %T 2>/dev/null || true)
    [[ -z $state ]] && break
    sleep 1
done
cat "$results/merge.log"
status=0
"$crossloop" batch "$scenarios" --out "$results/single.jsonl" --junit "$results/single.xml" "$@" >/dev/null || status=$?
[[ $status -le 1 ]]
cmp "$results/results.jsonl" "$results/single.jsonl"
cmp "$results/junit.xml" "$results/single.xml"
echo "slurm: 3 array tasks merged = single run ($(wc -l < "$results/single.jsonl") records, byte-identical); results in $results"
