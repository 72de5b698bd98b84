"""Writes an MCAP recording as other tools do, with the `mcap` package
(Foxglove's writer), for tests/replay_logs.rs: the stream's JSON lines on
/moa/stream beside a topic of its own, in small chunks packed by zstd or lz4.

stdin: {"lines": [..], "files": {"zstd": path, "lz4": path}}
stdout: {"written": [paths]}
"""
from mcap.writer import CompressionType, Writer

from driver import serve

KINDS = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4}


def run(req):
    written = []
    for kind, path in req["files"].items():
        with open(path, "wb") as f:
            w = Writer(f, chunk_size=256, compression=KINDS[kind])
            w.start(profile="", library="mcap-python")
            schema = w.register_schema(name="moa", encoding="jsonschema", data=b"{}")
            stream = w.register_channel(topic="/moa/stream", message_encoding="json", schema_id=schema)
            other = w.register_channel(topic="/rosout", message_encoding="cdr", schema_id=0)
            for k, line in enumerate(req["lines"]):
                w.add_message(channel_id=stream, log_time=k, publish_time=k, data=line.encode())
                w.add_message(channel_id=other, log_time=k, publish_time=k, data=bytes(64))
            w.finish()
        written.append(path)
    return {"written": written}


if __name__ == "__main__":
    serve(run)
