#!/usr/bin/env python3
"""Reads what a killed recorder left with the PyPI `mcap` stream reader (an
implementation independent of the Rust writer and reader): every record up to the
torn end, chunk CRCs checked, and prints a JSON report on stdout:

    {"messages": N, "channels": {topic: count}, "torn": bool, "error": str}

The stream reader reads a chunk record whole, and checks its CRC, before it yields the
messages inside it, so the counts are those of the complete chunks. Exit status 1 if a
complete chunk fails its CRC or a record before the tear is malformed.

Usage: read_torn_mcap.py RECORDING.mcap        (needs `pip install mcap==1.*`)
"""

import json
import sys

from mcap.exceptions import EndOfFile
from mcap.records import Channel, Message
from mcap.stream_reader import StreamReader


def main():
    if len(sys.argv) != 2:
        print(__doc__, file=sys.stderr)
        return 2
    topics = {}
    counts = {}
    messages = 0
    torn = False
    error = ""
    with open(sys.argv[1], "rb") as f:
        reader = StreamReader(f, emit_chunks=False, validate_crcs=True)
        try:
            for rec in reader.records:
                if isinstance(rec, Channel):
                    topics[rec.id] = rec.topic
                elif isinstance(rec, Message):
                    messages += 1
                    t = topics.get(rec.channel_id, str(rec.channel_id))
                    counts[t] = counts.get(t, 0) + 1
        except EndOfFile:
            torn = True
        except Exception as e:  # a malformed record, or a bad CRC, before the tear
            error = repr(e)
    print(json.dumps({"messages": messages, "channels": counts, "torn": torn, "error": error}))
    return 1 if error else 0


if __name__ == "__main__":
    sys.exit(main())
