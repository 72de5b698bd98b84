"""Asks BT.CPP's own Groot2Publisher (behaviortreepy) what a Groot2 client sees, for
tests/groot2_interop.rs: the same requests go to moa-console's server there.

stdin: {"actions": [ids], "conditions": [ids], "port": P,
        "cases": [{"xml", "scripts": {uid: [S|F|R..]}, "ticks", "blackboards": "A;B",
                   "btlog": where FileLogger2 writes the run, optional}]}
stdout: {"results": [{"fulltree": xml, "status": [hex before the first tick, after each tick],
         "blackboard": hex, "hooks": text, "unknown": [frames], "bad_header": [frames],
         "transitions": [[uid, status]]}]}
"""
import gc
import struct
import time

import behaviortreepy as bt
import zmq

from driver import S, load_case, serve


def ask(sock, letter, payload=None, header=None):
    parts = [header if header is not None else bytes([2, ord(letter)]) + struct.pack("<I", 0x11223344)]
    if payload is not None:
        parts.append(payload)
    sock.send_multipart(parts)
    return sock.recv_multipart()


def run_case(spec, actions, conditions, port):
    tree = load_case(spec, actions, conditions, [])
    publisher = bt.Groot2Publisher(tree, port)
    logger = bt.FileLogger(tree, spec["btlog"]) if spec.get("btlog") else None
    ctx = zmq.Context()
    sock = ctx.socket(zmq.REQ)
    sock.setsockopt(zmq.RCVTIMEO, 5000)
    sock.setsockopt(zmq.LINGER, 0)
    sock.connect("tcp://127.0.0.1:%d" % port)
    out = {"fulltree": ask(sock, "T")[1].decode(), "status": [ask(sock, "S")[1].hex()]}
    ask(sock, "r", b"start")
    for _ in range(spec["ticks"]):
        status = tree.tick_exactly_once()
        out["status"].append(ask(sock, "S")[1].hex())
        if status in (S.SUCCESS, S.FAILURE):
            break
    out["transitions"] = []
    data = ask(sock, "t")[1]
    for k in range(0, len(data), 9):
        uid, status = struct.unpack_from("<HB", data, k + 6)
        out["transitions"].append([uid, status])
    out["blackboard"] = ask(sock, "B", spec.get("blackboards", "").encode())[1].hex()
    out["hooks"] = ask(sock, "D")[1].decode()
    hook = b'{"enabled":true,"uid":1,"mode":1,"once":false,"desired_status":"FAILURE","position":0}'
    out["hook_replies"] = [[f.hex() for f in ask(sock, "I", hook)],
                           ask(sock, "D")[1].decode(),
                           [f.hex() for f in ask(sock, "R", b'{"uid":1,"position":0}')],
                           [f.decode() for f in ask(sock, "R", b'{"uid":1,"position":0}')],
                           [f.decode() for f in ask(sock, "B")]]
    out["unknown"] = [f.decode() for f in ask(sock, "Z")]
    out["bad_header"] = [f.decode() for f in ask(sock, "T", header=b"\x02T\x00\x00\x00")]
    sock.close()
    ctx.term()
    del publisher
    if logger is not None:
        time.sleep(0.1)  # its writer thread wakes every 10 ms
        logger.flush()
        del logger
        gc.collect()
    return out


def main():
    serve(lambda req: {"version": bt.__version__, "results": [
        run_case(c, req["actions"], req["conditions"], req["port"] + 2 * i)
        for i, c in enumerate(req["cases"])]})


if __name__ == "__main__":
    main()
