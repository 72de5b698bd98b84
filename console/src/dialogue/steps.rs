//! Planning as steps (`planner.mode = "steps"`): the model only chooses *what* to
//! do, as a numbered list of vocabulary actions with their counts and port values,
//! under a grammar that admits nothing else; the console compiles the list into
//! the paper's idiom (precondition check, `RetryUntilSuccessful` around action and
//! verifying condition, `Repeat` for counts, a `Selector` falling back to the
//! staff action). A compiled tree reads back into its steps, so a resumed session
//! or an update starts from the recorded tree.

use super::answers::{choice_of, count_value, mentioned, names, numbers_in, NUMBER_WORDS};
use super::lark::lark_str;
use super::questions::Allowed;
use super::vocabulary::{Entry, PortValues, Vocabulary};
use crate::bt::model::{ExplicitTag, Node, NodeForm};
use std::fmt::Write as _;

/// Steps a plan may have (the grammar's bound, so decoding always ends).
pub const MAX_STEPS: usize = 16;
/// Largest count or wait an answer may set.
pub const MAX_COUNT: u32 = 99;
pub const MAX_WAIT_S: u32 = 999;
pub const MAX_NUMBER: u32 = 9999;
/// Attempts of every verified action (the paper's three).
pub const ATTEMPTS: u32 = 3;

#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Step {
    /// A vocabulary action; `count` only for an action that declares one.
    Action {
        id: String,
        count: Option<u32>,
        /// Port values set so far, in the vocabulary's port order.
        ports: Vec<(String, String)>,
    },
    /// A condition that must hold, else the staff is told.
    Check { condition: String },
    /// Let time pass (`Delay` over `AlwaysSuccess`).
    Wait { seconds: u32 },
}

#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum StepsError {
    #[error("steps line {line}: {message}")]
    Line { line: usize, message: String },
    #[error("the plan has no steps")]
    Empty,
    #[error("the plan has {0} steps; at most {MAX_STEPS}")]
    TooLong(usize),
    #[error("the tree is not in the steps idiom at {at}: {message}")]
    NotSteps { at: String, message: String },
    #[error("steps mode needs a staff action: add InformStaffProblem to [vocabulary.actions] or set planner.staff_action")]
    NoStaff,
}

/// The numbered lines of `steps`, as the model writes them.
pub fn render(steps: &[Step]) -> String {
    let mut s = String::new();
    for (i, step) in steps.iter().enumerate() {
        let _ = writeln!(s, "{}. {}", i + 1, render_step(step));
    }
    s
}

pub fn render_step(step: &Step) -> String {
    match step {
        Step::Action { id, count, ports } => {
            let mut s = id.clone();
            if let Some(n) = count {
                let _ = write!(s, " x{n}");
            }
            for (k, v) in ports {
                let _ = write!(s, " {k}={v}");
            }
            s
        }
        Step::Check { condition } => format!("Check {condition}"),
        Step::Wait { seconds } => format!("Wait {seconds}"),
    }
}

/// The rule of one action's step text (` xN` when it takes a count, then its
/// ports in order, each optional).
fn action_rule(a: &Entry) -> String {
    let mut rule = lark_str(&a.id);
    if a.count.is_some() {
        rule += " (\" x\" COUNT)?";
    }
    for p in &a.ports {
        let value = match &p.values {
            PortValues::Choices { choices } => format!(
                "({})",
                choices
                    .iter()
                    .map(|c| lark_str(c))
                    .collect::<Vec<_>>()
                    .join(" | ")
            ),
            PortValues::Number => "NUMBER".into(),
        };
        rule += &format!(" ({} {value})?", lark_str(&format!(" {}=", p.name)));
    }
    rule
}

