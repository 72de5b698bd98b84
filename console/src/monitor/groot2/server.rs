//! The sockets: REP on the port (requests and replies), PUB on port + 1
//! (BREAKPOINT_REACHED), spoken in ZMTP by this module itself (zmtp.rs), on a
//! thread of their own with a small tokio runtime. No other socket listens.
//!
//! Each client has a task of its own, so one that is slow, pipelines requests
//! or stops reading holds up only itself. What a client can make the console
//! keep is bounded: a message (zmtp::Limits), its subscriptions, one reply in
//! flight; clients at once are bounded too. A client past a bound loses its
//! connection, said in the log; the session goes on.
//! The control loop only locks the shared state for a moment; it never waits
//! on a socket.

use super::protocol::{State, PROTOCOL_ID};
use super::zmtp::{self, Decoder, Item, Limits};
use super::Groot2Error;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::Duration;
use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{broadcast, Semaphore};

/// Clients connected at once, both ports together (Groot2 takes one on each).
pub const MAX_CLIENTS: usize = 16;
/// A client must greet and say READY within this.
pub const HANDSHAKE: Duration = Duration::from_secs(5);
/// A reply or publication that makes no progress for this long (the client
/// does not read) drops the client.
pub const STALL: Duration = Duration::from_secs(5);
/// Subscriptions one client may hold, and the longest (Groot2 takes one, "").
pub const MAX_SUBSCRIPTIONS: usize = 32;
pub const MAX_TOPIC: usize = 255;
/// One read from a client.
const READ_CHUNK: usize = 8 << 10;
/// BREAKPOINT_REACHED messages a slow subscriber may fall behind by (it
/// misses the older ones, as a ZeroMQ PUB drops past its high-water mark).
const PUBLISHED: usize = 64;

/// State shared by the ticking thread and the server thread.
pub struct Shared {
    state: Mutex<State>,
    /// Some hook is set (read per node tick without the lock).
    pub armed: AtomicBool,
    /// Wakes the publisher when a breakpoint was reached.
    pub reached: tokio::sync::Notify,
    /// Clients dropped or refused, for the log's throttle.
    dropped: AtomicU64,
}

impl Shared {
    pub fn new(state: State) -> Shared {
        Shared {
            state: Mutex::new(state),
            armed: AtomicBool::new(false),
            reached: tokio::sync::Notify::new(),
            dropped: AtomicU64::new(0),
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

    /// Says that a client lost its connection, or was refused, and why: the
    /// first 20, then one in 1,000 (a peer reconnecting in a loop must not
    /// flood the log).
    fn said(&self, from: SocketAddr, why: &str) {
        let n = self.dropped.fetch_add(1, Ordering::Relaxed);
        if n < 20 || n.is_multiple_of(1000) {
            tracing::warn!(%from, "Groot2 client dropped: {why} ({} so far)", n + 1);
        }
    }
}

/// The running server thread; dropping it closes every socket.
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
                let bound = async {
                    let rep = TcpListener::bind(addr)
                        .await
                        .map_err(|e| Groot2Error::Bind(addr, e.to_string()))?;
                    let publ = TcpListener::bind(pub_addr)
                        .await
                        .map_err(|e| Groot2Error::Bind(pub_addr, e.to_string()))?;
                    Ok::<_, Groot2Error>((rep, publ))
                };
                let (rep, publ) = match bound.await {
                    Ok(b) => b,
                    Err(e) => {
                        let _ = ready_tx.send(Err(e));
                        return;
                    }
                };
                let _ = ready_tx.send(Ok(()));
                let slots = Arc::new(Semaphore::new(MAX_CLIENTS));
                let (published, _) = broadcast::channel(PUBLISHED);
                let server = Server {
                    shared: shared.clone(),
                    slots,
                    published: published.clone(),
                };
                tokio::select! {
                    _ = stop_rx => {}
                    _ = server.accept(rep, Role::Rep) => {}
                    _ = server.accept(publ, Role::Pub) => {}
                    _ = publish(shared.clone(), published) => {}
                    _ = heartbeat(shared) => {}
                }
            });
            // The runtime drops here with every client task: their sockets close.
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

#[derive(Clone, Copy)]
enum Role {
    Rep,
    Pub,
}

/// A BREAKPOINT_REACHED message: its first frame (what subscriptions match)
/// and its bytes on the wire.
struct Published {
    topic: Vec<u8>,
    wire: Vec<u8>,
}

/// Why a client's connection ended.
enum End {
    /// It broke the protocol or a bound: said in the log.
    Broke(String),
    /// The connection failed (the client went away).
    Io(std::io::Error),
}

impl From<zmtp::ZmtpError> for End {
    fn from(e: zmtp::ZmtpError) -> End {
        End::Broke(e.to_string())
    }
}

struct Server {
    shared: Arc<Shared>,
    slots: Arc<Semaphore>,
    published: broadcast::Sender<Arc<Published>>,
}

