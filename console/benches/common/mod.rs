//! The trees the engine's benchmarks load and tick (`bt.rs`, `bt_scaling.rs`);
//! `anchor/btcpp_anchor.py` writes the same XML for BT.CPP.

#![allow(dead_code)]

const HEAD: &str = "<root BTCPP_format=\"4\"><BehaviorTree ID=\"Main\"><Sequence>\n";
const TAIL: &str = "</Sequence></BehaviorTree></root>\n";

/// `<Sequence>` of `n` leaves; `leaf` is the element text of one leaf.
pub fn flat(n: usize, leaf: &str) -> String {
    let mut s = String::with_capacity(HEAD.len() + TAIL.len() + n * (leaf.len() + 1));
    s.push_str(HEAD);
    for _ in 0..n {
        s.push_str(leaf);
        s.push('\n');
    }
    s.push_str(TAIL);
    s
}

/// 10 Sequences of 10 Sequences of 100 leaves.
pub fn nested(leaf: &str) -> String {
    balanced(2, 100, leaf)
}

/// Sequences of 10 Sequences, `levels` deep under the root Sequence, each
/// innermost one holding `per` leaves: 10^levels × `per` leaves.
pub fn balanced(levels: u32, per: usize, leaf: &str) -> String {
    fn level(s: &mut String, k: u32, per: usize, leaf: &str) {
        if k == 0 {
            for _ in 0..per {
                s.push_str(leaf);
                s.push('\n');
            }
            return;
        }
        for _ in 0..10 {
            s.push_str("<Sequence>\n");
            level(s, k - 1, per, leaf);
            s.push_str("</Sequence>\n");
        }
    }
    let mut s = String::from(HEAD);
    level(&mut s, levels, per, leaf);
    s.push_str(TAIL);
    s
}

/// A spine of `depth` nested Sequences, each holding `per` leaves before the
/// next level (the innermost holds one more). XML nests at most 256 levels, so
/// the spine is cut into trees of 200 levels, each calling the next through a
/// SubTree (which adds one level each).
pub fn deep(depth: usize, per: usize, leaf: &str) -> String {
    const CUT: usize = 200;
    let trees = depth.div_ceil(CUT);
    let mut s = String::from("<root BTCPP_format=\"4\" main_tree_to_execute=\"T0\">\n");
    for t in 0..trees {
        let levels = CUT.min(depth - t * CUT);
        s.push_str(&format!("<BehaviorTree ID=\"T{t}\">\n"));
        for _ in 0..levels {
            s.push_str("<Sequence>\n");
            for _ in 0..per {
                s.push_str(leaf);
                s.push('\n');
            }
        }
        if t + 1 < trees {
            s.push_str(&format!("<SubTree ID=\"T{}\"/>\n", t + 1));
        } else {
            s.push_str(leaf);
            s.push('\n');
        }
        for _ in 0..levels {
            s.push_str("</Sequence>\n");
        }
        s.push_str("</BehaviorTree>\n");
    }
    s.push_str("</root>\n");
    s
}

/// The scripted shape of docs/benchmarks.md: a Sequence of 999 leaves (1,000
/// nodes), each with a `_skipIf`, every tenth a `Script` that touches numbers.
pub fn scripted() -> String {
    let mut s = String::from(HEAD);
    for k in 0..999 {
        if k % 10 == 9 {
            s.push_str("<Script code=\"m := n * 2 + 1\" _skipIf=\"n &gt; 5\"/>\n");
        } else {
            s.push_str("<AlwaysSuccess _skipIf=\"n &gt; 5\"/>\n");
        }
    }
    s.push_str(TAIL);
    s
}

pub const BUILTIN: &str = "<AlwaysSuccess/>";
pub const CUSTOM: &str = "<Action ID=\"PutOneStrawberryInBlender\" name=\"put\"/>";

/// CPU time of the calling thread, as the BT.CPP anchor counts its own
/// (`time.process_time_ns()`): on a shared machine, time the thread waited for
/// a core does not count on either side.
pub fn thread_cpu() -> std::time::Duration {
    let mut t = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `t` is a valid, writable timespec; CLOCK_THREAD_CPUTIME_ID is
    // supported on Linux, and clock_gettime writes nothing else.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut t) };
    std::time::Duration::new(t.tv_sec as u64, t.tv_nsec as u32)
}

/// Criterion's measurement in this thread's CPU time, in nanoseconds (shown
/// as criterion shows wall time).
pub struct ThreadCpu;

impl criterion::measurement::Measurement for ThreadCpu {
    type Intermediate = std::time::Duration;
    type Value = std::time::Duration;

    fn start(&self) -> Self::Intermediate {
        thread_cpu()
    }
    fn end(&self, i: Self::Intermediate) -> Self::Value {
        thread_cpu() - i
    }
    fn add(&self, v1: &Self::Value, v2: &Self::Value) -> Self::Value {
        *v1 + *v2
    }
    fn zero(&self) -> Self::Value {
        std::time::Duration::ZERO
    }
    fn to_f64(&self, value: &Self::Value) -> f64 {
        value.as_nanos() as f64
    }
    fn formatter(&self) -> &dyn criterion::measurement::ValueFormatter {
        static WALL: criterion::measurement::WallTime = criterion::measurement::WallTime;
        criterion::measurement::Measurement::formatter(&WALL)
    }
}
