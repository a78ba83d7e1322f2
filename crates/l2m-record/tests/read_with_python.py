#!/usr/bin/env python3
"""Reads l2m MCAP files with the reference Python `mcap` reader (PyPI `mcap`).

Usage: python3 read_with_python.py FILE.mcap [FILE.mcap ...]

For each file, prints one JSON object on stdout with the header profile, the
channels and their schemas, the message count per topic (counted by iterating
every message, which also decompresses every chunk and checks its CRC), the
summary statistics' counts, the metadata records, and for each channel the
decoded header of its first message (`l2m.tensor`: dtype, shape, payload
length checked against the shape; `json`: the keys of the object;
`protobuf`, the Foxglove schemas: the message decoded by the protobuf
runtime from the schema's own descriptor, `mcap_protobuf`'s decoder; `cdr`,
ROS 2 messages: decoded from the schema's message definition by
`mcap_ros2`'s decoder; images with their bytes replaced by their length and
the first pixel).

Exits 1 with a message on stderr if a file cannot be read or a message does
not match its documented encoding. Requires the `mcap` package (which pulls
in `zstandard` and `lz4`) and, for files with protobuf channels,
`mcap-protobuf-support` (which pulls in `protobuf`), for files with ROS 2
channels `mcap-ros2-support`:
`python3 -m pip install mcap mcap-protobuf-support mcap-ros2-support`.
"""

import json
import struct
import sys

from mcap.reader import make_reader

try:
    from google.protobuf.json_format import MessageToDict
    from mcap_protobuf.decoder import DecoderFactory
except ImportError:  # only files with protobuf channels need them
    DecoderFactory = None

try:
    from mcap_ros2.decoder import DecoderFactory as Ros2DecoderFactory
except ImportError:  # only files with ROS 2 channels need it
    Ros2DecoderFactory = None

TENSOR_HEADER = struct.Struct("<4sBBBBQII")  # 24 bytes, see docs/formats.md (MCAP section)
DTYPES = {1: ("u8", 1), 2: ("f32", 4)}


def decode_tensor(data):
    magic, version, dtype, ndim, _reserved, seq_id, step, _reserved2 = TENSOR_HEADER.unpack_from(data, 0)
    if magic != b"L2MT":
        raise ValueError(f"bad tensor magic {magic!r}")
    if version != 1:
        raise ValueError(f"tensor encoding version {version}")
    name, size = DTYPES[dtype]
    dims = list(struct.unpack_from(f"<{ndim}I", data, TENSOR_HEADER.size))
    payload = len(data) - TENSOR_HEADER.size - 4 * ndim
    expected = size
    for d in dims:
        expected *= d
    if payload != expected:
        raise ValueError(f"shape {dims} of {name} needs {expected} bytes, got {payload}")
    return {"dtype": name, "shape": dims, "id": seq_id, "step": step}


def describe_protobuf(message):
    """The decoded message as JSON, images summarised."""
    d = MessageToDict(message, preserving_proto_field_name=True)
    if "data" in d:
        raw = message.data
        d["data"] = {"bytes": len(raw)}
        enc = getattr(message, "encoding", "")
        if enc == "32FC1" and len(raw) >= 4:
            d["data"]["first"] = struct.unpack_from("<f", raw, 0)[0]
        elif len(raw) >= 1:
            d["data"]["first"] = raw[0]
    d["_type"] = message.DESCRIPTOR.full_name
    return d


def describe_ros2(schema, message):
    """A decoded ROS 2 message as JSON (the fields of an image and its
    header), images summarised as for protobuf."""
    if schema.name != "sensor_msgs/msg/Image":
        return {"_type": schema.name}
    raw = bytes(message.data)
    d = {
        "_type": schema.name,
        "stamp": {"sec": message.header.stamp.sec, "nanosec": message.header.stamp.nanosec},
        "frame_id": message.header.frame_id,
        "width": message.width,
        "height": message.height,
        "encoding": message.encoding,
        "is_bigendian": message.is_bigendian,
        "step": message.step,
        "data": {"bytes": len(raw)},
    }
    if message.encoding == "32FC1" and len(raw) >= 4:
        d["data"]["first"] = struct.unpack_from("<f", raw, 0)[0]
    elif len(raw) >= 1:
        d["data"]["first"] = raw[0]
    return d