impl Server {
    async fn accept(&self, listener: TcpListener, role: Role) {
        loop {
            let (stream, from) = match listener.accept().await {
                Ok(c) => c,
                Err(e) => {
                    tracing::debug!("Groot2 accept: {e}");
                    // A listener that keeps failing must not spin a core.
                    tokio::time::sleep(Duration::from_millis(10)).await;
                    continue;
                }
            };
            let Ok(slot) = self.slots.clone().try_acquire_owned() else {
                self.shared.said(
                    from,
                    &format!("{MAX_CLIENTS} clients are connected already, the most at once"),
                );
                continue;
            };
            let shared = self.shared.clone();
            let published = matches!(role, Role::Pub).then(|| self.published.subscribe());
            tokio::spawn(async move {
                let _slot = slot;
                let _ = stream.set_nodelay(true);
                let end = match published {
                    None => rep_client(stream, &shared).await,
                    Some(published) => pub_client(stream, published).await,
                };
                match end {
                    Ok(()) => {}
                    Err(End::Broke(why)) => shared.said(from, &why),
                    Err(End::Io(e)) => tracing::debug!(%from, "Groot2 client gone: {e}"),
                }
            });
        }
    }
}

/// Our greeting and READY as a `socket_type` socket.
fn hello(socket_type: &[u8]) -> Vec<u8> {
    let mut v = zmtp::greeting().to_vec();
    zmtp::encode_ready(&mut v, socket_type);
    v
}

/// Writes `bytes`, dropping the client if a write makes no progress for [`STALL`].
async fn send(w: &mut (impl AsyncWrite + Unpin), bytes: &[u8]) -> Result<(), End> {
    let mut at = 0;
    while at < bytes.len() {
        match tokio::time::timeout(STALL, w.write(&bytes[at..])).await {
            Err(_) => {
                return Err(End::Broke(format!(
                    "it read nothing of what was sent to it for {} s",
                    STALL.as_secs()
                )))
            }
            Ok(Err(e)) => return Err(End::Io(e)),
            Ok(Ok(0)) => return Err(End::Io(std::io::ErrorKind::WriteZero.into())),
            Ok(Ok(n)) => at += n,
        }
    }
    Ok(())
}

/// One read; before the handshake is done, by its deadline.
async fn read_some(
    r: &mut (impl AsyncRead + Unpin),
    buf: &mut [u8],
    handshake: Option<tokio::time::Instant>,
) -> Result<usize, End> {
    let n = match handshake {
        Some(deadline) => tokio::time::timeout_at(deadline, r.read(buf))
            .await
            .map_err(|_| {
                End::Broke(format!(
                    "no greeting and READY within {} s",
                    HANDSHAKE.as_secs()
                ))
            })?,
        None => r.read(buf).await,
    };
    n.map_err(End::Io)
}

/// The peer's READY, checked: a socket type that may talk to ours.
fn check_ready(name: &[u8], data: &[u8], peers: &[&[u8]]) -> Result<(), End> {
    if name != b"READY" {
        return Err(End::Broke("its first command was not READY".into()));
    }
    match zmtp::socket_type(data)? {
        Some(t) if peers.iter().any(|p| p.eq_ignore_ascii_case(&t)) => Ok(()),
        t => Err(End::Broke(format!(
            "socket type {:?} cannot talk to this socket",
            String::from_utf8_lossy(t.as_deref().unwrap_or_default())
        ))),
    }
}

/// PONG for a PING (ZMTP 3.1's heartbeat; a 3.0 peer should not send it).
async fn pong(w: &mut (impl AsyncWrite + Unpin), ping: &[u8]) -> Result<(), End> {
    let Some(context) = ping.get(2..) else {
        return Ok(());
    };
    let mut out = Vec::new();
    zmtp::encode_command(&mut out, b"PONG", context);
    send(w, &out).await
}

/// A REQ (or DEALER) client: each request answered in turn.
async fn rep_client(mut s: TcpStream, shared: &Shared) -> Result<(), End> {
    send(&mut s, &hello(b"REP")).await?;
    let mut decoder = Decoder::new(Limits::GROOT2);
    let mut buf = vec![0u8; READ_CHUNK];
    let mut handshake = Some(tokio::time::Instant::now() + HANDSHAKE);
    loop {
        let n = read_some(&mut s, &mut buf, handshake).await?;
        if n == 0 {
            return Ok(());
        }
        let mut input = &buf[..n];
        while let Some(item) = decoder.next(&mut input)? {
            match item {
                Item::Command { name, data } if handshake.is_some() => {
                    check_ready(&name, &data, &[b"REQ", b"DEALER"])?;
                    handshake = None;
                }
                _ if handshake.is_some() => {
                    return Err(End::Broke("a message before READY".into()));
                }
                Item::Command { name, data } if name == b"PING" => pong(&mut s, &data).await?,
                Item::Command { .. } => {}
                Item::Message(parts) => {
                    if let Some(reply) = answer(shared, parts) {
                        send(&mut s, &reply).await?;
                    }
                }
            }
        }
    }
}