/// A Lark grammar of step lists over `v`, one step per line: an action of the
/// vocabulary, a `Check` of a condition, or a `Wait` in seconds. Bounded in
/// length either way, so decoding always ends.
pub fn grammar(v: &Vocabulary) -> Result<String, StepsError> {
    v.staff.as_ref().ok_or(StepsError::NoStaff)?;
    let actions: Vec<&Entry> = v.step_actions().collect();
    let mut g = String::new();
    for (k, a) in actions.iter().enumerate() {
        let _ = writeln!(g, "a{k}: {}", action_rule(a));
    }
    let check = if v.conditions.is_empty() {
        None
    } else {
        let conds: Vec<String> = v.conditions.iter().map(|c| lark_str(&c.id)).collect();
        let _ = writeln!(g, "check: \"Check \" ({})", conds.join(" | "));
        Some("check")
    };
    g += "wait: \"Wait \" SECONDS\n";
    let mut alts: Vec<String> = (0..actions.len()).map(|k| format!("a{k}")).collect();
    alts.extend(check.map(String::from));
    alts.push("wait".into());
    let _ = writeln!(g, "step: {}", alts.join(" | "));
    g += "start: l1\n";
    for i in 1..=MAX_STEPS {
        let next = if i < MAX_STEPS {
            format!(" l{}?", i + 1)
        } else {
            String::new()
        };
        let _ = writeln!(g, "l{i}: \"{i}. \" step \"\\n\"{next}");
    }
    g += "COUNT: /[1-9][0-9]?/\nSECONDS: /[1-9][0-9]?[0-9]?/\nNUMBER: /[1-9][0-9]?[0-9]?[0-9]?/\n";
    Ok(g)
}

fn number(line: usize, s: &str, max: u32) -> Result<u32, StepsError> {
    match s.parse::<u32>() {
        Ok(n) if (1..=max).contains(&n) => Ok(n),
        _ => Err(StepsError::Line {
            line,
            message: format!("'{s}' is not a whole number from 1 to {max}"),
        }),
    }
}

fn parse_action(line: usize, a: &Entry, words: &[&str]) -> Result<Step, StepsError> {
    let bad = |message: String| StepsError::Line { line, message };
    let mut count = a.count.as_ref().map(|_| 1);
    let mut ports: Vec<(String, String)> = Vec::new();
    for w in words {
        if let Some(n) = w.strip_prefix('x').filter(|n| n.parse::<u32>().is_ok()) {
            if count.is_none() {
                return Err(bad(format!("{} takes no count", a.id)));
            }
            count = Some(number(line, n, MAX_COUNT)?);
        } else if let Some((k, val)) = w.split_once('=') {
            let Some(p) = a.ports.iter().find(|p| p.name == k) else {
                return Err(bad(format!("{} has no port '{k}'", a.id)));
            };
            let ok = match &p.values {
                PortValues::Choices { choices } => choices.iter().any(|c| c == val),
                PortValues::Number => number(line, val, MAX_NUMBER).is_ok(),
            };
            if !ok {
                return Err(bad(format!("'{val}' is not a value of {}.{k}", a.id)));
            }
            ports.retain(|(n, _)| n != k);
            ports.push((k.to_string(), val.to_string()));
        } else {
            return Err(bad(format!(
                "'{w}' after {} is neither xN nor port=value",
                a.id
            )));
        }
    }
    ports.sort_by_key(|(k, _)| a.ports.iter().position(|p| &p.name == k));
    Ok(Step::Action {
        id: a.id.clone(),
        count,
        ports,
    })
}

/// Reads a step list (what the grammar admits, and the same with any numbering
/// or none); every ID is checked against `v`.
pub fn parse(text: &str, v: &Vocabulary) -> Result<Vec<Step>, StepsError> {
    let mut steps = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        let t = raw.trim();
        let t = t.strip_prefix("- ").unwrap_or(t);
        let t = t
            .split_once(". ")
            .filter(|(n, _)| !n.is_empty() && n.chars().all(|c| c.is_ascii_digit()))
            .map_or(t, |(_, rest)| rest)
            .trim();
        if t.is_empty() {
            continue;
        }
        let words: Vec<&str> = t.split_whitespace().collect();
        let bad = |message: String| StepsError::Line { line, message };
        let step = match words[0] {
            "Check" => match words.get(1..) {
                Some([c]) if v.has_condition(c) => Step::Check {
                    condition: c.to_string(),
                },
                _ => {
                    return Err(bad(format!(
                        "'{t}': Check takes one condition of the vocabulary"
                    )))
                }
            },
            "Wait" => match words.get(1..) {
                Some([s]) => Step::Wait {
                    seconds: number(line, s, MAX_WAIT_S)?,
                },
                _ => return Err(bad(format!("'{t}': Wait takes a number of seconds"))),
            },
            id => match v.step_actions().find(|a| a.id == id) {
                Some(a) => parse_action(line, a, &words[1..])?,
                None => {
                    let hint =
                        crate::text::did_you_mean(id, v.step_actions().map(|a| a.id.as_str()));
                    return Err(bad(format!(
                        "'{id}' is not a step action of the vocabulary{hint}"
                    )));
                }
            },
        };
        steps.push(step);
    }
    if steps.is_empty() {
        return Err(StepsError::Empty);
    }
    if steps.len() > MAX_STEPS {
        return Err(StepsError::TooLong(steps.len()));
    }
    Ok(steps)
}

