"""The tree core's targets (docs/benchmarks.md, issue 42), checked on one run.

`make bench-bt` runs BT_ROUNDS rounds, each criterion's `console/benches/bt.rs`
(saved as baseline `roundN`) and right after it the BT.CPP anchor
(`btcpp_anchor.py`, its JSON in PREFIX-N.json), then this script. Each side is
read as its fastest median of the rounds (a shared machine's slow minutes come
and go, and the rounds interleave the two sides), each row printed beside
BT.CPP's with its ratio and the spread of the rounds' own ratios, and the
script exits 1 when a row misses its target by more than 20 %.

With a last argument, the JSON lines of `bt_scaling mem flat N`, it also
prints the peak memory per node of one large load, ours beside BT.CPP's.

Standard library only:
`python3 bt_ratios.py --rounds N PREFIX [CRITERION_DIR [MEM.jsonl]]`, or, for
one run, `python3 bt_ratios.py ANCHOR.json [CRITERION_DIR [MEM.jsonl]]`
(criterion's latest run, `new`).
"""
import json
import os
import sys

# (row, our criterion benchmark, BT.CPP's anchor key or None, target, what the
# ratio is). A "speedup" ratio is BT.CPP's time over ours (target: at least);
# a "ratio" one is ours over another of ours (target: at most).
ROWS = [
    ("load+validate+build, flat 10,000 AlwaysSuccess",
     "load_validate_build/flat_10000_AlwaysSuccess", "load_flat_10000_us", 10.0),
    ("load+validate+build, nested 10x10x100",
     "load_validate_build/nested_10x10x100_AlwaysSuccess", "load_nested_10x10x100_us", 10.0),
    ("load+validate+build, flat 10,000 custom leaves",
     "load_validate_build/flat_10000_custom_leaves", "load_flat_10000_custom_leaves_us", 5.0),
    ("load+validate+build, scripted 1,000",
     "load_validate_build/scripted_1000", "load_scripted_1000_us", 10.0),
    ("load+validate+build, flat 100,000 (in process)",
     "load_large/flat_100000_AlwaysSuccess", "load_flat_100000_us", 10.0),
    ("load+validate+build, flat 990,000 (in process)",
     "load_large/flat_990000_AlwaysSuccess", "load_flat_990000_us", 10.0),
    ("tick, flat 10,000, events on",
     "tick/flat_10000_AlwaysSuccess_events_on", "tick_flat_10000_us", 20.0),
    ("tick, flat 10,000, events off",
     "tick/flat_10000_AlwaysSuccess_events_off", "tick_flat_10000_us", 25.0),
    # Issue 42: the scripted tick with events on, against BT.CPP's fastest of
    # three runs (its median run beside it, and ours with events off, untargeted).
    ("tick, scripted 1,000, events on (BT.CPP fastest of 3)",
     "tick/scripted_1000_events_on", "tick_scripted_1000_fastest_us", 10.0),
    ("tick, scripted 1,000, events on",
     "tick/scripted_1000_events_on", "tick_scripted_1000_us", None),
    ("tick, scripted 1,000, events off",
     "tick/scripted_1000_events_off", "tick_scripted_1000_us", None),
]
# Custom (trait-object) leaves against built-in ones, both ours, events on.
CUSTOM = ("tick, custom leaves / built-in (ours)",
          "tick/flat_10000_custom_leaves_events_on",
          "tick/flat_10000_AlwaysSuccess_events_on", 1.5)
SLACK = 0.2


def median_us(root, bench, baseline="new"):
    path = os.path.join(root, bench, baseline, "estimates.json")
    with open(path) as f:
        return json.load(f)["median"]["point_estimate"] / 1e3


class Rounds:
    """Each round's anchor JSON and criterion baseline; a side's value is its
    fastest of the rounds."""

    def __init__(self, anchors, root, baselines):
        self.anchors, self.root, self.baselines = anchors, root, baselines

    def ours(self, bench):
        return [median_us(self.root, bench, b) for b in self.baselines]

    def theirs(self, key):
        return [a[key] for a in self.anchors]


def spread(ratios, digits=1):
    lo, hi = min(ratios), max(ratios)
    return f"{lo:.{digits}f}" if len(ratios) == 1 else f"{lo:.{digits}f}-{hi:.{digits}f}"


