"""The anchor of docs/benchmarks.md: the same trees on the real BehaviorTree.CPP
(behaviortreepy, its bundled release build), CPU time per load and per tick.

Run by `make bench` with the test venv's Python; prints one JSON object.
Leaves are the built-in AlwaysSuccess (C++), so no Python runs inside a tick.
"""
import json
import statistics
import subprocess
import sys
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


# The large loads: 100,000 and 990,000 leaves (ours refuses more than 1,000,000
# expanded nodes), CPU time in process, and the peak memory of one load.
LARGE = (100_000, 990_000)


def status_kib(field):
    """A field of /proc/self/status (VmRSS, VmHWM) in KiB."""
    with open("/proc/self/status") as f:
        return next(int(line.split()[1]) for line in f if line.startswith(field + ":"))


def peak_growth_kib(n):
    """Peak RSS growth of one load of `n` flat leaves in a fresh interpreter,
    in KiB: the peak is reset (/proc/self/clear_refs) once the XML is built,
    so only the load's own memory counts. `bt_scaling mem` measures ours alike."""
    code = (
        "import sys; sys.path.insert(0, %r)\n"
        "import behaviortreepy as bt\n"
        "from btcpp_anchor import flat, status_kib\n"
        "f = bt.BehaviorTreeFactory(); xml = flat(%d)\n"
        "open('/proc/self/clear_refs', 'w').write('5')\n"
        "before = status_kib('VmRSS')\n"
        "t = f.create_tree_from_text(xml)\n"
        "print(status_kib('VmHWM') - before)\n"
    ) % (sys.path[0], n)
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True)
    return int(out.stdout.split()[-1])


def large(out, factory):
    for n in LARGE:
        xml = flat(n)
        reps = 5 if n <= 100_000 else 3
        out[f"load_flat_{n}_us"] = cpu(lambda: factory.create_tree_from_text(xml), reps)
        # Nodes: the leaves and their Sequence (as ours counts them).
        out[f"peak_bytes_per_node_flat_{n}"] = peak_growth_kib(n) * 1024 / (n + 1)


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
    # Three runs of 30 samples: issue 42 holds ours to BT.CPP's fastest run.
    runs = [cpu(lambda: [tree.tick_exactly_once() for _ in range(100)], 30) / 100 for _ in range(3)]
    out["tick_scripted_1000_us"] = statistics.median(runs)
    out["tick_scripted_1000_fastest_us"] = min(runs)
    large(out, factory)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