fn esc(s: &str) -> std::borrow::Cow<'_, str> {
    quick_xml::escape::escape(s)
}

/// The tree of `steps` in the paper's idiom, as BT.CPP v4 XML.
pub fn compile(steps: &[Step], v: &Vocabulary, title: &str) -> Result<String, StepsError> {
    let staff = v.staff.as_deref().ok_or(StepsError::NoStaff)?;
    let mut x = String::from(
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<root BTCPP_format=\"4\" main_tree_to_execute=\"MainTree\">\n  <BehaviorTree ID=\"MainTree\">\n",
    );
    let _ = writeln!(x, "    <Sequence name=\"{}\">", esc(title));
    for (i, step) in steps.iter().enumerate() {
        let pad = "      ";
        match step {
            Step::Wait { seconds } => {
                let _ = writeln!(
                    x,
                    "{pad}<Delay name=\"wait {seconds} s\" delay_msec=\"{}\">\n{pad}  <AlwaysSuccess/>\n{pad}</Delay>",
                    u64::from(*seconds) * 1000
                );
            }
            Step::Check { condition } => {
                let _ = writeln!(
                    x,
                    "{pad}<Selector name=\"check_{condition}\">\n{pad}  <Condition ID=\"{condition}\"/>\n{pad}  <Action ID=\"{staff}\" name=\"ask staff: {condition}\"/>\n{pad}</Selector>"
                );
            }
            Step::Action { id, count, ports } => {
                let a = v.action(id).ok_or_else(|| StepsError::Line {
                    line: i + 1,
                    message: format!("'{id}' is not in the vocabulary"),
                })?;
                let attrs: String = ports
                    .iter()
                    .map(|(k, val)| format!(" {k}=\"{}\"", esc(val)))
                    .collect();
                let leaf = |tag: &str, cid: &str| format!("<{tag} ID=\"{cid}\"{attrs}/>");
                let mut body: Vec<String> = Vec::new();
                let action = format!(
                    "<Action ID=\"{id}\" name=\"{}\"{attrs}/>",
                    esc(&a.description)
                );
                let mut indent = pad.to_string();
                if count.is_some() {
                    indent += "  ";
                }
                let inner = match &a.verify {
                    None => vec![format!("{indent}{action}")],
                    Some(check) => {
                        let i1 = format!("{indent}  ");
                        let mut lines = vec![format!("{indent}<Selector name=\"{id}_or_staff\">")];
                        let retry_pad = if a.precondition.is_some() {
                            format!("{i1}  ")
                        } else {
                            i1.clone()
                        };
                        if let Some(pre) = &a.precondition {
                            lines.push(format!("{i1}<Sequence>"));
                            lines.push(format!("{i1}  {}", leaf("Condition", pre)));
                        }
                        lines.push(format!(
                            "{retry_pad}<RetryUntilSuccessful num_attempts=\"{ATTEMPTS}\">"
                        ));
                        lines.push(format!("{retry_pad}  <Sequence>"));
                        lines.push(format!("{retry_pad}    {action}"));
                        lines.push(format!("{retry_pad}    {}", leaf("Condition", check)));
                        lines.push(format!("{retry_pad}  </Sequence>"));
                        lines.push(format!("{retry_pad}</RetryUntilSuccessful>"));
                        if a.precondition.is_some() {
                            lines.push(format!("{i1}</Sequence>"));
                        }
                        lines.push(format!(
                            "{i1}<Action ID=\"{staff}\" name=\"ask staff: {id}\"/>"
                        ));
                        lines.push(format!("{indent}</Selector>"));
                        lines
                    }
                };
                if let Some(n) = count {
                    body.push(format!(
                        "{pad}<Repeat name=\"{id} x{n}\" num_cycles=\"{n}\">"
                    ));
                    body.extend(inner);
                    body.push(format!("{pad}</Repeat>"));
                } else {
                    body.extend(inner);
                }
                for l in body {
                    x += &l;
                    x.push('\n');
                }
            }
        }
    }
    x += "    </Sequence>\n  </BehaviorTree>\n";
    x += &nodes_model(steps, v, staff);
    x += "</root>\n";
    Ok(x)
}

