"""A Groot2 client on pyzmq (libzmq, the reference ZeroMQ), for tests/groot2_interop.rs:
asks moa-console's server as Groot2 does (REQ), and waits on its publisher (SUB) for
the BREAKPOINT_REACHED of a breakpoint the test makes the tree reach.

argv: PORT (REQ; the publisher is PORT + 1)
stdout: the line "ready" once subscribed, then one JSON line:
        {"fulltree": [frames hex], "status": [...], "insert": [...], "dump": [...],
         "reached": [frames hex]}
"""
import json
import sys
import time

import zmq


def main():
    port = int(sys.argv[1])
    ctx = zmq.Context()
    req = ctx.socket(zmq.REQ)
    req.setsockopt(zmq.RCVTIMEO, 5000)
    req.setsockopt(zmq.LINGER, 0)
    req.connect("tcp://127.0.0.1:%d" % port)
    sub = ctx.socket(zmq.SUB)
    sub.setsockopt(zmq.RCVTIMEO, 10000)
    sub.setsockopt(zmq.LINGER, 0)
    sub.setsockopt(zmq.SUBSCRIBE, b"")
    sub.connect("tcp://127.0.0.1:%d" % (port + 1))

    def ask(letter, payload=None):
        parts = [bytes([2, ord(letter), 0x44, 0x33, 0x22, 0x11])]
        if payload is not None:
            parts.append(payload)
        req.send_multipart(parts)
        return [f.hex() for f in req.recv_multipart()]

    out = {"fulltree": ask("T"), "status": ask("S")}
    hook = b'{"enabled":true,"uid":2,"mode":0,"once":false,"desired_status":"SKIPPED","position":0}'
    out["insert"] = ask("I", hook)
    out["dump"] = ask("D")
    # A SUB socket's subscription reaches the publisher a moment after connect.
    time.sleep(0.5)
    print("ready", flush=True)
    out["reached"] = [f.hex() for f in sub.recv_multipart()]
    print(json.dumps(out), flush=True)
    req.close()
    sub.close()
    ctx.term()


if __name__ == "__main__":
    main()
