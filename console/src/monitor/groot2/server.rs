//! The sockets: REP on the port (requests and replies), PUB on port + 1
//! (BREAKPOINT_REACHED), behind the frame-size guard, on a thread of their own
//! with a small tokio runtime.
//! The control loop only locks the shared state for a moment; it never waits
//! on a socket.

use super::protocol::{State, PROTOCOL_ID};
use super::Groot2Error;
use bytes::Bytes;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use zeromq::{Socket, SocketRecv, SocketSend, ZmqMessage};

/// State shared by the ticking thread and the server thread.
pub struct Shared {
    state: Mutex<State>,
    /// Some hook is set (read per node tick without the lock).
    pub armed: AtomicBool,
    /// Wakes the publisher when a breakpoint was reached.
    pub reached: tokio::sync::Notify,
}

impl Shared {
    pub fn new(state: State) -> Shared {
        Shared {
            state: Mutex::new(state),
            armed: AtomicBool::new(false),
            reached: tokio::sync::Notify::new(),
        }
    }

    /// The state; a panic elsewhere while it was held leaves it usable.
    pub fn lock(&self) -> MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Re-reads whether any hook is set, after a change.
    pub fn rearm(&self, state: &State) {
        self.armed.store(state.hooks_armed(), Ordering::Release);
    }
}

/// The running server thread; dropping it closes both sockets.
pub struct Sockets {
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    thread: Option<JoinHandle<()>>,
}

impl Drop for Sockets {
    fn drop(&mut self) {
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// The loopback address a socket bound to an ephemeral port got.
fn inner(bound: zeromq::ZmqResult<zeromq::Endpoint>) -> Result<SocketAddr, Groot2Error> {
    let fail = |why: String| Groot2Error::Runtime(format!("inner socket: {why}"));
    match bound.map_err(|e| fail(e.to_string()))? {
        zeromq::Endpoint::Tcp(_, port) => Ok(SocketAddr::from(([127, 0, 0, 1], port))),
        other => Err(fail(format!("bound to {other}"))),
    }
}

/// Binds REP on `addr` and PUB on the next port, then serves until dropped.
pub fn start(addr: SocketAddr, shared: Arc<Shared>) -> Result<Sockets, Groot2Error> {
    let pub_port = addr.port().checked_add(1).ok_or(Groot2Error::Port(addr))?;
    let pub_addr = SocketAddr::new(addr.ip(), pub_port);
    let (ready_tx, ready_rx) = std::sync::mpsc::channel::<Result<(), Groot2Error>>();
    let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
    let thread = std::thread::Builder::new()
        .name("groot2".into())
        .spawn(move || {
            let rt = match tokio::runtime::Builder::new_current_thread()
                .enable_all()
                .build()
            {
                Ok(rt) => rt,
                Err(e) => {
                    let _ = ready_tx.send(Err(Groot2Error::Runtime(e.to_string())));
                    return;
                }
            };
            rt.block_on(async move {
                // Clients reach the sockets through the guard only (guard.rs):
                // the sockets listen on loopback ports of their own.
                let bound = async {
                    let rep_front = tokio::net::TcpListener::bind(addr)
                        .await
                        .map_err(|e| Groot2Error::Bind(addr, e.to_string()))?;
                    let pub_front = tokio::net::TcpListener::bind(pub_addr)
                        .await
                        .map_err(|e| Groot2Error::Bind(pub_addr, e.to_string()))?;
                    let mut rep = zeromq::RepSocket::new();
                    let rep_inner = inner(rep.bind("tcp://127.0.0.1:0").await)?;
                    let mut publisher = zeromq::PubSocket::new();
                    let pub_inner = inner(publisher.bind("tcp://127.0.0.1:0").await)?;
                    Ok::<_, Groot2Error>((
                        rep_front, pub_front, rep, rep_inner, publisher, pub_inner,
                    ))
                };
                let (rep_front, pub_front, mut rep, rep_inner, mut publisher, pub_inner) =
                    match bound.await {
                        Ok(b) => b,
                        Err(e) => {
                            let _ = ready_tx.send(Err(e));
                            return;
                        }
                    };
                let _ = ready_tx.send(Ok(()));
                tokio::select! {
                    _ = stop_rx => {}
                    _ = super::guard::serve(rep_front, rep_inner) => {}
                    _ = super::guard::serve(pub_front, pub_inner) => {}
                    _ = serve(&mut rep, shared.clone()) => {}
                    _ = publish(&mut publisher, shared.clone()) => {}
                    _ = heartbeat(shared) => {}
                }
            });
        })
        .map_err(|e| Groot2Error::Runtime(e.to_string()))?;
    match ready_rx.recv() {
        Ok(Ok(())) => Ok(Sockets {
            stop: Some(stop_tx),
            thread: Some(thread),
        }),
        Ok(Err(e)) => {
            let _ = thread.join();
            Err(e)
        }
        Err(_) => {
            let _ = thread.join();
            Err(Groot2Error::Runtime("the server thread ended".into()))
        }
    }
}

async fn serve(rep: &mut zeromq::RepSocket, shared: Arc<Shared>) {
    loop {
        let request = match rep.recv().await {
            Ok(m) => m,
            Err(e) => {
                tracing::debug!("Groot2 request not read: {e}");
                // A socket that keeps failing must not spin a core.
                tokio::time::sleep(std::time::Duration::from_millis(10)).await;
                continue;
            }
        };
        let parts: Vec<Vec<u8>> = request.into_vec().into_iter().map(|b| b.to_vec()).collect();
        let reply = {
            let mut state = shared.lock();
            let reply = state.handle(&parts);
            shared.rearm(&state);
            reply
        };
        let frames: Vec<Bytes> = reply.into_iter().map(Bytes::from).collect();
        let Ok(message) = ZmqMessage::try_from(frames) else {
            continue;
        };
        if let Err(e) = rep.send(message).await {
            // The client went away before its reply; the next one is served.
            tracing::debug!("Groot2 reply not sent: {e}");
        }
    }
}

/// BREAKPOINT_REACHED on the PUB socket: the request header then the uid.
async fn publish(publisher: &mut zeromq::PubSocket, shared: Arc<Shared>) {
    let mut id: u32 = 1;
    loop {
        shared.reached.notified().await;
        let uids = std::mem::take(&mut shared.lock().reached);
        for uid in uids {
            id = id.wrapping_add(1);
            let mut head = vec![PROTOCOL_ID, b'N'];
            head.extend_from_slice(&id.to_le_bytes());
            let frames = vec![Bytes::from(head), Bytes::from(uid.to_string().into_bytes())];
            if let Ok(m) = ZmqMessage::try_from(frames) {
                let _ = publisher.send(m).await;
            }
        }
    }
}

/// Removes the hooks of a client that went silent, even when nothing ticks.
async fn heartbeat(shared: Arc<Shared>) {
    loop {
        tokio::time::sleep(std::time::Duration::from_millis(100)).await;
        let mut state = shared.lock();
        if state.expire_hooks() {
            shared.rearm(&state);
        }
    }
}