/// The leaves the tree uses, with the ports it sets, so BT.CPP and the validator
/// know their kinds and ports without the session's vocabulary.
fn nodes_model(steps: &[Step], v: &Vocabulary, staff: &str) -> String {
    let mut leaves: Vec<(&str, String, Vec<String>)> = Vec::new();
    let mut add = |tag: &'static str, id: &str, ports: Vec<String>| match leaves
        .iter_mut()
        .find(|(t, i, _)| *t == tag && i == id)
    {
        Some((_, _, p)) => {
            for q in ports {
                if !p.contains(&q) {
                    p.push(q);
                }
            }
        }
        None => leaves.push((tag, id.to_string(), ports)),
    };
    for s in steps {
        match s {
            Step::Check { condition } => {
                add("Condition", condition, vec![]);
                add("Action", staff, vec![]);
            }
            Step::Wait { .. } => {}
            Step::Action { id, ports, .. } => {
                let names: Vec<String> = ports.iter().map(|(k, _)| k.clone()).collect();
                add("Action", id, names.clone());
                if let Some(a) = v.action(id) {
                    for c in a.precondition.iter().chain(&a.verify) {
                        add("Condition", c, names.clone());
                    }
                    if a.verify.is_some() {
                        add("Action", staff, vec![]);
                    }
                }
            }
        }
    }
    let mut x = String::from("  <TreeNodesModel>\n");
    for (tag, id, ports) in leaves {
        if ports.is_empty() {
            let _ = writeln!(x, "    <{tag} ID=\"{id}\"/>");
        } else {
            let _ = write!(x, "    <{tag} ID=\"{id}\">");
            for p in ports {
                let _ = write!(x, "<input_port name=\"{p}\"/>");
            }
            let _ = writeln!(x, "</{tag}>");
        }
    }
    x += "  </TreeNodesModel>\n";
    x
}

fn is(node: &Node, tag: ExplicitTag) -> bool {
    node.form == NodeForm::Explicit(tag)
}

fn is_control(node: &Node, id: &str) -> bool {
    node.form == NodeForm::Compact && node.id == id
}

/// The steps of a tree `compile` wrote (names are ignored, structure is not).
pub fn decompile(xml: &str, v: &Vocabulary) -> Result<Vec<Step>, StepsError> {
    let staff = v.staff.as_deref().ok_or(StepsError::NoStaff)?;
    let doc = crate::bt::parse_document(xml, "planned.xml").map_err(|e| StepsError::NotSteps {
        at: "the document".into(),
        message: e.to_string(),
    })?;
    let root = doc
        .main_tree()
        .and_then(|t| t.root())
        .ok_or_else(|| StepsError::NotSteps {
            at: "the document".into(),
            message: "no main tree".into(),
        })?;
    if !is_control(root, "Sequence") {
        return Err(not(root, "the main tree is not one Sequence of steps"));
    }
    let read = Decompiler { v, staff };
    let mut steps = Vec::new();
    for node in &root.children {
        steps.push(read.step(node)?);
    }
    if steps.is_empty() {
        return Err(StepsError::Empty);
    }
    Ok(steps)
}

/// `node` is not in the steps idiom: `message` says how.
fn not(node: &Node, message: &str) -> StepsError {
    StepsError::NotSteps {
        at: format!("line {}", node.span.line),
        message: message.to_string(),
    }
}

/// Reads the nodes `compile` writes back into steps.
struct Decompiler<'a> {
    v: &'a Vocabulary,
    staff: &'a str,
}

