#!/bin/bash
# Submits an `l2m eval` run as an N-task Slurm job array and its merge as a
# job that starts once every shard has succeeded; prints both job ids.
#
#   deploy/slurm/submit-eval.sh N OUT [eval arguments...]
#   deploy/slurm/submit-eval.sh 8 out/eval-ub --policy upper-bound
#
# Extra sbatch options go in SBATCH_ARGS (for example
# SBATCH_ARGS="--partition=cpu --time=02:00:00"). The merged run is in OUT.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
n=${1:?usage: submit-eval.sh N OUT [eval arguments...]}
out=${2:?usage: submit-eval.sh N OUT [eval arguments...]}
shift 2
case $n in
  ''|*[!0-9]*|0) echo "submit-eval.sh: N must be a positive whole number, got '$n'" >&2; exit 2 ;;
esac
mkdir -p "$out"
# shellcheck disable=SC2086
array=$(sbatch --parsable ${SBATCH_ARGS:-} --array=0-$((n - 1)) \
  --output="$out/eval-%A_%a.log" "$here/eval-array.sbatch" "$out" "$@")
array=${array%%;*}
# shellcheck disable=SC2086
merge=$(sbatch --parsable ${SBATCH_ARGS:-} --dependency=afterok:"$array" \
  --output="$out/merge-%j.log" "$here/merge.sbatch" "$out")
echo "eval array $array ($n shards), merge $merge -> $out"
