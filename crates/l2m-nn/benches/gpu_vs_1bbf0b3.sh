#!/bin/bash
# The wgpu training step of this commit against the host-resident backend
# of 1bbf0b3 (every op uploading its operands and reading its results
# back), on one machine in one run: builds 1bbf0b3's `train_step` bench in
# a git worktree, then alternates the two binaries PAIRS times (default 3)
# at width W (default 0.25), so that both see the same machine load
# (docs/benchmarks.md, "wgpu backend"). Run from the workspace root after
# `cargo bench -p l2m-nn --bench train_step --no-run`. TMP overrides the
# scratch folder (worktree and its target folder).
set -euo pipefail
W=${W:-0.25}
PAIRS=${PAIRS:-3}
T=${TMP:-/tmp/l2m-gpu-vs-1bbf0b3}
mkdir -p "$T"
if [ ! -d "$T/wt" ]; then
  git worktree add -q "$T/wt" 1bbf0b3
fi
(cd "$T/wt" && cargo build -q --release -p l2m-nn --bench train_step --target-dir "$T/target")
old=$(ls -t "$T"/target/release/deps/train_step-* | grep -v '\.d$' | head -1)
new=$(ls -t target/release/deps/train_step-* | grep -v '\.d$' | head -1)
for i in $(seq "$PAIRS"); do
  echo "== pair $i: 1bbf0b3 ($(date -u +%T) UTC)"
  "$old" "$W" --gpu --reps 1 2>&1 | grep "wgpu"
  echo "== pair $i: this commit ($(date -u +%T) UTC)"
  "$new" "$W" --gpu --reps 1 2>&1 | grep "wgpu"
done
