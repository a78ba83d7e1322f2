#!/usr/bin/env python3
"""Reads l2m rerun recordings (.rrd) with the Python rerun SDK and prints,
per file, one JSON line: the SDK version, the recordings (application and
recording ids) and, per entity path, whether it has static data, its
timelines, its component columns and its row count.

Usage: read_rrd.py FILE.rrd...  (needs `python3 -m pip install rerun-sdk==0.36.3`)
"""

import json
import sys

import rerun as rr
from rerun.experimental import RrdReader


def summarise(path):
    reader = RrdReader(path)
    recordings = [
        {"application_id": r.application_id, "recording_id": r.recording_id}
        for r in reader.recordings()
    ]
    entities = {}
    for chunk in reader.stream():
        e = entities.setdefault(
            chunk.entity_path,
            {"static": False, "timelines": set(), "columns": set(), "rows": 0},
        )
        e["static"] = e["static"] or chunk.is_static
        e["timelines"].update(chunk.timeline_names)
        e["rows"] += chunk.num_rows
        for field in chunk.to_record_batch().schema:
            e["columns"].add(field.name)
    for e in entities.values():
        e["timelines"] = sorted(e["timelines"])
        e["columns"] = sorted(e["columns"])
    return {
        "file": str(path),
        "version": rr.__version__,
        "recordings": recordings,
        "entities": entities,
    }


if __name__ == "__main__":
    for p in sys.argv[1:]:
        print(json.dumps(summarise(p), sort_keys=True))