impl Decompiler<'_> {
    /// A child of the main Sequence: a repeated action, a wait, or one step.
    fn step(&self, node: &Node) -> Result<Step, StepsError> {
        if is_control(node, "Repeat") {
            let n = node
                .attr_value("num_cycles")
                .and_then(|s| s.parse::<u32>().ok())
                .filter(|n| (1..=MAX_COUNT).contains(n))
                .ok_or_else(|| not(node, "num_cycles is not a count from 1 to 99"))?;
            let [inner] = node.children.as_slice() else {
                return Err(not(node, "a Repeat has one child"));
            };
            match self.one(inner)? {
                Step::Action {
                    id,
                    count: Some(_),
                    ports,
                } => Ok(Step::Action {
                    id,
                    count: Some(n),
                    ports,
                }),
                _ => Err(not(node, "only an action with a count is repeated")),
            }
        } else if is_control(node, "Delay") {
            let ms = node
                .attr_value("delay_msec")
                .and_then(|s| s.parse::<u64>().ok())
                .filter(|ms| ms % 1000 == 0 && (1..=u64::from(MAX_WAIT_S)).contains(&(ms / 1000)))
                .ok_or_else(|| not(node, "delay_msec is not whole seconds"))?;
            Ok(Step::Wait {
                seconds: (ms / 1000) as u32,
            })
        } else {
            self.one(node)
        }
    }

    /// An unverified action, or a verified one (or a check) in its Selector.
    fn one(&self, node: &Node) -> Result<Step, StepsError> {
        if is(node, ExplicitTag::Action) {
            self.action_of(node)
        } else if is_control(node, "Selector") || is_control(node, "Fallback") {
            self.verified(node)
        } else {
            Err(not(node, &format!("<{}> is not a step", node.tag())))
        }
    }

    /// A step action's leaf, with the ports it sets.
    fn action_of(&self, node: &Node) -> Result<Step, StepsError> {
        let a = self
            .v
            .step_actions()
            .find(|a| a.id == node.id)
            .ok_or_else(|| not(node, &format!("'{}' is not a step action", node.id)))?;
        let mut ports = Vec::new();
        for p in &a.ports {
            if let Some(val) = node.attr_value(&p.name) {
                ports.push((p.name.clone(), val.to_string()));
            }
        }
        Ok(Step::Action {
            id: a.id.clone(),
            count: a.count.as_ref().map(|_| 1),
            ports,
        })
    }

    fn staff_leaf(&self, n: &Node) -> bool {
        is(n, ExplicitTag::Action) && n.id == self.staff
    }

    /// Selector[ (Sequence[pre,] Retry[Sequence[Action, Condition]]) , staff ],
    /// or a check: Selector[Condition, staff].
    fn verified(&self, node: &Node) -> Result<Step, StepsError> {
        let [body, fallback] = node.children.as_slice() else {
            return Err(not(node, "a Selector of a step has two children"));
        };
        if !self.staff_leaf(fallback) {
            return Err(not(fallback, "the step's fallback is not the staff action"));
        }
        if is(body, ExplicitTag::Condition) {
            return Ok(Step::Check {
                condition: body.id.clone(),
            });
        }
        let retry = if is_control(body, "Sequence") {
            match body.children.as_slice() {
                [pre, retry] if is(pre, ExplicitTag::Condition) => retry,
                _ => return Err(not(body, "expected a precondition and a retry")),
            }
        } else {
            body
        };
        if !is_control(retry, "RetryUntilSuccessful") {
            return Err(not(retry, "expected RetryUntilSuccessful"));
        }
        match retry.children.as_slice() {
            [seq] if is_control(seq, "Sequence") => match seq.children.as_slice() {
                [act, check]
                    if is(act, ExplicitTag::Action) && is(check, ExplicitTag::Condition) =>
                {
                    self.action_of(act)
                }
                _ => Err(not(seq, "expected an action and its verifying condition")),
            },
            _ => Err(not(retry, "expected one Sequence")),
        }
    }
}

/// A parameter of one step that a question can set.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Param {
    Count,
    Port(String),
    /// The seconds to wait after the step (a `Wait` right after it).
    Wait,
}

/// Which step a question's answer edits.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Target {
    /// The step at this index.
    Step(usize),
    /// An action with a count that the plan does not list yet: a count above 0
    /// adds it where the vocabulary's order puts it.
    Absent(String),
}

/// A question the plan could ask: one parameter of one step.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Candidate {
    pub text: String,
    pub target: Target,
    pub param: Param,
}

/// `{port}` in a question → that port's value in the step (left as is when unset).
fn fill(question: &str, ports: &[(String, String)]) -> String {
    let mut q = question.to_string();
    for (k, val) in ports {
        q = q.replace(&format!("{{{k}}}"), &val.replace('_', " "));
    }
    q
}

