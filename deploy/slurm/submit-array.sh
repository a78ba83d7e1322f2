#!/bin/bash
# Submits an N-task Slurm job array and a job that starts once every task
# has succeeded; prints both job ids. What submit-eval.sh and
# submit-tables.sh share:
#
#   deploy/slurm/submit-array.sh ARRAY.sbatch MERGE.sbatch N OUT [arguments...]
#
# Task i runs `ARRAY.sbatch OUT ARGS` as array task i; the merge runs
# `MERGE.sbatch OUT ARGS`. Extra sbatch options go in SBATCH_ARGS (for
# example SBATCH_ARGS="--partition=cpu --time=02:00:00").
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
usage="usage: $(basename "$0") N OUT [arguments...]"
task=${1:?$usage}
join=${2:?$usage}
n=${3:?$usage}
out=${4:?$usage}
shift 4
case $n in
  ''|*[!0-9]*|0) echo "$(basename "$0"): N must be a positive whole number, got '$n'" >&2; exit 2 ;;
esac
name=${task%%-array.sbatch}
mkdir -p "$out"
# shellcheck disable=SC2086
array=$(sbatch --parsable ${SBATCH_ARGS:-} --array=0-$((n - 1)) \
  --output="$out/$name-%A_%a.log" "$here/$task" "$out" "$@")
array=${array%%;*}
# shellcheck disable=SC2086
merge=$(sbatch --parsable ${SBATCH_ARGS:-} --dependency=afterok:"$array" \
  --output="$out/$name-merge-%j.log" "$here/$join" "$out" "$@")
echo "$name array $array ($n shards), merge $merge -> $out"
