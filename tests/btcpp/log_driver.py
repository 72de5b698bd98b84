"""Runs a tree on BT.CPP (behaviortreepy) with its own FileLogger2, for
tests/replay_logs.rs: `moa-console replay` must read back what it recorded.

stdin: {"actions": [ids], "conditions": [ids], "xml", "scripts": {uid: [S|F|R..]}, "ticks",
        "btlog": where FileLogger2 writes, "db3": where the same transitions go in
        SqliteLogger's schema}
stdout: {"transitions": [[uid, status]], "offsets_us": [..], "first_us": t}

behaviortreepy 0.1.4 binds FileLogger2 but not SqliteLogger, so the .db3 is written
here with sqlite3 in the tables BT.CPP's SqliteLogger creates (bt_sqlite_logger.cpp,
4.x), holding the transitions FileLogger2 recorded, at their absolute times.
"""
import gc
import sqlite3
import struct
import time

import behaviortreepy as bt

from driver import S, load_case, serve

SCHEMA = [
    "CREATE TABLE IF NOT EXISTS Transitions (timestamp  INTEGER PRIMARY KEY NOT NULL, "
    "session_id INTEGER NOT NULL, node_uid   INTEGER NOT NULL, duration   INTEGER, "
    "state      INTEGER NOT NULL,extra_data VARCHAR );",
    "CREATE TABLE IF NOT EXISTS Nodes (session_id INTEGER NOT NULL, fullpath   VARCHAR, "
    "node_uid   INTEGER NOT NULL );",
    "CREATE TABLE IF NOT EXISTS Definitions (session_id INTEGER PRIMARY KEY AUTOINCREMENT, "
    "date       TEXT NOT NULL,xml_tree   TEXT NOT NULL);",
]


def read_btlog(path):
    d = open(path, "rb").read()
    assert d[:19] == b"BTCPP4-FileLogger2\x01", d[:19]
    (n,) = struct.unpack_from("<I", d, 19)
    xml = d[23:23 + n].decode()
    (first,) = struct.unpack_from("<Q", d, 23 + n)
    rest = d[31 + n:]
    recs = []
    for k in range(0, len(rest) - len(rest) % 9, 9):
        t = int.from_bytes(rest[k:k + 6], "little")
        uid, status = struct.unpack_from("<HB", rest, k + 6)
        recs.append((t, uid, status))
    return xml, first, recs


def write_db3(path, xml, first, recs):
    db = sqlite3.connect(path)
    for sql in SCHEMA:
        db.execute(sql)
    db.execute("INSERT into Definitions (date, xml_tree) VALUES (datetime('now','localtime'),?);", (xml,))
    (session,) = db.execute("SELECT MAX(session_id) FROM Definitions LIMIT 1;").fetchone()
    last = None
    for t, uid, status in recs:
        ts = first + t
        ts = ts if last is None or ts > last else last + 1  # a primary key: strictly increasing
        last = ts
        db.execute("INSERT INTO Transitions VALUES (?, ?, ?, ?, ?, ?)", (ts, session, uid, 0, status, ""))
    db.commit()
    db.close()


def run(req):
    tree = load_case(req, req["actions"], req["conditions"], [])
    logger = bt.FileLogger(tree, req["btlog"])
    for _ in range(req["ticks"]):
        status = tree.tick_exactly_once()
        if status in (S.SUCCESS, S.FAILURE):
            break
        time.sleep(0.002)
    time.sleep(0.1)  # its writer thread wakes every 10 ms
    logger.flush()
    del logger
    gc.collect()
    xml, first, recs = read_btlog(req["btlog"])
    write_db3(req["db3"], xml, first, recs)
    return {"version": bt.__version__, "first_us": first,
            "transitions": [[u, s] for _, u, s in recs], "offsets_us": [t for t, _, _ in recs]}


if __name__ == "__main__":
    serve(run)
