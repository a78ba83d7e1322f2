#!/bin/bash
# The command of one pod of the Indexed Job (eval-indexed-job.yaml): shard
# JOB_COMPLETION_INDEX of L2M_SHARDS (the Job's `completions`) of an
# `l2m eval` run, into OUT/shard-i. A pod started again resumes from the
# records the shard already wrote.
#
#   run-shard.sh OUT [eval arguments...]
set -euo pipefail
out=${1:?usage: run-shard.sh OUT [eval arguments...]}
shift
i=${JOB_COMPLETION_INDEX:?run as a pod of an Indexed Job (completionMode: Indexed)}
n=${L2M_SHARDS:?set L2M_SHARDS to the completions of the Job}
exec "${L2M_BIN:-l2m}" eval "$@" --shard "$i/$n" --threads "${L2M_THREADS:-0}" --out "$out/shard-$i"
