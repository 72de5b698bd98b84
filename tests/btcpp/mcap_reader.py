"""Reads an MCAP file with the `mcap` package (Foxglove's reader) for
tests/monitor_live.rs. argv: FILE
stdout: {"indexed": bool, "chunks": n, "schemas": {topic: schema name},
         "counts": {topic: n}, "stream": [lines of /moa/stream]}
"""
import json
import sys

from mcap.reader import make_reader

with open(sys.argv[1], "rb") as f:
    reader = make_reader(f)
    summary = reader.get_summary()
    out = {"indexed": summary is not None and bool(summary.chunk_indexes),
           "chunks": len(summary.chunk_indexes) if summary else 0,
           "schemas": {}, "counts": {}, "stream": []}
    for schema, channel, message in reader.iter_messages():
        out["schemas"][channel.topic] = schema.name if schema else None
        out["counts"][channel.topic] = out["counts"].get(channel.topic, 0) + 1
        if channel.topic == "/moa/stream":
            out["stream"].append(message.data.decode())
json.dump(out, sys.stdout)
