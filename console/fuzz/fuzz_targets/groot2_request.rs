//! Any bytes as a Groot2 client's requests (the frames of a REQ message after
//! its envelope, as `server.rs` hands them over), mixed with what the ticking
//! side does between them (hooks run, nodes change status, the run takes the
//! hook notes, the heartbeat expires hooks): `State::handle` never panics,
//! every reply is an error or a header echoing the request's, the replies and
//! the notes a client can make wait stay within their bounds, and with hooks
//! off no hook is ever set.
#![no_main]

use libfuzzer_sys::fuzz_target;
use moa_console::bt::engine::{HookVerdict, Status};
use moa_console::monitor::groot2::layout::Instance;
use moa_console::monitor::groot2::protocol::{State, MAX_NOTES};

/// The request letters BT.CPP's server knows, and one it does not.
const LETTERS: &[u8] = b"TSBIURAXDrt?";
const STATUSES: [Status; 5] = [
    Status::Idle,
    Status::Running,
    Status::Success,
    Status::Failure,
    Status::Skipped,
];

/// Reads the bytes in turn; short input reads as zeros, then as the end.
struct Bytes<'a>(&'a [u8]);

impl Bytes<'_> {
    fn byte(&mut self) -> Option<u8> {
        let (&b, rest) = self.0.split_first()?;
        self.0 = rest;
        Some(b)
    }
    /// A part: a length byte (0xff: all that is left), then that many bytes.
    fn part(&mut self) -> Vec<u8> {
        let n = match self.byte().unwrap_or(0) {
            0xff => self.0.len(),
            n => usize::from(n).min(self.0.len()),
        };
        let (p, rest) = self.0.split_at(n);
        self.0 = rest;
        p.to_vec()
    }
}

fn state(hooks: bool) -> State {
    // A main tree of uids 1..=4 and a SubTree instance of 4..=6 (uid 4 is the
    // SubTree node, in both as BT.CPP lists it).
    let main = Instance {
        tree_id: "MainTree".into(),
        path: String::new(),
        nodes: vec![1, 2, 3, 4],
    };
    let sub = Instance {
        tree_id: "Sub".into(),
        path: "Sub::4".into(),
        nodes: vec![5, 6],
    };
    let mut s = State::new(String::new(), Vec::new());
    let ids = ["Sequence", "Act", "Check", "SubTree", "Act", "Check"];
    s.replace_tree(
        "<root BTCPP_format=\"4\"/>".into(),
        vec![main, sub],
        ids.iter().map(|s| s.to_string()).collect(),
    );
    s.allow_hooks(hooks);
    s
}

fuzz_target!(|data: &[u8]| {
    let mut input = Bytes(data);
    let Some(flags) = input.byte() else { return };
    let hooks = flags & 1 != 0;
    let mut s = state(hooks);
    while let Some(op) = input.byte() {
        let parts: Vec<Vec<u8>> = match op % 8 {
            // Any frames at all.
            0 => (0..op / 8 % 4).map(|_| input.part()).collect(),
            // A well-formed header with a known letter, then a payload.
            1 | 2 | 3 => {
                let letter = LETTERS[usize::from(input.byte().unwrap_or(0)) % LETTERS.len()];
                let mut parts = vec![vec![2, letter, op, 0, 0, 1]];
                if op & 0x10 == 0 {
                    parts.push(input.part());
                }
                parts
            }
            4 => {
                let (uid, pos) = (input.byte().unwrap_or(0), input.byte().unwrap_or(0));
                let v = s.run_hook(u32::from(uid % 8), pos % 3);
                assert!(
                    hooks || v == HookVerdict::Go,
                    "a hook ran while hooks are off"
                );
                continue;
            }
            5 => {
                let (uid, st) = (input.byte().unwrap_or(0), input.byte().unwrap_or(0));
                let from = STATUSES[usize::from(st % 5)];
                let to = STATUSES[usize::from(st / 5 % 5)];
                s.transition(u32::from(uid % 8), from, to);
                continue;
            }
            6 => {
                let _ = s.take_notes();
                continue;
            }
            _ => {
                if op & 0x80 != 0 {
                    s.release(u32::from(op & 7), "fuzz");
                } else {
                    s.expire_hooks();
                }
                continue;
            }
        };
        let before = s.notes_waiting();
        let reply = s.handle(&parts);
        assert!(
            !reply.is_empty() && reply.len() <= 2,
            "{} frames",
            reply.len()
        );
        if reply[0] == b"error" {
            assert_eq!(reply.len(), 2);
        } else {
            let head = &parts[0];
            assert_eq!(reply[0].len(), 22, "a reply header is 22 bytes");
            assert_eq!(reply[0][0], 2);
            assert_eq!(&reply[0][1..6], &head[1..6], "the request's header echoed");
        }
        // What a reply holds is the tree, its statuses, its hooks (at most two
        // per node), its blackboards (empty here) or the last 1,000
        // transitions: never sized by the request.
        let size: usize = reply.iter().map(Vec::len).sum();
        assert!(size <= 22 + 1000 * 9, "a reply of {size} bytes");
        assert!(hooks || !s.hooks_armed(), "a hook set while hooks are off");
        // A HOOK_INSERT adds to the notes only while they fit: never past
        // MAX_NOTES, however many hooks it lists.
        let after = s.notes_waiting();
        if parts.first().and_then(|h| h.get(1)) == Some(&b'I') {
            assert!(
                after <= MAX_NOTES.max(before),
                "{before} notes then {after}"
            );
        }
    }
});
