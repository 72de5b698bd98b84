//! Seeded random trees that use BT.CPP's scripting: `Script`, `ScriptCondition`,
//! `SetBlackboard`, `UnsetBlackboard`, `Precondition`, the entry-updated nodes and
//! pre/post conditions on any node, over a few integer and string variables.
//!
//! Expressions are fully parenthesised, with no trailing `;` and no chained
//! assignment: there BT.CPP 4.8.2 (the executable reference) and 4.10 (whose
//! grammar the engine follows) agree. Where they differ is covered by the unit
//! tests of `bt::script`, checked against 4.10's own test suite.

use super::{Case, ACTIONS, CONDITIONS};
use rand::rngs::StdRng;
use rand::Rng;
use std::collections::BTreeMap;
use std::fmt::Write;

struct Gen<'r> {
    rng: &'r mut StdRng,
    uid: u32,
    scripts: BTreeMap<u32, Vec<String>>,
    xml: String,
    /// Also the cases BT.CPP refuses when it creates the tree (a node without a
    /// port its constructor reads, a Loop queue its type cannot convert) and an
    /// entry `n` that a typed port (`Repeat num_cycles="{n}"`) may declare.
    extras: bool,
    /// `n` is set (by a SetBlackboard string) and read.
    typed_n: bool,
}

const INTS: &[&str] = &["a", "b"];

/// `&`, `<`, `>` and `'` as XML attribute text.
fn attr(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('\'', "&apos;")
}

