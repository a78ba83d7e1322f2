#!/bin/bash
# One ensemble member per array task:
#   sbatch --array=0-3 deploy/slurm/train-members.sbatch [train arguments...]
# runs `l2m train ARGS --member i`; every member writes into the same --out
# folder (its own member_i files; the ensemble manifest is written by the
# member that finishes last). A member started again resumes from its
# checkpoint with --resume.
#SBATCH --job-name=l2m-train
#SBATCH --cpus-per-task=2
#SBATCH --output=l2m-train-%A_%a.log
set -euo pipefail
i=${SLURM_ARRAY_TASK_ID:?submit this script as a job array}
export RAYON_NUM_THREADS=${SLURM_CPUS_PER_TASK:-1}
exec "${L2M_BIN:-l2m}" train "$@" --member "$i"
