"""Tree edit distances from Python's `zss` (Zhang-Shasha) and `apted` for the pairs
given on stdin, for tests/ted_reference.rs.

stdin: {"pairs": [[bracket_a, bracket_b], ...]}   stdout: {"zss": [...], "apted": [...]}
Bracket notation: {label{child}...}; `\\` escapes a brace or backslash in a label.
"""
import json
import sys

import zss
from apted import APTED
from apted.helpers import Tree


def parse(s):
    """Bracket notation to (label, children), honouring backslash escapes."""
    pos = 0

    def node():
        nonlocal pos
        assert s[pos] == "{"
        pos += 1
        label = []
        while s[pos] not in "{}":
            if s[pos] == "\\":
                pos += 1
            label.append(s[pos])
            pos += 1
        kids = []
        while s[pos] == "{":
            kids.append(node())
        assert s[pos] == "}"
        pos += 1
        return ("".join(label), kids)

    return node()


def to_zss(t):
    n = zss.Node(t[0])
    for k in t[1]:
        n.addkid(to_zss(k))
    return n


def to_apted(t):
    return Tree(t[0], *[to_apted(k) for k in t[1]])


def main():
    req = json.load(sys.stdin)
    out = {"zss": [], "apted": []}
    for a, b in req["pairs"]:
        ta, tb = parse(a), parse(b)
        out["zss"].append(int(zss.simple_distance(to_zss(ta), to_zss(tb))))
        out["apted"].append(int(APTED(to_apted(ta), to_apted(tb)).compute_edit_distance()))
    json.dump(out, sys.stdout)


if __name__ == "__main__":
    main()
