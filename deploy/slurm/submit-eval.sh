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
exec "$(cd "$(dirname "$0")" && pwd)/submit-array.sh" eval-array.sbatch merge.sbatch "$@"
