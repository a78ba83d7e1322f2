#!/bin/bash
# One shard of an `l2m eval` run per task of a Slurm job array.
#
#   sbatch --array=0-3 deploy/slurm/eval-array.sbatch OUT [eval arguments...]
#
# Task i of n runs `l2m eval ARGS --shard i/n --out OUT/shard-i` (i is
# SLURM_ARRAY_TASK_ID, n is SLURM_ARRAY_TASK_COUNT, so the array must be
# 0..n-1). To rerun one failed shard alone, give the count: `L2M_SHARDS=4
# sbatch --array=2 ...`; a shard started again resumes from the records it
# already wrote. Join the shards with merge.sbatch (submit-eval.sh does
# both). L2M_BIN names the binary (default: `l2m` on PATH).
#SBATCH --job-name=l2m-eval
#SBATCH --cpus-per-task=2
#SBATCH --output=l2m-eval-%A_%a.log
set -euo pipefail
out=${1:?usage: eval-array.sbatch OUT [eval arguments...]}
shift
i=${SLURM_ARRAY_TASK_ID:?submit this script as a job array (sbatch --array=0-N)}
n=${L2M_SHARDS:-${SLURM_ARRAY_TASK_COUNT:?submit this script as a job array}}
threads=${SLURM_CPUS_PER_TASK:-1}
exec "${L2M_BIN:-l2m}" eval "$@" --shard "$i/$n" --threads "$threads" --out "$out/shard-$i"
