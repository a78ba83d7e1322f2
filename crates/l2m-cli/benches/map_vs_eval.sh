#!/bin/bash
# The mapping of a recorded run (`l2m map`) against the learned agent's
# step in `l2m eval`, one release binary, one machine, one run
# (docs/benchmarks.md, "Mapping a recorded run"). Run from the workspace
# root after `cargo build --release -p l2m-cli`; needs python3 with
# mcap, mcap-protobuf-support and mcap-ros2-support. L2M overrides the
# binary, OUT the scratch folder.
set -euo pipefail
L=${L2M:-target/release/l2m}
B=${OUT:-/tmp/l2m-map-bench}
rm -rf "$B" && mkdir -p "$B"
for t in 1 2; do
  echo "== eval, $t thread(s), 4 episodes"
  "$L" eval --policy upper-bound --limit 4 --threads $t --out "$B/eval$t" 2>&1 | grep "steps/s"
done
echo "== one long episode, recorded, rewritten as ROS 2 bags"
"$L" eval --policy upper-bound --limit 1 --max-steps 500 --threads 1 --out "$B/evalrec" \
  --record "$B/rec" --snapshot-interval 0 > /dev/null 2>&1
for v in a b; do
  python3 crates/l2m-cli/tests/ros2_bag.py "$B"/rec/*.mcap "$B/bag_$v.mcap" $v
done
for v in a b; do
  extra=""; [ $v = b ] && extra="--odom-topic /odom"
  echo "== map bag_$v"
  # shellcheck disable=SC2086
  "$L" map --input "$B/bag_$v.mcap" --out "$B/map_$v" $extra 2>&1 | tail -1
  python3 -c "import json; s=json.load(open('$B/map_$v/summary.json')); t=s['timing']; \
n=s['frames']['mapped']; print(n, 'frames; mapping', round(t['frames_per_s'], 1), 'frames/s;', \
'end to end', round(n / t['total_s'], 1), 'frames/s in', round(t['total_s'], 1), 's')"
done
