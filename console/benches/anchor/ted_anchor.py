"""The anchor of docs/benchmarks.md for tree edit distance: Python's zss
(Zhang-Shasha) and apted on the very pair of random 1,000-node trees that
`cargo bench --bench ted` wrote to target/bench-ted-trees.txt; CPU seconds and
the distances (which must equal ours, printed on the file's third line).

Run by `make bench-ted-anchor` with the test venv's Python; takes several minutes.
"""
import json
import os
import sys
import time

sys.setrecursionlimit(100000)
sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "..", "tests", "ted"))
from driver import parse, to_apted, to_zss  # noqa: E402

import zss  # noqa: E402
from apted import APTED  # noqa: E402


def cpu(fn):
    t0 = time.process_time()
    r = fn()
    return r, time.process_time() - t0


def main():
    path = sys.argv[1] if len(sys.argv) > 1 else "target/bench-ted-trees.txt"
    a, b, ours = open(path).read().split("\n")[:3]
    ta, tb = parse(a), parse(b)
    d_apted, s_apted = cpu(lambda: APTED(to_apted(ta), to_apted(tb)).compute_edit_distance())
    d_zss, s_zss = cpu(lambda: zss.simple_distance(to_zss(ta), to_zss(tb)))
    print(json.dumps({"ours": int(ours), "apted_py": int(d_apted), "apted_py_s": s_apted,
                      "zss": int(d_zss), "zss_s": s_zss}))


if __name__ == "__main__":
    main()
