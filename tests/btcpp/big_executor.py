"""A BehaviorTree.CPP executor of a large tree for tests/benches/attach_cpu.rs to
attach to: behaviortreepy ticks a tree of about N nodes (a Sequence of Sequences
of ten scripted actions each) at 50 Hz with BT.CPP's own Groot2Publisher, over
and over: each action is RUNNING for a few ticks (1-4, by its place), then
SUCCESS, so statuses keep changing as a working robot's do.

argv: PORT NODES
stdout: {"ready": PORT, "nodes": N} once the publisher is up.
stdin: closing it (or "quit") stops the executor.
"""
import json
import sys
import threading
import time

import behaviortreepy as bt

S = bt.NodeStatus


def main():
    port, want = int(sys.argv[1]), int(sys.argv[2])
    groups = max(1, -(-(want - 1) // 11))
    parts = ['<root BTCPP_format="4" main_tree_to_execute="Big"><BehaviorTree ID="Big">',
             '<Sequence name="all">']
    for g in range(groups):
        parts.append(f'<Sequence name="group{g}">')
        parts.extend(f'<Work name="w{g}_{k}"/>' for k in range(10))
        parts.append("</Sequence>")
    parts.append("</Sequence></BehaviorTree></root>")
    left = {}

    def start(node):
        name = node.name()
        n = sum(map(ord, name)) % 4
        left[name] = n
        return S.RUNNING if n else S.SUCCESS

    def running(node):
        name = node.name()
        left[name] = left.get(name, 1) - 1
        return S.RUNNING if left[name] > 0 else S.SUCCESS

    factory = bt.BehaviorTreeFactory()
    factory.register_simple_stateful_action("Work", start, running, lambda n: None)
    tree = factory.create_tree_from_text("".join(parts))
    publisher = bt.Groot2Publisher(tree, port)
    stop = threading.Event()

    def ticker():
        while not stop.is_set():
            tree.tick_once()
            time.sleep(0.02)

    thread = threading.Thread(target=ticker, daemon=True)
    thread.start()
    sys.stdout.write(json.dumps({"ready": port, "nodes": 1 + groups * 11}) + "\n")
    sys.stdout.flush()
    for line in sys.stdin:
        if line.strip() == "quit":
            break
    stop.set()
    thread.join()
    del publisher


if __name__ == "__main__":
    main()
