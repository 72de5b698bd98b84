"""A Foxglove WebSocket client (subprotocol foxglove.sdk.v1, with the `websockets`
package) for tests/monitor_live.rs: subscribes to every channel the server
advertises and prints what came, until a RUN_ENDED arrives or `seconds` pass.

argv: PORT SECONDS
stdout: {"channels": [topics], "messages": [{"topic", "json"?: obj, "bytes": n}]}
stderr: "connected" once the server took the connection
A close by the server (the session ended) ends it too.
"""
import asyncio
import json
import struct
import sys

import websockets


async def main(port, seconds):
    out = {"channels": [], "messages": []}
    channels = {}
    async with websockets.connect("ws://127.0.0.1:%d" % port, subprotocols=["foxglove.sdk.v1"],
                                  max_size=None) as ws:
        print("connected", file=sys.stderr, flush=True)
        loop = asyncio.get_running_loop()
        end = loop.time() + seconds
        while loop.time() < end:
            try:
                msg = await asyncio.wait_for(ws.recv(), timeout=max(0.01, end - loop.time()))
            except (asyncio.TimeoutError, websockets.exceptions.ConnectionClosedOK):
                break
            if isinstance(msg, str):
                m = json.loads(msg)
                if m.get("op") == "advertise":
                    subs = []
                    for ch in m["channels"]:
                        channels[ch["id"]] = ch
                        out["channels"].append(ch["topic"])
                        subs.append({"id": ch["id"], "channelId": ch["id"]})
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                continue
            if msg[0] != 1:
                continue
            sub, = struct.unpack_from("<I", msg, 1)
            payload = msg[13:]
            ch = channels.get(sub, {})
            entry = {"topic": ch.get("topic"), "bytes": len(payload)}
            if ch.get("encoding") == "json":
                entry["json"] = json.loads(payload)
            out["messages"].append(entry)
            if entry.get("json", {}).get("event") == "RUN_ENDED":
                break
    json.dump(out, sys.stdout)


if __name__ == "__main__":
    asyncio.run(main(int(sys.argv[1]), float(sys.argv[2])))
