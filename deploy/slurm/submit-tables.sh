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
exec "$(cd "$(dirname "$0")" && pwd)/submit-array.sh" tables-array.sbatch tables-merge.sbatch "$@"
