#!/bin/bash
# One shard of `l2m tables` per task of a Slurm job array.
#
#   sbatch --array=0-7 deploy/slurm/tables-array.sbatch OUT [tables arguments...]
#
# Task i of n runs `l2m tables ARGS --shard i/n --work OUT/shard-i`: shard i
# of every selected row (and of the map-eval table); a task started again
# resumes from the records it already wrote. tables-merge.sbatch then makes
# the tables (submit-tables.sh does both). L2M_BIN names the binary
# (default: `l2m` on PATH).
#SBATCH --job-name=l2m-tables
#SBATCH --cpus-per-task=2
#SBATCH --output=l2m-tables-%A_%a.log
set -euo pipefail
out=${1:?usage: tables-array.sbatch OUT [tables arguments...]}
shift
i=${SLURM_ARRAY_TASK_ID:?submit this script as a job array (sbatch --array=0-N)}
n=${L2M_SHARDS:-${SLURM_ARRAY_TASK_COUNT:?submit this script as a job array}}
threads=${SLURM_CPUS_PER_TASK:-1}
exec "${L2M_BIN:-l2m}" tables "$@" --shard "$i/$n" --threads "$threads" --work "$out/shard-$i"
