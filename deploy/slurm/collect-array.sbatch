#!/bin/bash
# One shard of an `l2m collect` run per array task:
#   sbatch --array=0-3 deploy/slurm/collect-array.sbatch OUT_PREFIX [collect arguments...]
# writes OUT_PREFIX.shard-i.mcap; join them (all n, any order) with
#   l2m collect --merge OUT_PREFIX.shard-*.mcap --out OUT.mcap
# (the merged file equals the unsharded run's).
#SBATCH --job-name=l2m-collect
#SBATCH --cpus-per-task=2
#SBATCH --output=l2m-collect-%A_%a.log
set -euo pipefail
prefix=${1:?usage: collect-array.sbatch OUT_PREFIX [collect arguments...]}
shift
i=${SLURM_ARRAY_TASK_ID:?submit this script as a job array}
n=${L2M_SHARDS:-${SLURM_ARRAY_TASK_COUNT:?submit this script as a job array}}
exec "${L2M_BIN:-l2m}" collect "$@" --shard "$i/$n" --threads "${SLURM_CPUS_PER_TASK:-1}" \
  --out "$prefix.shard-$i.mcap"