impl Gen<'_> {
    fn pick<'a>(&mut self, of: &[&'a str]) -> &'a str {
        of[self.rng.gen_range(0..of.len())]
    }

    /// A number-valued expression.
    fn number(&mut self, depth: u32) -> String {
        if depth == 0 || self.rng.gen_bool(0.4) {
            if self.typed_n && self.rng.gen_bool(0.25) {
                return "n".to_string();
            }
            return match self.rng.gen_range(0..5) {
                0 => self.rng.gen_range(0..5).to_string(),
                1 => format!("{}.5", self.rng.gen_range(0..3)),
                _ => self.pick(INTS).to_string(),
            };
        }
        let op = self.pick(&["+", "-", "*", "+", "-", "|", "&"]);
        let (l, r) = (self.number(depth - 1), self.number(depth - 1));
        format!("({l} {op} {r})")
    }

    /// A bool-valued expression.
    fn boolean(&mut self, depth: u32) -> String {
        match self.rng.gen_range(0..10) {
            0 => self.pick(&["true", "false"]).to_string(),
            1 if depth > 0 => {
                let op = self.pick(&["&&", "||"]);
                format!(
                    "({} {op} {})",
                    self.boolean(depth - 1),
                    self.boolean(depth - 1)
                )
            }
            2 if depth > 0 => format!("!{}", self.boolean(depth - 1)),
            3 => format!("(s == '{}')", self.pick(&["x", "xy", "y"])),
            _ => {
                let op = self.pick(&["<", ">", "==", "!=", "<=", ">="]);
                format!("({} {op} {})", self.number(1), self.number(1))
            }
        }
    }

    /// One statement that writes.
    fn assignment(&mut self) -> String {
        if self.typed_n && self.rng.gen_bool(0.15) {
            // A string through the entry's converter when a port typed it.
            return match self.rng.gen_range(0..3) {
                0 => format!("n = '{}'", self.pick(&["3", "1", "2x", "x"])),
                1 => format!("n = {}", self.rng.gen_range(0..4)),
                _ => format!("n := '{}'", self.rng.gen_range(0..4)),
            };
        }
        let v = self.pick(INTS);
        match self.rng.gen_range(0..8) {
            0 => format!("{v} += 1"),
            1 => format!("{v} -= 1"),
            2 => format!("{v} = {}", self.number(2)),
            3 => format!("s = (s .. '{}')", self.pick(&["x", "y"])),
            4 => format!("s = '{}'", self.pick(&["x", "xy", "y"])),
            // A comparison, not `true`: BT.CPP 4.8.2 stores a bool literal as a
            // bool ("1"), 4.10 as a real ("1.000000"), which the engine follows.
            5 => format!(
                "c := ({} {} {})",
                self.number(1),
                self.pick(&["<", "==", ">="]),
                self.number(1)
            ),
            6 => format!("{v} = ({} ? 1 : 2)", self.boolean(1)),
            _ => format!("{v} := {}", self.rng.gen_range(0..4)),
        }
    }

    fn code(&mut self) -> String {
        let n = self.rng.gen_range(1..=2);
        (0..n)
            .map(|_| self.assignment())
            .collect::<Vec<_>>()
            .join("; ")
    }

    /// Pre/post-condition attributes for one node, mostly none.
    fn conditions(&mut self) -> String {
        let mut out = String::new();
        if self.rng.gen_bool(0.6) {
            return out;
        }
        for (key, pre) in [
            ("_skipIf", true),
            ("_failureIf", true),
            ("_successIf", true),
            ("_while", true),
            ("_onSuccess", false),
            ("_onFailure", false),
            ("_post", false),
            ("_onHalted", false),
        ] {
            if self.rng.gen_bool(0.2) {
                // BT.CPP halts the tree again when it is destroyed, and a script that
                // throws there aborts the process: `_onHalted` only appends to s.
                let s = match (pre, key) {
                    (true, _) => self.boolean(1),
                    // A node refused when the tree is created halts the nodes made
                    // before it as they are destroyed: there `s` may not exist yet.
                    (false, "_onHalted") if self.extras => "h := 1".to_string(),
                    (false, "_onHalted") => format!("s = (s .. '{}')", self.pick(&["h", "x"])),
                    (false, _) => self.code(),
                };
                let _ = write!(out, " {key}=\"{}\"", attr(&s));
            }
        }
        out
    }

    /// A leaf BT.CPP refuses (or throws for when ticked) for a port its
    /// constructor reads: missing, empty or only spaces.
    fn refused_leaf(&mut self) -> Option<String> {
        if !self.extras || !self.rng.gen_bool(0.04) {
            return None;
        }
        Some(
            self.pick(&[
                "<Script/>",
                "<ScriptCondition/>",
                "<Script code=\" \"/>",
                "<ScriptCondition code=\"\"/>",
                "<WasEntryUpdated/>",
                "<WasEntryUpdated entry=\"\"/>",
                "<WasEntryUpdated name=\"seen\"/>",
            ])
            .to_string(),
        )
    }

    fn leaf(&mut self, pad: &str, uid: u32) {
        if let Some(line) = self.refused_leaf() {
            let _ = writeln!(self.xml, "{pad}{line}");
            return;
        }
        let cond = self.conditions();
        let line = match self.rng.gen_range(0..20) {
            0..=5 => {
                let id = self.pick(ACTIONS);
                let script = self.statuses(false);
                self.scripts.insert(uid, script);
                format!("<{id}{cond}/>")
            }
            6..=8 => {
                let id = self.pick(CONDITIONS);
                let script = self.statuses(true);
                self.scripts.insert(uid, script);
                format!("<{id}{cond}/>")
            }
            9..=11 => format!("<Script code=\"{}\"{cond}/>", attr(&self.code())),
            12..=14 => format!(
                "<ScriptCondition code=\"{}\"{cond}/>",
                attr(&self.boolean(2))
            ),
            15 => {
                let value = if self.rng.gen_bool(0.5) {
                    format!("{{{}}}", self.pick(INTS))
                } else {
                    self.rng.gen_range(0..9).to_string()
                };
                let key = if self.typed_n && self.rng.gen_bool(0.3) {
                    "n"
                } else {
                    self.pick(&["a", "b", "d", "e"])
                };
                format!("<SetBlackboard value=\"{value}\" output_key=\"{key}\"{cond}/>")
            }
            16 => format!(
                "<UnsetBlackboard key=\"{}\"{cond}/>",
                self.pick(&["d", "e"])
            ),
            17 => format!(
                "<WasEntryUpdated entry=\"{}\"{cond}/>",
                self.pick(&["a", "b", "s"])
            ),
            18 => format!("<AlwaysSuccess{cond}/>"),
            _ => format!("<AlwaysFailure{cond}/>"),
        };
        let _ = writeln!(self.xml, "{pad}{line}");
    }

    fn statuses(&mut self, condition: bool) -> Vec<String> {
        let len = self.rng.gen_range(1..=3);
        (0..len)
            .map(|_| {
                let r = self.rng.gen_range(0..10);
                match (condition, r) {
                    (true, 0..=5) | (false, 0..=3) => "S",
                    (true, _) | (false, 4..=6) => "F",
                    _ => "R",
                }
                .to_string()
            })
            .collect()
    }

    fn node(&mut self, depth: u32, indent: usize) {
        self.uid += 1;
        let uid = self.uid;
        let pad = "  ".repeat(indent);
        if depth >= 3 || (depth > 0 && self.rng.gen_bool(0.35)) {
            self.leaf(&pad, uid);
            return;
        }
        let kind = self.pick(&[
            "Sequence",
            "Sequence",
            "Fallback",
            "SequenceWithMemory",
            "ReactiveSequence",
            "ReactiveFallback",
            "IfThenElse",
            "Inverter",
            "ForceSuccess",
            "Repeat",
            "RetryUntilSuccessful",
            "Precondition",
            "SkipUnlessUpdated",
            "WaitValueUpdate",
            "LoopInt",
            "LoopDouble",
            "LoopString",
            "LoopBool",
        ]);
        let n = match kind {
            "Sequence" | "Fallback" | "SequenceWithMemory" | "ReactiveSequence"
            | "ReactiveFallback" => self.rng.gen_range(1..=4),
            "IfThenElse" => self.rng.gen_range(2..=3),
            _ => 1,
        };
        let refused = self.extras && self.rng.gen_bool(0.05);
        let mut attrs = match kind {
            "Repeat" | "RetryUntilSuccessful" if self.typed_n && self.rng.gen_bool(0.4) => {
                // Declares `n` as an int when the tree is created.
                let port = if kind == "Repeat" {
                    "num_cycles"
                } else {
                    "num_attempts"
                };
                format!(" {port}=\"{{n}}\"")
            }
            "Repeat" => format!(" num_cycles=\"{}\"", self.rng.gen_range(1..=3)),
            "RetryUntilSuccessful" => format!(" num_attempts=\"{}\"", self.rng.gen_range(1..=3)),
            "Precondition" if refused => {
                format!(" else=\"{}\"", self.pick(&["FAILURE", "SUCCESS"]))
            }
            "Precondition" => format!(
                " if=\"{}\" else=\"{}\"",
                attr(&self.boolean(1)),
                self.pick(&["FAILURE", "SUCCESS", "SKIPPED"])
            ),
            "SkipUnlessUpdated" | "WaitValueUpdate" if refused => {
                self.pick(&["", " entry=\"\""]).to_string()
            }
            "SkipUnlessUpdated" | "WaitValueUpdate" => {
                format!(" entry=\"{}\"", self.pick(&["a", "b", "s"]))
            }
            loop_id if loop_id.starts_with("Loop") && refused => {
                // Queues 4.10 converts when it builds the node (and 4.8.2 when
                // it reads the XML); the ones that load are the same on both.
                let queue = match loop_id {
                    "LoopInt" => {
                        self.pick(&["1;x;3", "1;;3", "1.5;2x", "99999999999", "1;2;", ";"])
                    }
                    "LoopDouble" => self.pick(&["1e;.5;x1", "1.5;2", "2;;", "x"]),
                    "LoopBool" => self.pick(&["true;2", "TRUE;False;1", "yes"]),
                    _ => "",
                };
                let out = format!("l{}", loop_id[4..].to_lowercase());
                if loop_id == "LoopString" {
                    format!(" value=\"{{{out}}}\"")
                } else {
                    format!(" queue=\"{queue}\" value=\"{{{out}}}\"")
                }
            }
            // Each loop writes its own entry: BT.CPP types an output port's entry
            // at load (an int for LoopInt), which this engine does not model.
            loop_id if loop_id.starts_with("Loop") => {
                // A queue from the blackboard is left out: 4.9 changed how a loop
                // takes one, and the unit tests pin 4.10's way.
                let queue = match (loop_id, self.rng.gen_range(0..4)) {
                    (_, 0) => String::new(),
                    ("LoopString", _) => "x;y;".to_string(),
                    ("LoopBool", _) => "true;0;1".to_string(),
                    ("LoopDouble", _) => "1.5;2;-3e1".to_string(),
                    _ => "1;2;3".to_string(),
                };
                let out = format!("l{}", loop_id[4..].to_lowercase());
                let if_empty = self.pick(&["SUCCESS", "FAILURE", "SKIPPED"]);
                format!(" queue=\"{queue}\" value=\"{{{out}}}\" if_empty=\"{if_empty}\"")
            }
            _ => String::new(),
        };
        attrs.push_str(&self.conditions());
        let _ = writeln!(self.xml, "{pad}<{kind}{attrs}>");
        if matches!(kind, "SkipUnlessUpdated" | "WaitValueUpdate") {
            // 4.8.2 halts these without halting a RUNNING child (fixed in 4.10,
            // #1112, which the engine follows): their child here never runs on.
            self.uid += 1;
            let uid = self.uid;
            self.sync_leaf(&"  ".repeat(indent + 1), uid);
        } else {
            for _ in 0..n {
                self.node(depth + 1, indent + 1);
            }
        }
        let _ = writeln!(self.xml, "{pad}</{kind}>");
    }

    /// A leaf that completes in the tick it starts.
    fn sync_leaf(&mut self, pad: &str, uid: u32) {
        let cond = self.conditions();
        let line = match self.rng.gen_range(0..4) {
            0 => {
                let id = self.pick(CONDITIONS);
                let script = self.statuses(true);
                self.scripts.insert(uid, script);
                format!("<{id}{cond}/>")
            }
            1 => format!("<Script code=\"{}\"{cond}/>", attr(&self.code())),
            2 => format!(
                "<ScriptCondition code=\"{}\"{cond}/>",
                attr(&self.boolean(2))
            ),
            _ => format!("<AlwaysSuccess{cond}/>"),
        };
        let _ = writeln!(self.xml, "{pad}{line}");
    }
}

