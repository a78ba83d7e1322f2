#!/bin/bash
# Submits `l2m tables` as an N-task Slurm job array and the step that makes
# the tables as a job that starts once every shard has succeeded; prints
# both job ids.
#
#   deploy/slurm/submit-tables.sh N OUT [tables arguments...]
#   deploy/slurm/submit-tables.sh 16 out/tables-v2 --limit 220 --out docs/results.md
#
# Extra sbatch options go in SBATCH_ARGS. The merged rows are in OUT/work.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
n=${1:?usage: submit-tables.sh N OUT [tables arguments...]}
out=${2:?usage: submit-tables.sh N OUT [tables arguments...]}
shift 2
case $n in
  ''|*[!0-9]*|0) echo "submit-tables.sh: N must be a positive whole number, got '$n'" >&2; exit 2 ;;
esac
mkdir -p "$out"
# shellcheck disable=SC2086
array=$(sbatch --parsable ${SBATCH_ARGS:-} --array=0-$((n - 1)) \
  --output="$out/tables-%A_%a.log" "$here/tables-array.sbatch" "$out" "$@")
array=${array%%;*}
# shellcheck disable=SC2086
merge=$(sbatch --parsable ${SBATCH_ARGS:-} --dependency=afterok:"$array" \
  --output="$out/tables-merge-%j.log" "$here/tables-merge.sbatch" "$out" "$@")
echo "tables array $array ($n shards), merge $merge -> $out/work"
