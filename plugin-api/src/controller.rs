//! A simulated arm's controller: a process of its own, as a real robot's
//! controller is a box of its own. The driver sends it a line with every
//! command; when none comes for `command_timeout_ms`, or the console's process
//! is gone (SIGKILL, an abort nothing can catch, a fault), it stops the arm and
//! says so in the command log. This is what every robot driver must have: the
//! console stops the robot on every way it can end, but it cannot run after
//! SIGKILL or an abort, and only the robot's side can stop it then. The
//! simulated drivers (sim-aloha, mujoco-aloha) run this one; a real driver's
//! is its robot's controller or firmware (docs/safety.md).

use std::io::Write;
use std::path::Path;
use std::process::{Child, ChildStdin, Command, Stdio};

/// A watcher in bash (essential on Debian): `read -t` is the timeout, end of
/// input the console's end. Signals for the console's process group (Ctrl-C on
/// its terminal) are not for it.
const WATCH: &str = r#"
trap '' INT HUP TERM QUIT
t="$0"; log="$1"; stopped=0
while true; do
  IFS= read -r -t "$t" line; rc=$?
  if [ $rc -eq 0 ]; then
    case "$line" in
      c) stopped=0 ;;
      s) stopped=1 ;;
      e) exit 0 ;;
    esac
    continue
  fi
  if [ $rc -gt 128 ]; then
    [ $stopped -eq 0 ] && printf '{"safe_stop":true,"by":"controller: no command for %s s"}\n' "$t" >> "$log"
    stopped=1
    continue
  fi
  [ $stopped -eq 0 ] && printf '{"safe_stop":true,"by":"controller: the console is gone"}\n' >> "$log"
  exit 0
done
"#;

/// The command timeouts a driver's controller takes, ms.
pub const TIMEOUTS_MS: std::ops::RangeInclusive<u64> = 10..=60_000;

pub struct Controller {
    child: Child,
    stdin: Option<ChildStdin>,
}

impl Controller {
    /// Starts the watcher of `log` with a timeout of `timeout_ms`.
    pub fn start(log: &Path, timeout_ms: u64) -> std::io::Result<Controller> {
        let mut child = Command::new("bash")
            .arg("-c")
            .arg(WATCH)
            .arg(format!("{:.3}", timeout_ms as f64 / 1000.0))
            .arg(log)
            .stdin(Stdio::piped())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()?;
        let stdin = child.stdin.take();
        Ok(Controller { child, stdin })
    }

    fn say(&mut self, what: &[u8]) {
        // A watcher that is gone must not stop the robot's own calls.
        if let Some(s) = self.stdin.as_mut() {
            if s.write_all(what).is_err() {
                self.stdin = None;
            }
        }
    }

    /// A command reached the arm.
    pub fn commanded(&mut self) {
        self.say(b"c\n");
    }

    /// The driver safe-stopped the arm itself.
    pub fn stopped(&mut self) {
        self.say(b"s\n");
    }
}

impl Drop for Controller {
    /// The driver is closed on purpose: the watcher leaves without a word.
    fn drop(&mut self) {
        self.say(b"e\n");
        self.stdin = None;
        let _ = self.child.wait();
    }
}
