"""A BehaviorTree.CPP executor for tests/attach_btcpp.rs to attach to: behaviortreepy
runs a tree (Nav2's navigators, their custom controls and decorators stood in by
Sequence and ForceSuccess, their leaves scripted) with BT.CPP's own Groot2Publisher
and FileLogger2, ticking on a thread of its own so a breakpoint can hold it.

argv: PORT BTLOG TREE.xml MODEL.xml [LEAF=SCRIPT ...]
      SCRIPT is a string of S, F, R (one a tick; the last repeats), or "wait":
      RUNNING until the "release" command.
The root blackboard holds "goal" (a string) and "number_recoveries" (an int).
The tick count is also written to BTLOG.ticks after each tick: a breakpoint holds the
ticking thread inside BT.CPP with Python's lock taken, so no command is read then.
stdin: one command a line: "go" (start ticking), "ticks" (prints {"ticks", "status"}),
       "release", "flush" (the log written out), "quit".
stdout: {"ready": PORT} once the publisher is up, {"waiting": ID} when a "wait" leaf
        first runs, {"done": STATUS} when the root completes, one JSON line each.
"""
import json
import os
import sys
import threading
import time
import xml.etree.ElementTree as ET

import behaviortreepy as bt

S = bt.NodeStatus
CODE = {"S": S.SUCCESS, "F": S.FAILURE, "R": S.RUNNING}
NAME = {S.SUCCESS: "SUCCESS", S.FAILURE: "FAILURE", S.RUNNING: "RUNNING", S.IDLE: "IDLE"}
LOCK = threading.Lock()


def say(obj):
    with LOCK:
        sys.stdout.write(json.dumps(obj) + "\n")
        sys.stdout.flush()


def stand_in(tree_path, model_path):
    """The tree's XML with Nav2's custom nodes stood in; the leaf kinds by ID."""
    kinds = {}
    for e in ET.parse(model_path).getroot().iter():
        if e.get("ID") and e.tag in ("Action", "Condition", "Control", "Decorator"):
            kinds[e.get("ID")] = e.tag
    root = ET.parse(tree_path).getroot()
    leaves = {}
    for e in root.iter():
        kind = kinds.get(e.tag)
        if kind is None:
            continue
        keep = {k: v for k, v in e.attrib.items() if k == "name"}
        if kind == "Control":
            e.tag = "Sequence"
        elif kind == "Decorator":
            e.tag = "ForceSuccess"
        else:
            leaves[e.tag] = kind
        e.attrib.clear()
        e.attrib.update(keep)
    return ET.tostring(root, encoding="unicode"), leaves


def main():
    port, btlog, tree_path, model_path = int(sys.argv[1]), sys.argv[2], sys.argv[3], sys.argv[4]
    scripts = dict(a.split("=", 1) for a in sys.argv[5:])
    xml, leaves = stand_in(tree_path, model_path)
    released = threading.Event()
    calls = {}

    def play(node, leaf):
        script = scripts.get(leaf, "S")
        if script == "wait":
            if not released.is_set():
                if calls.get(leaf, 0) == 0:
                    say({"waiting": leaf})
                calls[leaf] = calls.get(leaf, 0) + 1
                return S.RUNNING
            return S.SUCCESS
        n = calls.get(leaf, 0)
        calls[leaf] = n + 1
        return CODE[script[min(n, len(script) - 1)]]

    factory = bt.BehaviorTreeFactory()
    for leaf, kind in leaves.items():
        if kind == "Condition":
            factory.register_simple_condition(leaf, lambda n, leaf=leaf: play(n, leaf))
        else:
            factory.register_simple_stateful_action(
                leaf, lambda n, leaf=leaf: play(n, leaf), lambda n, leaf=leaf: play(n, leaf), lambda n: None)
    tree = factory.create_tree_from_text(xml)
    # What Nav2's navigator puts on the blackboard before it ticks (the stood-in
    # leaves have no ports): the goal, and a counter.
    board = tree.root_blackboard()
    board.set_string("goal", "map 3.0 1.5 0.0")
    board.set_int("number_recoveries", 0)
    publisher = bt.Groot2Publisher(tree, port)
    logger = bt.FileLogger(tree, btlog)
    state = {"ticks": 0, "status": "IDLE"}
    go, stop = threading.Event(), threading.Event()

    def ticker():
        go.wait()
        while not stop.is_set():
            status = tree.tick_exactly_once()
            state["ticks"] += 1
            with open(btlog + ".ticks.part", "w") as f:
                f.write(str(state["ticks"]))
            os.replace(btlog + ".ticks.part", btlog + ".ticks")
            state["status"] = NAME.get(status, str(status))
            if status in (S.SUCCESS, S.FAILURE):
                time.sleep(0.05)
                logger.flush()
                say({"done": state["status"]})
                return
            time.sleep(0.02)

    thread = threading.Thread(target=ticker, daemon=True)
    thread.start()
    say({"ready": port})
    for line in sys.stdin:
        cmd = line.strip()
        if cmd == "go":
            go.set()
        elif cmd == "ticks":
            say({"ticks": state["ticks"], "status": state["status"]})
        elif cmd == "release":
            released.set()
        elif cmd == "flush":
            time.sleep(0.05)
            logger.flush()
            say({"flushed": True})
        elif cmd == "quit":
            break
    stop.set()
    del publisher
    logger.flush()


if __name__ == "__main__":
    main()
