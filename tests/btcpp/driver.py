"""Runs generated cases on the real BehaviorTree.CPP (via behaviortreepy) and prints
their leaf-call traces as JSON, for tests/btcpp_differential.rs.

stdin: {"actions": [ids], "conditions": [ids], "cases": [{"xml", "scripts": {uid: [S|F|R..]}, "ticks"}]}
  a case may name its own "actions" and "conditions", and a "path" to load instead of "xml"
stdout: {"version": ..., "results": [{"ticks": [{"calls": [[op, uid, status]], "root": S}], "error": str|null,
         "blackboard": {key: string|null} when the case asks for it ("blackboard": true)}]}
Each leaf instance (by uid) plays its script; the last value repeats.
"""
import json
import os
import sys

import behaviortreepy as bt

S = bt.NodeStatus
CODE = {"S": S.SUCCESS, "F": S.FAILURE, "R": S.RUNNING}
NAME = {S.SUCCESS: "SUCCESS", S.FAILURE: "FAILURE", S.RUNNING: "RUNNING", S.IDLE: "IDLE", S.SKIPPED: "SKIPPED"}


def load_case(spec, actions, conditions, log):
    """The case's tree on BT.CPP, each leaf playing its script into `log`."""
    scripts = {int(k): v for k, v in spec["scripts"].items()}
    calls_made = {}

    def play(node, op):
        uid = node.uid()
        script = scripts.get(uid, ["S"])
        n = calls_made.get(uid, 0)
        calls_made[uid] = n + 1
        status = CODE[script[min(n, len(script) - 1)]]
        log.append([op, uid, NAME[status]])
        return status

    def halted(node):
        log.append(["halt", node.uid(), None])

    actions = spec.get("actions", actions)
    conditions = spec.get("conditions", conditions)
    factory = bt.BehaviorTreeFactory()
    for a in actions:
        factory.register_simple_stateful_action(a, lambda n: play(n, "start"), lambda n: play(n, "tick"), halted)
    for c in conditions:
        factory.register_simple_condition(c, lambda n: play(n, "start"))
    if spec.get("path"):
        return factory.create_tree_from_file(spec["path"])
    return factory.create_tree_from_text(spec["xml"])


def run_case(spec, actions, conditions):
    log = []
    out = {"ticks": [], "error": None}
    try:
        tree = load_case(spec, actions, conditions, log)
    except Exception as e:  # noqa: BLE001 - reported to the Rust side
        out["error"] = "load: %s" % e
        return out
    for _ in range(spec["ticks"]):
        log.clear()
        try:
            status = tree.tick_exactly_once()
        except Exception as e:  # noqa: BLE001
            out["ticks"].append({"calls": list(log), "root": None})
            out["error"] = "tick: %s" % e
            break
        out["ticks"].append({"calls": list(log), "root": NAME[status]})
        if status in (S.SUCCESS, S.FAILURE):
            break
    if spec.get("blackboard"):
        out["blackboard"] = root_entries(tree.root_blackboard())
    return out


def root_entries(bb):
    """Every root entry as BT.CPP converts it to a string; an empty entry is null."""
    entries = {}
    for key in bb.get_keys():
        try:
            entries[key] = bb.get_string(key)
        except Exception:  # noqa: BLE001 - BT.CPP throws for an entry with no value
            entries[key] = None
    return entries


def serve(run):
    """Reads the request, runs `run(request)` with C's stdout sent to stderr (BT.CPP
    writes its warnings there), prints its result as JSON."""
    req = json.load(sys.stdin)
    sys.stdout.flush()
    saved = os.dup(1)
    os.dup2(2, 1)
    try:
        out = run(req)
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)
    json.dump(out, sys.stdout)


def main():
    serve(lambda req: {"version": bt.__version__,
                       "results": [run_case(c, req["actions"], req["conditions"]) for c in req["cases"]]})


if __name__ == "__main__":
    main()