def describe(path):
    with open(path, "rb") as f:
        has_protobuf = False
        probe = make_reader(f)
        summary = probe.get_summary()
        if summary is not None:
            has_protobuf = any(s.encoding == "protobuf" for s in summary.schemas.values())
        if has_protobuf and DecoderFactory is None:
            raise ValueError("protobuf channels, but mcap_protobuf is not installed")
        has_ros2 = summary is not None and any(
            s.encoding == "ros2msg" for s in summary.schemas.values()
        )
        if has_ros2 and Ros2DecoderFactory is None:
            raise ValueError("ROS 2 channels, but mcap_ros2 is not installed")
        f.seek(0)
        reader = make_reader(f)
        factory = DecoderFactory() if has_protobuf else None
        ros2_factory = Ros2DecoderFactory() if has_ros2 else None
        decoders = {}
        header = reader.get_header()
        summary = reader.get_summary()
        if summary is None:
            raise ValueError("no summary section")
        channels = []
        for cid, ch in sorted(summary.channels.items()):
            schema = summary.schemas.get(ch.schema_id)
            schema_doc = None
            if schema is not None and schema.data and schema.encoding not in ("protobuf", "ros2msg"):
                schema_doc = json.loads(schema.data.decode("utf-8"))
            channels.append(
                {
                    "id": cid,
                    "topic": ch.topic,
                    "message_encoding": ch.message_encoding,
                    "schema_name": schema.name if schema else None,
                    "schema_encoding": schema.encoding if schema else None,
                    "schema_is_json": schema_doc is not None,
                }
            )
        counts = {}
        first = {}
        last_log_time = -1
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if message.log_time < last_log_time:
                raise ValueError("messages are not in log-time order")
            last_log_time = message.log_time
            if channel.topic not in first:
                if channel.message_encoding == "l2m.tensor":
                    first[channel.topic] = decode_tensor(message.data)
                elif channel.message_encoding == "json":
                    first[channel.topic] = {"keys": sorted(json.loads(message.data).keys())}
                elif channel.message_encoding == "protobuf":
                    if channel.id not in decoders:
                        decoders[channel.id] = factory.decoder_for("protobuf", schema)
                    decode = decoders[channel.id]
                    if decode is None:
                        raise ValueError(f"{channel.topic}: no protobuf decoder for {schema.name}")
                    first[channel.topic] = describe_protobuf(decode(message.data))
                elif channel.message_encoding == "cdr":
                    if channel.id not in decoders:
                        decoders[channel.id] = ros2_factory.decoder_for("cdr", schema)
                    decode = decoders[channel.id]
                    if decode is None:
                        raise ValueError(f"{channel.topic}: no ROS 2 decoder for {schema.name}")
                    first[channel.topic] = describe_ros2(schema, decode(message.data))
        stats = {}
        if summary.statistics is not None:
            for cid, n in summary.statistics.channel_message_counts.items():
                stats[summary.channels[cid].topic] = n
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        return {
            "file": str(path),
            "profile": header.profile,
            "library": header.library,
            "channels": channels,
            "message_counts": counts,
            "statistics_counts": stats,
            "metadata": metadata,
            "first_messages": first,
        }


def main(argv):
    if len(argv) < 2:
        print(__doc__, file=sys.stderr)
        return 2
    for path in argv[1:]:
        try:
            print(json.dumps(describe(path), sort_keys=True))
        except Exception as e:  # report which file failed and why
            print(f"{path}: {type(e).__name__}: {e}", file=sys.stderr)
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
