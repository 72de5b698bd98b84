"""The anchor of docs/benchmarks.md: the same trees on the real BehaviorTree.CPP
(behaviortreepy, its bundled release build), CPU time per load and per tick.

Run by `make bench` with the test venv's Python; prints one JSON object.
Leaves are the built-in AlwaysSuccess (C++), so no Python runs inside a tick.
"""
import json
import statistics
import time

import behaviortreepy as bt


def flat(n, leaf="<AlwaysSuccess/>"):
    return ('<root BTCPP_format="4"><BehaviorTree ID="Main"><Sequence>\n'
            + (leaf + "\n") * n + "</Sequence></BehaviorTree></root>\n")


CUSTOM = '<Action ID="PutOneStrawberryInBlender" name="put"/>'



def nested():
    inner = "<Sequence>\n" + "<AlwaysSuccess/>\n" * 100 + "</Sequence>\n"
    mid = "<Sequence>\n" + inner * 10 + "</Sequence>\n"
    return ('<root BTCPP_format="4"><BehaviorTree ID="Main"><Sequence>\n' + mid * 10
            + "</Sequence></BehaviorTree></root>\n")


def scripted():
    """docs/benchmarks.md's scripted shape: 999 leaves with a _skipIf, every tenth a Script."""
    leaves = []
    for k in range(999):
        if k % 10 == 9:
            leaves.append('<Script code="m := n * 2 + 1" _skipIf="n &gt; 5"/>')
        else:
            leaves.append('<AlwaysSuccess _skipIf="n &gt; 5"/>')
    return ('<root BTCPP_format="4"><BehaviorTree ID="Main"><Sequence>\n'
            + "\n".join(leaves) + "\n</Sequence></BehaviorTree></root>\n")


def cpu(fn, reps):
    samples = []
    for _ in range(reps):
        t0 = time.process_time_ns()
        fn()
        samples.append(time.process_time_ns() - t0)
    return statistics.median(samples) / 1e3  # microseconds


def main():
    factory = bt.BehaviorTreeFactory()
    # A registered custom action; loading never calls into Python.
    factory.register_simple_action("PutOneStrawberryInBlender", lambda node: bt.NodeStatus.SUCCESS)
    out = {"behaviortreepy": bt.__version__}
    for name, xml in [("flat_10000", flat(10000)), ("nested_10x10x100", nested()),
                      ("flat_10000_custom_leaves", flat(10000, CUSTOM))]:
        out["load_" + name + "_us"] = cpu(lambda: factory.create_tree_from_text(xml), 30)
    tree = factory.create_tree_from_text(flat(10000))
    assert tree.tick_exactly_once() == bt.NodeStatus.SUCCESS
    # One tick per sample is below process_time's resolution on some kernels: time 100.
    out["tick_flat_10000_us"] = cpu(lambda: [tree.tick_exactly_once() for _ in range(100)], 30) / 100
    xml = scripted()
    out["load_scripted_1000_us"] = cpu(lambda: factory.create_tree_from_text(xml), 30)
    tree = factory.create_tree_from_text(xml)
    tree.root_blackboard().set_int("n", 1)
    assert tree.tick_exactly_once() == bt.NodeStatus.SUCCESS
    out["tick_scripted_1000_us"] = cpu(lambda: [tree.tick_exactly_once() for _ in range(100)], 30) / 100
    print(json.dumps(out))


if __name__ == "__main__":
    main()
