#!/usr/bin/env python3
"""Prints, as one JSON object, the component columns of a rerun recording
(.rrd) per entity: for each `Archetype:component` column its first value
(`column`), the number of rows that have one (`column#rows`) and its
distinct scalar values (`column#values`, for string columns).

Usage: rrd_components.py FILE.rrd  (needs `python3 -m pip install rerun-sdk==0.36.3`)
"""

import json
import sys

from rerun.experimental import RrdReader


def flat(v):
    """A component cell is a list of instances; one instance is the value."""
    if isinstance(v, list) and len(v) == 1:
        return v[0]
    return v


def summary(o):
    """Raw bytes (blobs, undecoded payloads) as their length."""
    if isinstance(o, (bytes, bytearray, memoryview)):
        return {"bytes": len(o)}
    return str(o)


def main(path):
    out = {}
    for chunk in RrdReader(path).stream():
        batch = chunk.to_record_batch()
        e = out.setdefault(chunk.entity_path, {})
        for name in batch.schema.names:
            if ":" not in name or name.startswith("Mcap"):
                continue
            cells = [c for c in batch.column(name).to_pylist() if c is not None]
            if not cells:
                continue
            e.setdefault(name, flat(cells[0]))
            e[name + "#rows"] = e.get(name + "#rows", 0) + len(cells)
            values = set(e.get(name + "#values", []))
            for c in cells:
                for x in c if isinstance(c, list) else [c]:
                    if isinstance(x, str):
                        values.add(x)
            if values:
                e[name + "#values"] = sorted(values)
    print(json.dumps(out, sort_keys=True, default=summary))


if __name__ == "__main__":
    main(sys.argv[1])