/// The parameter questions of the plan, in the vocabulary's order: the count of
/// every action that takes one (listed or not: "how many kiwi pieces?" may add
/// the kiwi), and each port of the listed steps. Each distinct text once.
pub fn candidates(steps: &[Step], v: &Vocabulary) -> Vec<Candidate> {
    let mut out: Vec<Candidate> = Vec::new();
    for a in v.step_actions() {
        let listed: Vec<(usize, &[(String, String)])> = steps
            .iter()
            .enumerate()
            .filter_map(|(i, s)| match s {
                Step::Action { id, ports, .. } if id == &a.id => Some((i, ports.as_slice())),
                _ => None,
            })
            .collect();
        if let Some(q) = &a.count {
            match listed.first() {
                Some((i, ports)) => out.push(Candidate {
                    text: fill(q, ports),
                    target: Target::Step(*i),
                    param: Param::Count,
                }),
                None => out.push(Candidate {
                    text: q.clone(),
                    target: Target::Absent(a.id.clone()),
                    param: Param::Count,
                }),
            }
        }
        if let (Some(q), Some((i, ports))) = (&a.wait, listed.first()) {
            out.push(Candidate {
                text: fill(q, ports),
                target: Target::Step(*i),
                param: Param::Wait,
            });
        }
        // Each listed step's ports, with the step's other values filled in, so
        // each pour of a cocktail asks its own amount ("How many millilitres of
        // {bottle}?"); a choice's question reads the same for every step and is
        // asked once (its answer may name several: a step for each).
        // A question that names a port not set yet ("How many millilitres of
        // {bottle}?" before the bottle is chosen) waits for a later turn.
        for (i, ports) in &listed {
            for p in &a.ports {
                let text = fill(&p.question, ports);
                if a.ports
                    .iter()
                    .any(|o| text.contains(&format!("{{{}}}", o.name)))
                {
                    continue;
                }
                out.push(Candidate {
                    text,
                    target: Target::Step(*i),
                    param: Param::Port(p.name.clone()),
                });
            }
        }
    }
    let mut seen = std::collections::HashSet::new();
    out.retain(|c| seen.insert(c.text.clone()));
    out
}

/// Where the vocabulary's order puts a new step of action `id`: before the first
/// action step that comes later in the vocabulary (with the waits after it).
fn insertion_point(steps: &[Step], id: &str, v: &Vocabulary) -> usize {
    let rank = |x: &str| v.step_actions().position(|a| a.id == x);
    let Some(r) = rank(id) else {
        return steps.len();
    };
    steps
        .iter()
        .position(
            |s| matches!(s, Step::Action { id: other, .. } if rank(other).is_some_and(|o| o > r)),
        )
        .unwrap_or(steps.len())
}

/// Sets `param` of the candidate's step; a count of 0 removes the step (or adds
/// nothing). The value must be one the parameter's grammar admits.
pub fn apply(
    steps: &mut Vec<Step>,
    target: &Target,
    param: &Param,
    value: &str,
    v: &Vocabulary,
) -> Result<(), String> {
    let i = match target {
        Target::Step(i) => *i,
        Target::Absent(id) => {
            let n: u32 = count_value(value)
                .filter(|n| *n <= MAX_COUNT)
                .ok_or_else(|| format!("'{value}' is not a count from 0 to {MAX_COUNT}"))?;
            if n > 0 && *param == Param::Count {
                let at = insertion_point(steps, id, v);
                steps.insert(
                    at,
                    Step::Action {
                        id: id.clone(),
                        count: Some(n),
                        ports: Vec::new(),
                    },
                );
            }
            return Ok(());
        }
    };
    if *param == Param::Wait {
        let seconds = count_value(value)
            .filter(|n| (1..=MAX_WAIT_S).contains(n))
            .ok_or_else(|| {
                format!("'{value}' is not a number of seconds from 1 to {MAX_WAIT_S}")
            })?;
        if !matches!(steps.get(i), Some(Step::Action { .. })) {
            return Err(format!("step {} is not an action", i + 1));
        }
        match steps.get_mut(i + 1) {
            Some(Step::Wait { seconds: s }) => *s = seconds,
            _ => steps.insert(i + 1, Step::Wait { seconds }),
        }
        return Ok(());
    }
    let Some(Step::Action { id, count, ports }) = steps.get_mut(i) else {
        return Err(format!("step {} is not an action", i + 1));
    };
    let a = v
        .action(id)
        .ok_or_else(|| format!("'{id}' is not in the vocabulary"))?;
    match param {
        Param::Count => {
            let n: u32 = count_value(value)
                .filter(|n| *n <= MAX_COUNT)
                .ok_or_else(|| format!("'{value}' is not a count from 0 to {MAX_COUNT}"))?;
            if n == 0 {
                steps.remove(i);
            } else {
                *count = Some(n);
            }
        }
        // Set above, before the step was borrowed.
        Param::Wait => {}
        Param::Port(name) => {
            let p = a
                .ports
                .iter()
                .find(|p| &p.name == name)
                .ok_or_else(|| format!("{id} has no port '{name}'"))?;
            let mut values: Vec<&str> = value.split(", ").map(str::trim).collect();
            let ok = match &p.values {
                PortValues::Choices { choices } => {
                    let mapped: Option<Vec<&str>> =
                        values.iter().map(|x| choice_of(choices, x)).collect();
                    mapped.map(|m| values = m).is_some()
                }
                PortValues::Number => {
                    values.len() == 1
                        && count_value(value).is_some_and(|n| (1..=MAX_NUMBER).contains(&n))
                }
            };
            if !ok {
                return Err(format!("'{value}' is not a value of {id}.{name}"));
            }
            if values.len() > 1 {
                // "tequila, lime_juice": one step per value, in that order, each
                // with only this port set (the others belong to another value).
                let (id, count) = (id.clone(), *count);
                let copies: Vec<Step> = values
                    .iter()
                    .map(|x| Step::Action {
                        id: id.clone(),
                        count,
                        ports: vec![(name.clone(), x.to_string())],
                    })
                    .collect();
                steps.splice(i..=i, copies);
                return Ok(());
            }
            ports.retain(|(k, _)| k != name);
            // A number is stored in digits, however the answer wrote it.
            let stored = match (&p.values, count_value(value)) {
                (PortValues::Number, Some(n)) => n.to_string(),
                _ => values[0].to_string(),
            };
            ports.push((name.clone(), stored));
            ports.sort_by_key(|(k, _)| a.ports.iter().position(|p| &p.name == k));
        }
    }
    Ok(())
}