def fmt_us(us):
    return f"{us / 1e3:,.2f} ms" if us >= 1e3 else f"{us:,.1f} µs"


def memory(anchor, path):
    """Peak RSS growth of one load per node, both sides (no target)."""
    print(f"\n{'peak memory of one load, per node':<54} {'BT.CPP':>11} {'ours':>11} {'ratio':>8}")
    with open(path) as f:
        rows = [json.loads(line) for line in f if line.strip()]
    for r in rows:
        n = r["nodes"] - 1
        theirs = anchor.get(f"peak_bytes_per_node_flat_{n}")
        ours = r["peak_bytes_per_node"]
        ratio = f"{theirs / ours:>7.1f}x" if theirs and ours > 0 else f"{'-':>8}"
        shown = f"{theirs:,.0f} B" if theirs else "-"
        print(f"{'flat ' + format(n, ',') + ' leaves':<54} {shown:>11} {ours:>9,.0f} B {ratio}")


def parse_args(argv):
    if argv and argv[0] == "--rounds":
        n, prefix, rest = int(argv[1]), argv[2], argv[3:]
        anchors = []
        for r in range(1, n + 1):
            with open(f"{prefix}-{r}.json") as f:
                anchors.append(json.load(f))
        baselines = [f"round{r}" for r in range(1, n + 1)]
    else:
        prefix, rest = argv[0], argv[1:]
        with open(prefix) as f:
            anchors = [json.load(f)]
        baselines = ["new"]
    root = rest[0] if rest else "target/criterion"
    mem = rest[1] if len(rest) > 1 else None
    return Rounds(anchors, root, baselines), mem


def main():
    rounds, mem = parse_args(sys.argv[1:])
    anchor = rounds.anchors[0]
    n = len(rounds.baselines)
    how = "one run" if n == 1 else f"each side's fastest median of {n} interleaved rounds"
    print(f"\nBT.CPP (behaviortreepy {anchor.get('behaviortreepy', '?')}) against moa-console,"
          f" {how}; criterion medians, BT.CPP medians of CPU time")
    head = (f"{'row':<54} {'BT.CPP':>11} {'ours':>11} {'ratio':>8} {'target':>8}"
            f" {'rounds':>11}  verdict")
    print(head)
    print("-" * len(head))
    failed = []
    for name, bench, key, target in ROWS:
        ours_r, theirs_r = rounds.ours(bench), rounds.theirs(key)
        ours, theirs = min(ours_r), min(theirs_r)
        ratio = theirs / ours
        each = spread([t / o for t, o in zip(theirs_r, ours_r)])
        if target is None:
            verdict, tgt = "(no target)", "-"
        else:
            tgt = f">={target:g}x"
            if ratio >= target:
                verdict = "met"
            elif ratio >= target * (1 - SLACK):
                verdict = "NOT MET (within 20%)"
            else:
                verdict = "NOT MET, FAIL"
                failed.append(name)
        print(f"{name:<54} {fmt_us(theirs):>11} {fmt_us(ours):>11} {ratio:>7.1f}x {tgt:>8}"
              f" {each:>10}x  {verdict}")
    name, custom, builtin, target = CUSTOM
    c_r, b_r = rounds.ours(custom), rounds.ours(builtin)
    c, b = min(c_r), min(b_r)
    ratio = c / b
    each = spread([x / y for x, y in zip(c_r, b_r)], 2)
    if ratio <= target:
        verdict = "met"
    elif ratio <= target * (1 + SLACK):
        verdict = "NOT MET (within 20%)"
    else:
        verdict = "NOT MET, FAIL"
        failed.append(name)
    print(f"{name:<54} {fmt_us(b):>11} {fmt_us(c):>11} {ratio:>7.2f}x"
          f" {'<=' + format(target, 'g') + 'x':>8} {each:>10}x  {verdict}")
    if mem:
        memory(anchor, mem)
    if failed:
        print(f"\n{len(failed)} row(s) more than 20% short of target: " + "; ".join(failed))
        sys.exit(1)
    print("\nevery row within 20% of its target")


if __name__ == "__main__":
    main()
