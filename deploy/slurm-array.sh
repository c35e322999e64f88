#!/usr/bin/env bash
# crossloop batch as a Slurm job array: one shard per array task, then a merge job.
#
#   deploy/slurm-array.sh SCENARIOS RESULTS_DIR [TASKS] [-- extra batch options]
#
# run outside Slurm, submits the array (TASKS tasks, default 3) and a merge job that waits for it
# (afterany: a shard whose assertions failed still wrote its records) and prints both job ids.
# Under sbatch (SLURM_ARRAY_TASK_ID set) it runs shard SLURM_ARRAY_TASK_ID of
# SLURM_ARRAY_TASK_COUNT. CROSSLOOP names the binary (default: crossloop on PATH).
#SBATCH --job-name=crossloop-shard
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=1
set -euo pipefail
crossloop=${CROSSLOOP:-crossloop}
scenarios=$1
results=$2
shift 2
tasks=3
if [[ $# -gt 0 && $1 != "--" ]]; then
    tasks=$1
    shift
fi
[[ ${1:-} == "--" ]] && shift

if [[ -z ${SLURM_ARRAY_TASK_ID:-} ]]; then
    mkdir -p "$results"
    script=$(readlink -f "$0")
    array=$(sbatch --parsable --array="0-$((tasks - 1))" --output="$results/shard-%a.log" \
        --export=ALL "$script" "$scenarios" "$results" "$tasks" -- "$@")
    shards=()
    for ((i = 0; i < tasks; i++)); do shards+=("$results/shard-$i.jsonl"); done
    merge=$(sbatch --parsable --dependency="afterany:$array" --job-name=crossloop-merge \
        --output="$results/merge.log" --export=ALL \
        --wrap "$crossloop merge ${shards[*]} --out $results/results.jsonl --junit $results/junit.xml")
    echo "array $array merge $merge"
    exit 0
fi

i=$SLURM_ARRAY_TASK_ID
n=${SLURM_ARRAY_TASK_COUNT:-$tasks}
status=0
"$crossloop" batch "$scenarios" --shard "$i/$n" --out "$results/shard-$i.jsonl" "$@" || status=$?
# 1 = some assertion failed (the records are written); only bad input (2) fails the task.
[[ $status -le 1 ]]