/// The words a port parameter takes, when it is a choice.
pub fn choices(steps: &[Step], c: &Candidate, v: &Vocabulary) -> Option<Vec<String>> {
    let step = match &c.target {
        Target::Step(i) => steps.get(*i),
        Target::Absent(_) => None,
    };
    match (&c.param, step) {
        (Param::Port(name), Some(Step::Action { id, .. })) => v
            .action(id)
            .and_then(|a| a.ports.iter().find(|p| &p.name == name))
            .and_then(|p| match &p.values {
                PortValues::Choices { choices } => Some(choices.clone()),
                PortValues::Number => None,
            }),
        _ => None,
    }
}

/// What an answer to the candidate's question may be.
pub fn allowed(steps: &[Step], c: &Candidate, v: &Vocabulary) -> Allowed {
    match (choices(steps, c, v), &c.param) {
        (Some(choices), _) => Allowed::Choice { choices },
        (None, Param::Count) => Allowed::Count { max: MAX_COUNT },
        (None, Param::Wait) => Allowed::Seconds { max: MAX_WAIT_S },
        (None, Param::Port(_)) => Allowed::Number {
            min: 1,
            max: MAX_NUMBER,
        },
    }
}

/// Words of a question that say nothing of its subject.
const STOP_WORDS: &[&str] = &[
    "how", "many", "much", "long", "should", "the", "go", "goes", "into", "be", "used", "use",
    "in", "of", "an", "to", "for", "which", "what", "is", "are", "do", "does", "with", "and", "or",
    "it", "its", "this", "that", "on", "at", "by", "from", "run", "should",
];

/// A word's crude singular, the same on both sides of a comparison.
fn singular(w: &str) -> String {
    if let Some(stem) = w.strip_suffix("ies") {
        return format!("{stem}y");
    }
    match w.strip_suffix('s') {
        Some(stem) if stem.len() > 2 => stem.to_string(),
        _ => w.to_string(),
    }
}

fn words(s: &str) -> Vec<String> {
    s.split(|c: char| !c.is_ascii_alphanumeric())
        .filter(|w| !w.is_empty())
        .map(|w| w.to_ascii_lowercase())
        .collect()
}

/// Words that name a number of seconds after it.
const SECONDS: &[&str] = &["s", "sec", "secs", "second", "seconds"];

/// The values an instruction (or an operator's note) states for candidates, by
/// candidate index: a choice it names; a number followed within two words by
/// the candidate's subject ("three bananas" for "How many banana pieces…?",
/// "no kiwi"), a subject being a word of its question no other candidate's
/// question has; a number of seconds for the one wait. What it does not state
/// this way stays open.
pub fn stated(
    given: &str,
    candidates: &[Candidate],
    steps: &[Step],
    v: &Vocabulary,
) -> Vec<(usize, String)> {
    let said = words(given);
    let content: Vec<std::collections::BTreeSet<String>> = candidates
        .iter()
        .map(|c| {
            words(&c.text)
                .into_iter()
                .filter(|w| w.len() > 1 && !STOP_WORDS.contains(&w.as_str()))
                .map(|w| singular(&w))
                .collect()
        })
        .collect();
    let waits = candidates.iter().filter(|c| c.param == Param::Wait).count();
    let numbers: Vec<(usize, &String)> = said
        .iter()
        .enumerate()
        .filter(|(_, w)| count_value(w).is_some())
        .collect();
    let mut out = Vec::new();
    for (i, c) in candidates.iter().enumerate() {
        let subject = |w: &str| {
            let w = singular(w);
            content[i].contains(&w)
                && content
                    .iter()
                    .enumerate()
                    .all(|(j, other)| j == i || !other.contains(&w))
        };
        let value = match allowed(steps, c, v) {
            Allowed::Choice { choices } => choices.into_iter().find(|w| names(given, w)),
            Allowed::Seconds { .. } => numbers
                .iter()
                .find(|(k, _)| {
                    waits == 1
                        && said
                            .get(k + 1)
                            .is_some_and(|w| SECONDS.contains(&w.as_str()))
                })
                .map(|(_, n)| n.to_string()),
            Allowed::Count { .. } | Allowed::Number { .. } => numbers
                .iter()
                .find(|(k, _)| said.iter().skip(k + 1).take(2).any(|w| subject(w)))
                .map(|(_, n)| n.to_string()),
            // Not a parameter: the dialogue asks it.
            Allowed::Include { .. } => None,
        };
        if let Some(value) = value {
            out.push((i, value));
        }
    }
    out
}

