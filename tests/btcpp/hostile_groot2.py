"""A Groot2 "executor" that lies, for tests/attach_btcpp.rs: ZMTP 3.0 written by hand
over a plain socket (a REP that says READY), answering each request as MODE says.

argv: PORT MODE
MODE: huge_frame   every reply declares a frame of 2^40 bytes and sends 1 KiB
      huge_xml     FULLTREE's XML frame declares 4 GiB and sends 64 KiB
      bad_status   a valid tree, then a STATUS of 4 bytes
      bad_xml      a tree without _uid
      bad_msgpack  a valid tree and statuses, no recording, a BLACKBOARD that is not MessagePack
stdout: "ready" once listening.
"""
import socket
import struct
import sys
import threading

TREE = (b'<root BTCPP_format="4"><BehaviorTree ID="MainTree" _fullpath="">'
        b'<Sequence name="Sequence" _uid="1"><AlwaysSuccess name="AlwaysSuccess" _uid="2"/>'
        b'</Sequence></BehaviorTree></root>')
TREE_ID = bytes(range(16))


def greeting():
    g = bytearray(64)
    g[0], g[9], g[10] = 0xFF, 0x7F, 3
    g[12:16] = b"NULL"
    return bytes(g)


def frame(flags, body, declared=None):
    n = len(body) if declared is None else declared
    if n > 255:
        return bytes([flags | 0x02]) + struct.pack(">Q", n) + body
    return bytes([flags, n]) + body


def ready():
    props = bytes([11]) + b"Socket-Type" + struct.pack(">I", 3) + b"REP"
    return frame(0x04, bytes([5]) + b"READY" + props)


def read_exact(s, n):
    out = b""
    while len(out) < n:
        chunk = s.recv(n - len(out))
        if not chunk:
            raise EOFError
        out += chunk
    return out


def read_message(s):
    parts = []
    while True:
        flags = read_exact(s, 1)[0]
        n = struct.unpack(">Q", read_exact(s, 8))[0] if flags & 0x02 else read_exact(s, 1)[0]
        body = read_exact(s, n)
        if flags & 0x04:
            continue
        parts.append(body)
        if not flags & 0x01:
            return parts


def reply(s, parts):
    out = frame(0x01, b"")
    for k, p in enumerate(parts):
        out += frame(0x01 if k + 1 < len(parts) else 0, p)
    s.sendall(out)


def serve(s, mode):
    s.sendall(greeting() + ready())
    read_exact(s, 64)
    while True:
        parts = read_message(s)
        head = parts[1] if len(parts) > 1 else b""
        letter = head[1:2]
        rhead = head[:6] + TREE_ID
        if mode == "huge_frame":
            s.sendall(frame(0x01, b"") + frame(0, b"\0" * 1024, declared=1 << 40))
        elif letter == b"T" and mode == "huge_xml":
            s.sendall(frame(0x01, b"") + frame(0x01, rhead) + frame(0, b"<" * 65536, declared=1 << 32))
        elif letter == b"T" and mode == "bad_xml":
            reply(s, [rhead, b'<root BTCPP_format="4"><BehaviorTree ID="x"><A/></BehaviorTree></root>'])
        elif letter == b"T":
            reply(s, [rhead, TREE])
        elif letter == b"S" and mode == "bad_status":
            reply(s, [rhead, b"\x01\x00\x01\x02"])
        elif letter == b"S":
            reply(s, [rhead, b"\x01\x00\x01\x02\x00\x02"])
        elif letter == b"B":
            reply(s, [rhead, b"\xdf\xff\xff\xff\xff"])
        else:
            reply(s, [b"error", b"Request not recognized"])


def main():
    port, mode = int(sys.argv[1]), sys.argv[2]
    listener = socket.socket()
    listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    listener.bind(("127.0.0.1", port))
    listener.listen(8)
    print("ready", flush=True)
    while True:
        conn, _ = listener.accept()

        def run(c=conn):
            try:
                serve(c, mode)
            except (EOFError, OSError):
                pass
            finally:
                c.close()

        threading.Thread(target=run, daemon=True).start()


if __name__ == "__main__":
    main()
