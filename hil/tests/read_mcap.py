#!/usr/bin/env python3
"""Reads a portpilot MCAP recording with the PyPI `mcap` reader (an implementation
independent of the Rust writer) and prints a JSON report on stdout:

    {"profile", "library", "channels": [{"topic", "schema_name", "schema_encoding",
     "message_encoding", "count"}], "messages", "metadata": [names], "errors": [...]}

Checks made: every chunk CRC (validate_crcs=True); the summary's statistics against the
messages actually read; raw wire messages start with the "PPLT" magic and carry the
schema hash their channel metadata states; Foxglove JSON messages parse and have the
fields their schema requires. Exit status 1 if any check failed.

Usage: read_mcap.py RECORDING.mcap        (needs `pip install mcap==1.*`)
"""

import json
import struct
import sys

from mcap.reader import make_reader

# Required top-level fields of each Foxglove schema the recorder writes.
REQUIRED = {
    "foxglove.SceneUpdate": ["deletions", "entities"],
    "foxglove.FrameTransform": [
        "timestamp", "parent_frame_id", "child_frame_id", "translation", "rotation",
    ],
    "foxglove.LocationFix": [
        "timestamp", "frame_id", "latitude", "longitude", "altitude",
        "position_covariance", "position_covariance_type",
    ],
    "foxglove.LaserScan": [
        "timestamp", "frame_id", "pose", "start_angle", "end_angle", "ranges", "intensities",
    ],
    "foxglove.Log": ["timestamp", "level", "message", "name", "file", "line"],
}
ENTITY = [
    "timestamp", "frame_id", "id", "lifetime", "frame_locked", "metadata", "arrows",
    "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models",
]


def check_json(name, msg, errors, topic):
    missing = [k for k in REQUIRED.get(name, []) if k not in msg]
    if name == "foxglove.SceneUpdate":
        for e in msg.get("entities", []):
            missing += [f"entities.{k}" for k in ENTITY if k not in e]
    if missing and len(errors) < 50:
        errors.append(f"{topic}: missing {sorted(set(missing))}")


def main():
    if len(sys.argv) != 2:
        print(__doc__, file=sys.stderr)
        return 2
    errors = []
    counts = {}
    total = 0
    with open(sys.argv[1], "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        header = reader.get_header()
        summary = reader.get_summary()
        if summary is None:
            errors.append("no summary section")
        for schema, channel, message in reader.iter_messages():
            total += 1
            counts[channel.id] = counts.get(channel.id, 0) + 1
            name = schema.name if schema else ""
            if channel.message_encoding == "json":
                try:
                    check_json(name, json.loads(message.data), errors, channel.topic)
                except ValueError as e:
                    errors.append(f"{channel.topic}: bad JSON: {e}")
            elif channel.message_encoding == "portpilot-wire":
                data = message.data
                want = int(channel.metadata.get("schema_hash", "0x0"), 16)
                if data[:4] != b"PPLT" or len(data) < 32:
                    errors.append(f"{channel.topic}: not a wire message")
                elif struct.unpack_from("<I", data, 8)[0] != want:
                    # A frame corrupted in flight may differ; report only a few.
                    if len(errors) < 50:
                        errors.append(f"{channel.topic}: schema hash differs")
        metadata = [m.name for m in reader.iter_metadata()]
        channels = summary.channels if summary else {}
        schemas = summary.schemas if summary else {}
        stats = summary.statistics if summary else None
    if stats is not None:
        if stats.message_count != total:
            errors.append(f"statistics say {stats.message_count} messages, read {total}")
        for cid, n in stats.channel_message_counts.items():
            if counts.get(cid, 0) != n:
                errors.append(f"channel {cid}: statistics {n}, read {counts.get(cid, 0)}")
    report = {
        "profile": header.profile,
        "library": header.library,
        "channels": [
            {
                "topic": c.topic,
                "schema_name": schemas[c.schema_id].name if c.schema_id in schemas else "",
                "schema_encoding": (
                    schemas[c.schema_id].encoding if c.schema_id in schemas else ""
                ),
                "message_encoding": c.message_encoding,
                "count": counts.get(cid, 0),
            }
            for cid, c in sorted(channels.items())
        ],
        "messages": total,
        "metadata": metadata,
        "errors": errors,
    }
    print(json.dumps(report, indent=1))
    return 1 if errors else 0


if __name__ == "__main__":
    sys.exit(main())