/// The reply to one request: its envelope (up to the empty delimiter) back,
/// then the protocol's answer. None for a message with no delimiter (a REP
/// socket drops those).
fn answer(shared: &Shared, mut parts: Vec<Vec<u8>>) -> Option<Vec<u8>> {
    let at = parts.iter().position(|p| p.is_empty())?;
    let body = parts.split_off(at + 1);
    let reply = {
        let mut state = shared.lock();
        let reply = state.handle(&body);
        shared.rearm(&state);
        reply
    };
    parts.extend(reply);
    let mut wire = Vec::new();
    zmtp::encode_message(&mut wire, &parts);
    Some(wire)
}

/// A SUB (or XSUB) client: the messages its subscriptions match.
async fn pub_client(
    s: TcpStream,
    mut published: broadcast::Receiver<Arc<Published>>,
) -> Result<(), End> {
    let (mut r, mut w) = s.into_split();
    send(&mut w, &hello(b"PUB")).await?;
    let mut decoder = Decoder::new(Limits::GROOT2);
    let mut buf = vec![0u8; READ_CHUNK];
    let mut handshake = Some(tokio::time::Instant::now() + HANDSHAKE);
    let mut topics: Vec<Vec<u8>> = Vec::new();
    loop {
        tokio::select! {
            n = read_some(&mut r, &mut buf, handshake) => {
                let n = n?;
                if n == 0 {
                    return Ok(());
                }
                let mut input = &buf[..n];
                while let Some(item) = decoder.next(&mut input)? {
                    match item {
                        Item::Command { name, data } if handshake.is_some() => {
                            check_ready(&name, &data, &[b"SUB", b"XSUB"])?;
                            handshake = None;
                        }
                        _ if handshake.is_some() => {
                            return Err(End::Broke("a message before READY".into()));
                        }
                        // ZMTP 3.0's form: a one-frame message, 1 or 0 then the topic.
                        Item::Message(parts) => match parts.as_slice() {
                            [one] if one.first() == Some(&1) => subscribe(&mut topics, &one[1..])?,
                            [one] if one.first() == Some(&0) => cancel(&mut topics, &one[1..]),
                            // Anything else from a subscriber is dropped, as a PUB does.
                            _ => {}
                        },
                        // ZMTP 3.1's form, should a peer use it.
                        Item::Command { name, data } if name == b"SUBSCRIBE" => {
                            subscribe(&mut topics, &data)?
                        }
                        Item::Command { name, data } if name == b"CANCEL" => {
                            cancel(&mut topics, &data)
                        }
                        Item::Command { name, data } if name == b"PING" => {
                            pong(&mut w, &data).await?
                        }
                        Item::Command { .. } => {}
                    }
                }
            }
            m = published.recv() => match m {
                Ok(p) if topics.iter().any(|t| p.topic.starts_with(t)) => {
                    send(&mut w, &p.wire).await?;
                }
                Ok(_) => {}
                Err(broadcast::error::RecvError::Lagged(n)) => {
                    tracing::debug!("a Groot2 subscriber missed {n} BREAKPOINT_REACHED");
                }
                Err(broadcast::error::RecvError::Closed) => return Ok(()),
            },
        }
    }
}

fn subscribe(topics: &mut Vec<Vec<u8>>, topic: &[u8]) -> Result<(), End> {
    if topic.len() > MAX_TOPIC {
        return Err(End::Broke(format!(
            "a subscription of {} bytes (at most {MAX_TOPIC})",
            topic.len()
        )));
    }
    if topics.len() >= MAX_SUBSCRIPTIONS {
        return Err(End::Broke(format!(
            "more than {MAX_SUBSCRIPTIONS} subscriptions"
        )));
    }
    topics.push(topic.to_vec());
    Ok(())
}

fn cancel(topics: &mut Vec<Vec<u8>>, topic: &[u8]) {
    if let Some(i) = topics.iter().position(|t| t == topic) {
        topics.swap_remove(i);
    }
}

/// BREAKPOINT_REACHED on the PUB socket: the request header then the uid.
async fn publish(shared: Arc<Shared>, published: broadcast::Sender<Arc<Published>>) {
    let mut id: u32 = 1;
    loop {
        shared.reached.notified().await;
        let uids = std::mem::take(&mut shared.lock().reached);
        for uid in uids {
            id = id.wrapping_add(1);
            let mut head = vec![PROTOCOL_ID, b'N'];
            head.extend_from_slice(&id.to_le_bytes());
            let parts = vec![head, uid.to_string().into_bytes()];
            let mut wire = Vec::new();
            zmtp::encode_message(&mut wire, &parts);
            let topic = parts.into_iter().next().unwrap_or_default();
            // No subscriber: nobody to tell.
            let _ = published.send(Arc::new(Published { topic, wire }));
        }
    }
}

/// Removes the hooks of a client that went silent, even when nothing ticks.
async fn heartbeat(shared: Arc<Shared>) {
    loop {
        tokio::time::sleep(Duration::from_millis(100)).await;
        let mut state = shared.lock();
        if state.expire_hooks() {
            shared.rearm(&state);
        }
    }
}
