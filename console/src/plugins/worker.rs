//! One thread per plugin instance. Plugin calls are synchronous native code; the
//! host sends each call to the instance's thread and waits at most the call's
//! budget. A call that overruns is abandoned with its thread (it cannot be
//! killed) and every later call on that instance fails at once.

use std::fmt;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc};
use std::thread;
use std::time::{Duration, Instant};

type Job<T> = Box<dyn FnOnce(&mut T) + Send>;

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CallError {
    #[error("{who}: {call} did not answer within {budget:?}; the instance is abandoned")]
    Timeout {
        who: String,
        call: String,
        budget: Duration,
    },
    #[error("{who}: abandoned after an earlier call hung; {call} not attempted")]
    Abandoned { who: String, call: String },
    #[error("{who}: its worker thread ended during {call}")]
    Gone { who: String, call: String },
    #[error("{who}: {call} abandoned: the operator stopped the run")]
    Interrupted { who: String, call: String },
}

pub struct Worker<T: Send + 'static> {
    who: String,
    tx: mpsc::Sender<Job<T>>,
    abandoned: bool,
    /// Set by an operator stop: a call in flight is abandoned at once.
    interrupt: Option<Arc<AtomicBool>>,
    /// Set by the last job a dropped handle sends: the thread drops the
    /// instance and ends there, whatever posters still hold the channel.
    closing: Arc<AtomicBool>,
    /// Says the instance was dropped on its thread.
    dropped: mpsc::Receiver<()>,
}

/// How long dropping a handle waits for its instance to be dropped (a call
/// still running first): native code torn down while the process exits can
/// corrupt the heap (a renderer's GL context freed during libc's exit), so the
/// instance ends before the handle does; a hung instance is not waited for.
const DROP_WAIT: Duration = Duration::from_secs(5);

impl<T: Send + 'static> fmt::Debug for Worker<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Worker")
            .field("who", &self.who)
            .field("abandoned", &self.abandoned)
            .finish()
    }
}

impl<T: Send + 'static> Worker<T> {
    /// `who` names the instance in errors: `plugin sim-aloha (policy 'sim')`.
    pub fn spawn(who: impl Into<String>, value: T) -> std::io::Result<Worker<T>> {
        let who = who.into();
        let (tx, rx) = mpsc::channel::<Job<T>>();
        let closing = Arc::new(AtomicBool::new(false));
        let (dropped_tx, dropped) = mpsc::sync_channel::<()>(1);
        let close = closing.clone();
        thread::Builder::new()
            .name(format!(
                "plugin {}",
                who.chars().take(40).collect::<String>()
            ))
            .spawn(move || {
                let mut value = value;
                while let Some(job) = next_job(&rx) {
                    job(&mut value);
                    if close.load(Ordering::SeqCst) {
                        break;
                    }
                }
                drop(value);
                // Closed before the handle is told: a post after the drop
                // returns false rather than queue a job no one will run.
                drop(rx);
                let _ = dropped_tx.send(());
            })?;
        Ok(Worker {
            who,
            tx,
            abandoned: false,
            interrupt: None,
            closing,
            dropped,
        })
    }

    /// Calls made while `flag` is set, or in flight when it is set, are abandoned
    /// (the instance with them): a stop must not wait for a hung plugin.
    pub fn set_interrupt(&mut self, flag: Arc<AtomicBool>) {
        self.interrupt = Some(flag);
    }

    pub fn who(&self) -> &str {
        &self.who
    }

    pub fn is_abandoned(&self) -> bool {
        self.abandoned
    }

    /// Runs `f` on the instance's thread; waits at most `budget`.
    pub fn call<R: Send + 'static>(
        &mut self,
        call: &str,
        budget: Duration,
        f: impl FnOnce(&mut T) -> R + Send + 'static,
    ) -> Result<R, CallError> {
        let f = self.submit(call, budget, f)?;
        self.wait(f)
    }
}

impl<T: Send + 'static> Drop for Worker<T> {
    fn drop(&mut self) {
        // The last job: every call sent before it runs first (a safe stop
        // included), then the thread drops the instance and ends.
        let closing = self.closing.clone();
        let close: Job<T> = Box::new(move |_| closing.store(true, Ordering::SeqCst));
        if self.tx.send(close).is_err() || self.abandoned {
            return;
        }
        let _ = self.dropped.recv_timeout(DROP_WAIT);
    }
}

/// A call sent to the instance's thread whose answer is collected later
/// ([`Worker::poll`], [`Worker::wait`]): a policy thinks while the robot moves.
pub struct InFlight<R> {
    call: String,
    rx: mpsc::Receiver<R>,
    t0: Instant,
    budget: Duration,
}

impl<R> InFlight<R> {
    /// How long it has been out.
    pub fn elapsed(&self) -> Duration {
        self.t0.elapsed()
    }
}

/// Sends jobs to an instance's thread from elsewhere (the watchdog), answered
/// by no one; they run between the owner's calls.
#[derive(Clone)]
pub struct Poster<T: Send + 'static> {
    tx: mpsc::Sender<Job<T>>,
}