/// A tree under a root Sequence whose first child declares the variables.
pub fn random_scripted_case(rng: &mut StdRng) -> Case {
    random_scripted_case_with(rng, false)
}

/// [`random_scripted_case`]; with `extras`, also nodes BT.CPP refuses when it
/// creates the tree, and in some cases an entry `n` that the root's second child
/// sets from a string, that Repeat / RetryUntilSuccessful may take their count
/// from (which makes it an int when the tree is created), and that scripts read
/// and assign.
pub fn random_scripted_case_with(rng: &mut StdRng, extras: bool) -> Case {
    let mut g = Gen {
        rng,
        uid: 2,
        scripts: BTreeMap::new(),
        xml: String::new(),
        extras,
        typed_n: false,
    };
    let (a, b) = (g.rng.gen_range(0..4), g.rng.gen_range(0..4));
    g.xml
        .push_str("<root BTCPP_format=\"4\">\n<BehaviorTree ID=\"Main\">\n  <Sequence>\n");
    let _ = writeln!(
        g.xml,
        "    <Script code=\"a := {a}; b := {b}; s := &apos;x&apos;\"/>"
    );
    if extras && g.rng.gen_bool(0.5) {
        g.typed_n = true;
        g.uid += 1;
        // Not " 2": the wheel of the reference converts a string to a real with
        // `std::stod` (which skips spaces), 4.10 with `std::from_chars`.
        let v = g.pick(&["1", "2", "3", "0", "-1", "2.5", "2x", "x"]);
        let _ = writeln!(g.xml, "    <SetBlackboard value=\"{v}\" output_key=\"n\"/>");
    }
    g.node(0, 2);
    g.xml.push_str("  </Sequence>\n</BehaviorTree>\n</root>\n");
    Case {
        xml: g.xml,
        scripts: g.scripts,
        ticks: 12,
        blackboard: true,
    }
}
