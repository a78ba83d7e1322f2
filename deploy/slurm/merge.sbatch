#!/bin/bash
# Joins the shard folders OUT/shard-* of one eval-array.sbatch run into OUT
# (`l2m merge`: run.json, episodes.jsonl in the run's order, summary.md).
# Submit it after the array: sbatch --dependency=afterok:JOBID merge.sbatch OUT
# (further arguments, the eval's that submit-array.sh passes on, are ignored).
#SBATCH --job-name=l2m-merge
#SBATCH --cpus-per-task=1
#SBATCH --output=l2m-merge-%j.log
set -euo pipefail
out=${1:?usage: merge.sbatch OUT}
shopt -s nullglob
shards=("$out"/shard-*)
if [ ${#shards[@]} -eq 0 ]; then
  echo "merge.sbatch: no shard folders in $out" >&2
  exit 1
fi
exec "${L2M_BIN:-l2m}" merge "$out" "${shards[@]}"