impl<T: Send + 'static> Poster<T> {
    /// False when the thread has ended.
    pub fn post(&self, f: impl FnOnce(&mut T) + Send + 'static) -> bool {
        self.tx.send(Box::new(f)).is_ok()
    }
}

impl<T: Send + 'static> Worker<T> {
    pub fn poster(&self) -> Poster<T> {
        Poster {
            tx: self.tx.clone(),
        }
    }

    /// Sends `f` to the instance's thread and returns at once. Calls made after
    /// it run after it, in order; dropping the handle forgets the answer.
    pub fn submit<R: Send + 'static>(
        &mut self,
        call: &str,
        budget: Duration,
        f: impl FnOnce(&mut T) -> R + Send + 'static,
    ) -> Result<InFlight<R>, CallError> {
        if self.abandoned {
            return Err(CallError::Abandoned {
                who: self.who.clone(),
                call: call.into(),
            });
        }
        let (rtx, rrx) = mpsc::sync_channel(1);
        self.tx
            .send(Box::new(move |t| {
                let _ = rtx.send(f(t));
            }))
            .map_err(|_| CallError::Gone {
                who: self.who.clone(),
                call: call.into(),
            })?;
        Ok(InFlight {
            call: call.into(),
            rx: rrx,
            t0: Instant::now(),
            budget,
        })
    }

    /// The answer if it has come; past its budget the instance is abandoned.
    pub fn poll<R>(&mut self, f: &InFlight<R>) -> Option<Result<R, CallError>> {
        match f.rx.try_recv() {
            Ok(r) => Some(Ok(r)),
            Err(mpsc::TryRecvError::Disconnected) => Some(Err(CallError::Gone {
                who: self.who.clone(),
                call: f.call.clone(),
            })),
            Err(mpsc::TryRecvError::Empty) => {
                if self
                    .interrupt
                    .as_deref()
                    .is_some_and(|i| i.load(Ordering::SeqCst))
                {
                    return Some(Err(self.give_up(&f.call, Waited::Interrupted, f.budget)));
                }
                if f.t0.elapsed() >= f.budget {
                    return Some(Err(self.give_up(&f.call, Waited::Timeout, f.budget)));
                }
                None
            }
        }
    }

    /// Waits for the answer for what is left of its budget.
    pub fn wait<R>(&mut self, f: InFlight<R>) -> Result<R, CallError> {
        let left = f.budget.saturating_sub(f.t0.elapsed());
        match recv_spinning(&f.rx, left, self.interrupt.as_deref()) {
            Ok(r) => Ok(r),
            Err(w) => Err(self.give_up(&f.call, w, f.budget)),
        }
    }

    fn give_up(&mut self, call: &str, why: Waited, budget: Duration) -> CallError {
        let who = self.who.clone();
        let call = call.to_string();
        match why {
            Waited::Disconnected => CallError::Gone { who, call },
            Waited::Interrupted => {
                self.abandoned = true;
                tracing::warn!(who = %self.who, call, "plugin call abandoned by an operator stop");
                CallError::Interrupted { who, call }
            }
            Waited::Timeout => {
                self.abandoned = true;
                tracing::error!(who = %self.who, call, ?budget, "plugin call abandoned");
                CallError::Timeout { who, call, budget }
            }
        }
    }
}

enum Waited {
    Timeout,
    Disconnected,
    Interrupted,
}

/// How long a waiting side spins before it parks. A control loop makes its calls
/// in bursts (observe, step, command), and waking a parked thread costs tens of
/// microseconds on a VM, several times the call itself.
const SPIN: Duration = Duration::from_micros(50);

fn next_job<T>(rx: &mpsc::Receiver<Job<T>>) -> Option<Job<T>> {
    let t0 = Instant::now();
    loop {
        match rx.try_recv() {
            Ok(job) => return Some(job),
            Err(mpsc::TryRecvError::Disconnected) => return None,
            Err(mpsc::TryRecvError::Empty) if t0.elapsed() < SPIN => std::hint::spin_loop(),
            Err(mpsc::TryRecvError::Empty) => return rx.recv().ok(),
        }
    }
}

/// How often a parked wait looks at the interrupt flag: well inside one control
/// period at 50 Hz.
const INTERRUPT_POLL: Duration = Duration::from_millis(2);