/// The order edits are applied in: listed steps from the last (a step removed
/// by a count of 0 moves no index still to come), then the additions (which
/// find their own place).
pub fn edit_order(c: &Candidate) -> (u8, std::cmp::Reverse<usize>) {
    match c.target {
        Target::Step(i) => (0, std::cmp::Reverse(i)),
        Target::Absent(_) => (1, std::cmp::Reverse(0)),
    }
}

/// Sets each candidate's value in `edit_order`; a value a parameter does not
/// take is left out, and said in the log.
pub fn apply_values(steps: &mut Vec<Step>, mut edits: Vec<(&Candidate, String)>, v: &Vocabulary) {
    edits.sort_by_key(|(c, _)| edit_order(c));
    for (c, value) in edits {
        if let Err(e) = apply(steps, &c.target, &c.param, &value, v) {
            tracing::warn!(question = %c.text, "value not applied: {e}");
        }
    }
}

/// The counts an answer's text names, as written ("Two", "3", "no"), each once.
pub fn counts_in(answer: &str) -> Vec<String> {
    numbers_in(answer, MAX_COUNT)
}

/// The grammar of one parameter's value given `answer` (what the model may
/// reply): one of the choices (those the answer names, when it names any); for
/// a count or a wait, one of the numbers the answer names
/// (any count when it names none: a tiny model copies a number far better than
/// it reads one); else a number from 1.
pub fn value_grammar(choices: Option<&[String]>, param: &Param, answer: &str) -> String {
    let alts = |ws: Vec<String>| {
        ws.iter()
            .map(|w| lark_str(w))
            .collect::<Vec<_>>()
            .join(" | ")
    };
    match (param, choices) {
        (_, Some(cs)) => {
            // The choices the answer names ("High speed" names high, "lime juice"
            // names lime_juice), in the order it names them.
            // Offered as the answer writes them: a tiny model copies text far
            // better than it maps it to an identifier.
            let mut named: Vec<(usize, String)> = cs
                .iter()
                .filter_map(|c| {
                    mentioned(answer, c).map(|at| (at, answer[at..at + c.len()].to_string()))
                })
                .collect();
            named.sort();
            let named: Vec<String> = named.into_iter().map(|(_, c)| c).collect();
            if named.len() > 1 {
                // Several named: the answer's list as it stands, or one of them.
                let mut all = vec![named.join(", ")];
                all.extend(named);
                return format!("start: {}\n", alts(all));
            }
            format!(
                "start: {}\n",
                alts(if named.is_empty() { cs.to_vec() } else { named })
            )
        }
        (Param::Count | Param::Wait, None) => {
            // A wait takes seconds up to MAX_WAIT_S ("120 seconds"), a count up to MAX_COUNT.
            let (named, digits) = match param {
                Param::Wait => (numbers_in(answer, MAX_WAIT_S), "/[0-9][0-9]?[0-9]?/"),
                _ => (counts_in(answer), "/[0-9][0-9]?/"),
            };
            if named.is_empty() {
                let all = NUMBER_WORDS.iter().map(|w| w.to_string()).collect();
                format!("start: {digits} | {}\n", alts(all))
            } else {
                format!("start: {}\n", alts(named))
            }
        }
        (Param::Port(_), None) => {
            let named = numbers_in(answer, MAX_NUMBER);
            if named.is_empty() {
                "start: /[1-9][0-9]?[0-9]?[0-9]?/\n".into()
            } else {
                format!("start: {}\n", alts(named))
            }
        }
    }
}

#[cfg(test)]
mod tests;
