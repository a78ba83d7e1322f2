#!/usr/bin/env bash
# Remakes the gallery of docs/world.md with `l2m render` on world-v2 houses:
# the validation set and its episodes are generated into a scratch folder,
# six episodes in six houses are rendered (top-down map with the start, and
# RGB, depth and labels of the first view), and the 16-bit depth PNGs get an
# 8-bit view (0 m black, 5 m and beyond white) for the page.
set -euo pipefail
cd "$(dirname "$0")/../.."
L=${L2M:-target/release/l2m}
W=$(mktemp -d)
"$L" scenes --world v2 --split val --out "$W/scenes"
"$L" episodes --world v2 --split val --scenes "$W/scenes" --out "$W/val.json.gz"
# The first episode of each of six different houses, spread over the file.
EPS=$(python3 -c "
import gzip, json, sys
e = json.load(gzip.open(sys.argv[1]))['episodes']
seen, out = set(), []
for k in range(0, len(e), 97):
    if e[k]['scene_id'] not in seen and len(out) < 6:
        seen.add(e[k]['scene_id']); out.append(str(k))
print(' '.join(out))" "$W/val.json.gz")
rm -rf docs/world/ep*
for i in $EPS; do
  "$L" render --episodes "$W/val.json.gz" --scenes "$W/scenes" --episode "$i" \
    --width 256 --height 256 --out "docs/world/ep$i"
  rm -f "docs/world/ep$i/intrinsics.json"
done
python3 - <<'PY'
from PIL import Image
import numpy as np
import glob, os
for f in sorted(glob.glob("docs/world/ep*/step000_depth.png")):
    d = np.array(Image.open(f)).astype(np.float32) / 1000.0
    v = (np.clip(d / 5.0, 0, 1) * 255).astype(np.uint8)
    Image.fromarray(v).save(f.replace("_depth.png", "_depth_view.png"), optimize=True)
    os.remove(f)
PY
rm -rf "$W"
