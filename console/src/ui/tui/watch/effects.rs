//! The watch screen's requests carried out: to the attached executor (its
//! blackboard, its hooks) and to a replay's timeline; and, when the screen
//! is left, every hook it set taken off again.

use super::keys::Command;
use super::state::{Board, Watch};
use super::timeline::{Speed, Timeline};
use crate::monitor::remote::{HookMode, HookPosition, RemoteExecutor};

/// Carries out `c`; true when it leaves the screen.
pub fn perform(
    w: &mut Watch,
    remote: &mut Option<Box<dyn RemoteExecutor>>,
    timeline: &mut Option<Timeline>,
    c: Command,
) -> bool {
    match c {
        Command::Quit => return true,
        Command::Step(_)
        | Command::Jump(_)
        | Command::Start
        | Command::End
        | Command::Play
        | Command::Speed => {
            if let Some(t) = timeline {
                move_on(w, t, c);
            }
        }
        _ => {
            if let Some(r) = remote {
                ask(w, r.as_mut(), c);
            }
        }
    }
    false
}

fn move_on(w: &mut Watch, t: &mut Timeline, c: Command) {
    match c {
        Command::Step(n) => {
            t.playing = false;
            let k = (t.k as i64 + n).clamp(0, t.len() as i64);
            t.seek(w, k as usize);
        }
        Command::Jump(s) => t.seek_time(w, t.clock + s),
        Command::Start => t.seek(w, 0),
        Command::End => t.seek(w, t.len()),
        Command::Play => {
            if !t.playing && t.k == t.len() {
                t.seek(w, 0);
            }
            t.playing = !t.playing;
        }
        Command::Speed => {
            t.speed = match t.speed {
                Speed::X1 => Speed::X4,
                Speed::X4 => Speed::Max,
                Speed::Max => Speed::X1,
            }
        }
        _ => {}
    }
    t.show(w);
}

/// One request to the executor; its error goes to the bar.
fn ask(w: &mut Watch, r: &mut dyn RemoteExecutor, c: Command) {
    let said = match c {
        Command::Blackboard => {
            let Some(instance) = w.selected_uid().and_then(|u| w.live.tree.instance(u)) else {
                return;
            };
            let entries = r.blackboard(&instance);
            w.board = Some(Board { instance, entries });
            return;
        }
        Command::Hooks => Ok(()),
        Command::SetHook(uid, pos, mode) => r.set_hook(uid, pos, mode).map(|()| {
            w.ours.retain(|(u, p, _)| !(*u == uid && *p == pos));
            w.ours.push((uid, pos, mode));
        }),
        Command::RemoveHooks(uid) => {
            let mut said = Ok(());
            for pos in positions(w, uid) {
                said = said.and(r.remove_hook(uid, pos));
            }
            w.ours.retain(|(u, _, _)| *u != uid);
            said
        }
        Command::Resume(uid) => {
            let pos = positions(w, uid)
                .first()
                .copied()
                .unwrap_or(HookPosition::Before);
            r.resume(uid, pos)
        }
        Command::ResumeAll => r.resume_all(),
        _ => Ok(()),
    };
    if let Err(e) = said {
        w.note = Some(e);
    }
    match r.hooks() {
        Ok(h) => w.hooks = h,
        Err(e) => w.note = Some(e),
    }
    w.held = r.held_at();
}

/// Where `uid` has hooks (the executor's list and ours), before first.
fn positions(w: &Watch, uid: u16) -> Vec<HookPosition> {
    let has = |p: HookPosition| {
        w.hooks.iter().any(|h| h.uid == uid && h.position == p)
            || w.ours.iter().any(|(u, q, _)| *u == uid && *q == p)
    };
    [HookPosition::Before, HookPosition::After]
        .into_iter()
        .filter(|p| has(*p))
        .collect()
}

/// Leaving: every hook this screen set is taken off (a held breakpoint
/// released first, so the executor is not left holding).
pub fn take_off_hooks(w: &mut Watch, remote: &mut Option<Box<dyn RemoteExecutor>>) {
    let Some(r) = remote else { return };
    for (uid, pos, mode) in std::mem::take(&mut w.ours) {
        if mode == HookMode::Breakpoint && w.held == Some(uid) {
            let _ = r.resume(uid, pos);
        }
        let _ = r.remove_hook(uid, pos);
    }
}