fn recv_spinning<R>(
    rx: &mpsc::Receiver<R>,
    budget: Duration,
    interrupt: Option<&AtomicBool>,
) -> Result<R, Waited> {
    let t0 = Instant::now();
    let interrupted = || interrupt.is_some_and(|f| f.load(Ordering::SeqCst));
    loop {
        match rx.try_recv() {
            Ok(r) => return Ok(r),
            Err(mpsc::TryRecvError::Disconnected) => return Err(Waited::Disconnected),
            Err(mpsc::TryRecvError::Empty) if t0.elapsed() < SPIN.min(budget) => {
                std::hint::spin_loop()
            }
            Err(mpsc::TryRecvError::Empty) => loop {
                if interrupted() {
                    return Err(Waited::Interrupted);
                }
                let left = budget.saturating_sub(t0.elapsed());
                if left.is_zero() {
                    return Err(Waited::Timeout);
                }
                let slice = if interrupt.is_some() {
                    left.min(INTERRUPT_POLL)
                } else {
                    left
                };
                match rx.recv_timeout(slice) {
                    Ok(r) => return Ok(r),
                    Err(mpsc::RecvTimeoutError::Disconnected) => return Err(Waited::Disconnected),
                    Err(mpsc::RecvTimeoutError::Timeout) => {}
                }
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Says when it is dropped.
    struct Marked(Arc<AtomicBool>);

    impl Drop for Marked {
        fn drop(&mut self) {
            self.0.store(true, Ordering::SeqCst);
        }
    }

    #[test]
    fn a_dropped_handle_runs_what_was_sent_then_drops_the_instance_before_it_returns() {
        let dropped = Arc::new(AtomicBool::new(false));
        let ran = Arc::new(AtomicBool::new(false));
        let mut w = Worker::spawn("marked", Marked(dropped.clone())).unwrap();
        let poster = w.poster();
        let r = ran.clone();
        let _ = w.submit("slow stop", Duration::from_secs(5), move |_| {
            thread::sleep(Duration::from_millis(50));
            r.store(true, Ordering::SeqCst);
        });
        drop(w);
        assert!(
            ran.load(Ordering::SeqCst),
            "the call sent before the drop ran"
        );
        assert!(
            dropped.load(Ordering::SeqCst),
            "the instance was dropped first"
        );
        // A poster outliving the handle keeps nothing alive.
        assert!(!poster.post(|_| {}));
    }

    #[test]
    fn a_hung_instance_is_not_waited_for_when_its_handle_drops() {
        let mut w = Worker::spawn("hung", ()).unwrap();
        let err = w
            .call("hang", Duration::from_millis(20), |_| {
                thread::sleep(Duration::from_secs(30))
            })
            .unwrap_err();
        assert!(matches!(err, CallError::Timeout { .. }), "{err}");
        let t0 = Instant::now();
        drop(w);
        assert!(t0.elapsed() < DROP_WAIT, "{:?}", t0.elapsed());
    }

    #[test]
    fn calls_run_on_the_worker_and_return_their_value() {
        let mut w = Worker::spawn("counter", 0u32).unwrap();
        for _ in 0..3 {
            w.call("inc", Duration::from_secs(5), |n| *n += 1).unwrap();
        }
        assert_eq!(w.call("get", Duration::from_secs(5), |n| *n).unwrap(), 3);
    }

    #[test]
    fn a_submitted_call_is_answered_later_and_calls_after_it_wait_their_turn() {
        let mut w = Worker::spawn("slow", Vec::<u32>::new()).unwrap();
        let f = w
            .submit("think", Duration::from_secs(5), |v| {
                thread::sleep(Duration::from_millis(50));
                v.push(1);
                7
            })
            .unwrap();
        assert!(w.poll(&f).is_none(), "answered before it could have been");
        // The next call runs after the submitted one.
        let seen = w
            .call("read", Duration::from_secs(5), |v| v.clone())
            .unwrap();
        assert_eq!(seen, vec![1]);
        assert_eq!(w.poll(&f).unwrap().unwrap(), 7);
        let f = w
            .submit("nap", Duration::from_millis(20), |_| {
                thread::sleep(Duration::from_millis(300))
            })
            .unwrap();
        let e = w.wait(f).unwrap_err();
        assert!(matches!(e, CallError::Timeout { .. }), "{e}");
        assert!(w.is_abandoned());
    }

    #[test]
    fn a_call_past_its_budget_abandons_the_instance() {
        let mut w = Worker::spawn("sleepy", ()).unwrap();
        let e = w
            .call("nap", Duration::from_millis(20), |_| {
                thread::sleep(Duration::from_millis(500))
            })
            .unwrap_err();
        assert!(matches!(e, CallError::Timeout { .. }), "{e}");
        assert!(e.to_string().contains("sleepy: nap did not answer"), "{e}");
        let e = w.call("again", Duration::from_secs(5), |_| ()).unwrap_err();
        assert!(matches!(e, CallError::Abandoned { .. }), "{e}");
    }

    #[test]
    fn an_interrupt_abandons_a_call_in_flight_long_before_its_budget() {
        let mut w = Worker::spawn("hung", ()).unwrap();
        let flag = Arc::new(AtomicBool::new(false));
        w.set_interrupt(flag.clone());
        let setter = {
            let flag = flag.clone();
            thread::spawn(move || {
                thread::sleep(Duration::from_millis(50));
                flag.store(true, Ordering::SeqCst);
            })
        };
        let t0 = Instant::now();
        let e = w
            .call("check", Duration::from_secs(60), |_| {
                thread::sleep(Duration::from_secs(3))
            })
            .unwrap_err();
        let waited = t0.elapsed();
        setter.join().unwrap();
        assert!(matches!(e, CallError::Interrupted { .. }), "{e}");
        assert!(waited < Duration::from_secs(1), "waited {waited:?}");
        assert!(w.is_abandoned());
    }
}
