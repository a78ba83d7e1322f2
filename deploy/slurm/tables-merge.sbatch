#!/bin/bash
# Makes the tables from the shard folders OUT/shard-* of one
# tables-array.sbatch run: `l2m tables ARGS --merge OUT/shard-* --work
# OUT/work` (the same tables arguments as the array's). Submit it after the
# array: sbatch --dependency=afterok:JOBID tables-merge.sbatch OUT [tables arguments...]
#SBATCH --job-name=l2m-tables-merge
#SBATCH --cpus-per-task=1
#SBATCH --output=l2m-tables-merge-%j.log
set -euo pipefail
out=${1:?usage: tables-merge.sbatch OUT [tables arguments...]}
shift
shopt -s nullglob
shards=("$out"/shard-*)
if [ ${#shards[@]} -eq 0 ]; then
  echo "tables-merge.sbatch: no shard folders in $out" >&2
  exit 1
fi
exec "${L2M_BIN:-l2m}" tables "$@" --merge "${shards[@]}" --work "$out/work"
