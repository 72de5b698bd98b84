//! Foxglove, live and recorded: the official SDK's WebSocket server and its
//! MCAP writer on one context, so both get the same channels.
//!
//! Channels (JSON with a JSON schema unless named otherwise):
//! - `/moa/stream`: every line of the session's JSON stream, as `--json`
//!   writes it (what `moa-console replay run.mcap` reads back);
//! - `/moa/tree`: node transitions; `/moa/counters`: retry/repeat counters;
//! - `/moa/actions`: actions started and ended; `/moa/verdicts`: condition
//!   verdicts with their reason; `/moa/robot_edge`: clamps and refusals;
//!   `/moa/alerts`: staff alerts, plugin faults, breakpoints; `/moa/loop`: the
//!   control loop's rate and jitter;
//! - `/moa/dialogue`: questions, expert and operator answers (who answered);
//! - `/moa/joints` and `/moa/targets`: joint positions and commanded targets;
//! - `/moa/camera/NAME`: `foxglove.CompressedImage` (JPEG), the frames the
//!   policies and checkers saw, at most [`MAX_FPS`] per camera, a camera's
//!   frame dropped while its previous one is still being encoded rather than
//!   slowing the loop.
//!
//! Clients reach the server through a guard (`guard.rs`) that bounds what they
//! send; the server itself listens on a loopback port of its own that only the
//! guard may connect to (`lock.rs`).

pub mod guard;
mod lock;

use crate::exec::RobotTap;
use foxglove::messages::CompressedImage;
use foxglove::{Channel, Context, PartialMetadata, RawChannel, Schema};
use std::collections::HashMap;
use std::net::SocketAddr;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use std::time::{SystemTime, UNIX_EPOCH};

/// Frames per second and camera, at most.
pub const MAX_FPS: f64 = 30.0;
/// The largest recording `replay` reads (it reads it whole).
const MAX_RECORDING: u64 = 2 << 30;

#[derive(Debug, thiserror::Error)]
pub enum FoxgloveError {
    #[error("Foxglove server: cannot listen on {0}: {1}")]
    Bind(SocketAddr, String),
    #[error("Foxglove server: its guard: {0}")]
    Guard(String),
    #[error("MCAP recording {0}: {1}")]
    Mcap(String, String),
}

type McapFile = foxglove::McapWriterHandle<std::io::BufWriter<std::fs::File>>;

/// The channels of a session, on one context.
pub struct Hub {
    ctx: Arc<Context>,
    server: Option<foxglove::WebSocketServerHandle>,
    guard: Option<Guard>,
    mcap: Mutex<Option<(String, McapFile)>>,
    json: HashMap<&'static str, Arc<RawChannel>>,
    robot: mpsc::Sender<Robot>,
    /// The robot's joint names, for the joint channels.
    names: Arc<Mutex<Vec<String>>>,
    /// A channel per camera, made when the robot names its cameras (so a client
    /// subscribes before the first frame).
    cameras: Arc<Mutex<HashMap<String, Channel<CompressedImage>>>>,
}

/// The topics of the JSON channels, and what each holds (its schema's title).
const TOPICS: [(&str, &str); 11] = [
    ("/moa/stream", "a line of the session's JSON stream"),
    ("/moa/tree", "a node's status change"),
    ("/moa/counters", "a retry or repeat counter"),
    ("/moa/actions", "an action started or ended"),
    ("/moa/verdicts", "a condition's verdict and its reason"),
    (
        "/moa/robot_edge",
        "a target the robot edge clamped or refused",
    ),
    ("/moa/alerts", "a staff alert, plugin fault or breakpoint"),
    ("/moa/loop", "the control loop's rate and jitter"),
    ("/moa/dialogue", "a question, an answer and who gave it"),
    ("/moa/joints", "joint positions by name"),
    ("/moa/targets", "the commanded joint targets by name"),
];

/// Which typed channel a stream event also goes to.
fn topic_of(event: &str) -> Option<&'static str> {
    Some(match event {
        "TRANSITION" => "/moa/tree",
        "COUNTER" => "/moa/counters",
        "ACTION_STARTED" | "ACTION_ENDED" => "/moa/actions",
        "VERDICT" => "/moa/verdicts",
        "CLAMPED" | "REFUSED" => "/moa/robot_edge",
        "OPERATOR_ALERT"
        | "PLUGIN_FAULT"
        | "PLUGIN_STATUS"
        | "BREAKPOINT_HELD"
        | "BREAKPOINT_RELEASED"
        | "MONITOR_HOOKS"
        | "HOOK_SET"
        | "HOOK_REMOVED"
        | "HOOK_APPLIED"
        | "STOPPED" => "/moa/alerts",
        "LOOP" | "RUN_STARTED" | "RUN_ENDED" => "/moa/loop",
        "QUESTION" | "EXPERT_ASKED" | "EXPERT_REPLIED" | "ANSWER" | "PROPOSED" | "TURN" => {
            "/moa/dialogue"
        }
        _ => return None,
    })
}

/// What the robot side hands the worker thread.
enum Robot {
    Frame(Frame),
    /// (topic, key, run time, values): joint positions or targets.
    Joints(&'static str, &'static str, f64, Vec<f64>),
}

struct Frame {
    t_ns: u64,
    camera: String,
    width: u32,
    height: u32,
    mono: bool,
    data: Vec<u8>,
    /// Set while this camera's frame waits for the encoder; cleared after.
    busy: Arc<AtomicBool>,
}

fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

impl Hub {
    /// A context with the WebSocket server (when `addr`) and the MCAP file
    /// (when `mcap`) as its sinks.
    pub fn start(addr: Option<SocketAddr>, mcap: Option<&Path>) -> Result<Hub, FoxgloveError> {
        let ctx = Context::new();
        let (server, guard) = match addr {
            Some(a) => {
                let (server, guard) = start_guarded(&ctx, a)?;
                (Some(server), Some(guard))
            }
            None => (None, None),
        };
        let mcap = match mcap {
            Some(p) => {
                let shown = p.display().to_string();
                // Uncompressed chunks, as before the reader learned zstd and
                // lz4: the writer's cost on the session stays what the bench measured.
                let options = foxglove::McapWriteOptions::default().compression(None);
                let file = ctx
                    .mcap_writer_with_options(options)
                    .create_new_buffered_file(p)
                    .map_err(|e| FoxgloveError::Mcap(shown.clone(), e.to_string()))?;
                Some((shown, file))
            }
            None => None,
        };
        let mut json = HashMap::new();
        for (topic, title) in TOPICS {
            let schema = serde_json::json!({"type": "object", "title": title}).to_string();
            let ch = ctx
                .channel_builder(topic)
                .message_encoding("json")
                .schema(Schema::new(topic, "jsonschema", schema.into_bytes()))
                .build_raw()
                .map_err(|e| FoxgloveError::Mcap(topic.into(), e.to_string()))?;
            json.insert(topic, ch);
        }
        let (robot, rx) = mpsc::channel::<Robot>();
        let names: Arc<Mutex<Vec<String>>> = Arc::default();
        let cameras: Arc<Mutex<HashMap<String, Channel<CompressedImage>>>> = Arc::default();
        let joints = (json["/moa/joints"].clone(), json["/moa/targets"].clone());
        spawn_robot_worker(ctx.clone(), rx, names.clone(), cameras.clone(), joints);
        Ok(Hub {
            ctx,
            server,
            guard,
            mcap: Mutex::new(mcap),
            json,
            robot,
            names,
            cameras,
        })
    }

    fn log(&self, topic: &str, msg: &[u8], t_ns: u64) {
        if let Some(ch) = self.json.get(topic) {
            ch.log_with_meta(
                msg,
                PartialMetadata {
                    log_time: Some(t_ns),
                },
            );
        }
    }

    /// One event of the session's stream, as serialised: to `/moa/stream`, and
    /// to the typed channel of its `event` name.
    pub fn event(&self, event: &serde_json::Value) {
        let t = now_ns();
        let line = event.to_string();
        self.log("/moa/stream", line.as_bytes(), t);
        if let Some(topic) = event
            .get("event")
            .and_then(|e| e.as_str())
            .and_then(topic_of)
        {
            self.log(topic, line.as_bytes(), t);
        }
    }

    /// Finishes the MCAP file (its summary and index); the server stays.
    pub fn close_recording(&self) -> Result<(), FoxgloveError> {
        let taken = self.mcap.lock().unwrap_or_else(|p| p.into_inner()).take();
        if let Some((shown, file)) = taken {
            file.close()
                .map_err(|e| FoxgloveError::Mcap(shown, e.to_string()))?;
        }
        Ok(())
    }

    /// The robot's side for this hub: joints, targets, camera frames.
    pub fn tap(self: &Arc<Self>) -> Arc<dyn RobotTap> {
        Arc::new(Tap {
            hub: self.clone(),
            last_frame: Mutex::new(HashMap::new()),
        })
    }
}

/// How long the end of a session waits for its Foxglove clients to close.
const SHUTDOWN_WAIT: std::time::Duration = std::time::Duration::from_secs(2);

impl Drop for Hub {
    fn drop(&mut self) {
        if let Err(e) = self.close_recording() {
            tracing::error!("{e}");
        }
        let deadline = std::time::Instant::now() + SHUTDOWN_WAIT;
        if let Some(s) = self.server.take() {
            // Gracefully: the clients get what is queued for them (the run's
            // last events) and a close frame. Dropping the shutdown handle
            // instead aborts them at once, mid-message. Bounded, on a thread
            // outside any async runtime: a client that does not read cannot
            // hold the process.
            let handle = s.stop();
            let (done, finished) = std::sync::mpsc::channel();
            let stopping = std::thread::Builder::new()
                .name("foxglove-stop".into())
                .spawn(move || {
                    handle.wait_blocking();
                    let _ = done.send(());
                });
            if stopping.is_ok() && finished.recv_timeout(SHUTDOWN_WAIT).is_err() {
                tracing::warn!(
                    "Foxglove: the clients did not close within {} s",
                    SHUTDOWN_WAIT.as_secs()
                );
            }
        }
        // After the server, within the same wait: what it sent before it
        // closed (its close frames) passes through the guard.
        if let Some(g) = self.guard.take() {
            g.stop(deadline);
        }
    }
}

/// The server on a loopback port of its own, locked to the guard, and the
/// guard listening on `addr`.
fn start_guarded(
    ctx: &Arc<Context>,
    addr: SocketAddr,
) -> Result<(foxglove::WebSocketServerHandle, Guard), FoxgloveError> {
    // The public port first: in use, it is an error before anything starts.
    let front = listen(addr).map_err(|e| FoxgloveError::Bind(addr, e.to_string()))?;
    let loopback = SocketAddr::from(([127, 0, 0, 1], 0));
    let server = ctx
        .websocket_server()
        .name("moa-console")
        .bind("127.0.0.1", 0)
        .start_blocking()
        .map_err(|e| FoxgloveError::Bind(loopback, e.to_string()))?;
    let inner = SocketAddr::from(([127, 0, 0, 1], server.port()));
    let locked = lock::PeerLock::on(inner.port()).map_err(|e| {
        FoxgloveError::Guard(format!(
            "cannot lock the inner server on {inner} to it: {e}"
        ))
    });
    let guard = locked.and_then(|lock| Guard::start(front, inner, lock));
    match guard {
        Ok(g) => {
            tracing::info!(%addr, %inner, "Foxglove server listening, through its guard");
            Ok((server, g))
        }
        Err(e) => {
            // Dropping the shutdown handle aborts the server's tasks.
            drop(server.stop());
            Err(e)
        }
    }
}

/// A listening socket as tokio's `bind` makes one (SO_REUSEADDR: a port the
/// last session left in TIME_WAIT is taken again), bound here so a port in
/// use is an error in the caller's thread.
fn listen(addr: SocketAddr) -> std::io::Result<std::net::TcpListener> {
    let s = socket2::Socket::new(
        socket2::Domain::for_address(addr),
        socket2::Type::STREAM,
        None,
    )?;
    s.set_reuse_address(true)?;
    s.bind(&addr.into())?;
    s.listen(1024)?;
    s.set_nonblocking(true)?;
    Ok(s.into())
}

/// The guard's thread, with a small runtime of its own; dropping it closes
/// the guard's port and its clients' connections.
struct Guard {
    stop: Option<tokio::sync::oneshot::Sender<std::time::Instant>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Guard {
    fn start(
        front: std::net::TcpListener,
        inner: SocketAddr,
        lock: Arc<lock::PeerLock>,
    ) -> Result<Guard, FoxgloveError> {
        let fail = |e: std::io::Error| FoxgloveError::Guard(e.to_string());
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .map_err(fail)?;
        let (stop, stopped) = tokio::sync::oneshot::channel();
        let thread = std::thread::Builder::new()
            .name("foxglove-guard".into())
            .spawn(move || {
                rt.block_on(async move {
                    match tokio::net::TcpListener::from_std(front) {
                        Ok(front) => guard::serve(front, inner, lock, stopped).await,
                        Err(e) => tracing::error!("Foxglove: the guard cannot listen: {e}"),
                    }
                });
            })
            .map_err(fail)?;
        Ok(Guard {
            stop: Some(stop),
            thread: Some(thread),
        })
    }
}

impl Guard {
    /// Stops accepting, lets the relays finish until `deadline`, and ends.
    fn stop(mut self, deadline: std::time::Instant) {
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(deadline);
        }
    }
}

impl Drop for Guard {
    fn drop(&mut self) {
        // Dropped without a deadline: at once.
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(std::time::Instant::now());
        }
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// Off the control loop: encodes frames to JPEG and logs them, logs joints
/// (an MCAP sink writes to disk as it logs).
fn spawn_robot_worker(
    ctx: Arc<Context>,
    rx: mpsc::Receiver<Robot>,
    names: Arc<Mutex<Vec<String>>>,
    cameras: Arc<Mutex<HashMap<String, Channel<CompressedImage>>>>,
    joints: (Arc<RawChannel>, Arc<RawChannel>),
) {
    let spawned = std::thread::Builder::new()
        .name("foxglove-robot".into())
        .spawn(move || {
            for msg in rx {
                match msg {
                    Robot::Frame(f) => {
                        let jpeg = encode_jpeg(&f);
                        f.busy.store(false, Ordering::Release);
                        if let Some(data) = jpeg {
                            let mut channels = cameras.lock().unwrap_or_else(|p| p.into_inner());
                            log_frame(&ctx, &mut channels, f, data);
                        }
                    }
                    Robot::Joints(topic, key, t, values) => {
                        let names = names.lock().unwrap_or_else(|p| p.into_inner());
                        let by_name: serde_json::Map<String, serde_json::Value> = values
                            .iter()
                            .enumerate()
                            .map(|(i, v)| {
                                let name = names
                                    .get(i)
                                    .cloned()
                                    .unwrap_or_else(|| format!("joint_{i}"));
                                (name, serde_json::json!(v))
                            })
                            .collect();
                        let msg = serde_json::json!({"t": t, key: by_name}).to_string();
                        let ch = if topic == "/moa/joints" {
                            &joints.0
                        } else {
                            &joints.1
                        };
                        ch.log_with_meta(
                            msg.as_bytes(),
                            PartialMetadata {
                                log_time: Some(now_ns()),
                            },
                        );
                    }
                }
            }
        });
    if let Err(e) = spawned {
        tracing::error!("Foxglove: no robot worker ({e}); joints and cameras are not shown");
    }
}

fn log_frame(
    ctx: &Arc<Context>,
    channels: &mut HashMap<String, Channel<CompressedImage>>,
    f: Frame,
    data: Vec<u8>,
) {
    let ch = channels.entry(f.camera.clone()).or_insert_with(|| {
        ctx.channel_builder(format!("/moa/camera/{}", f.camera))
            .build()
    });
    let stamp = foxglove::messages::Timestamp::new_checked(
        (f.t_ns / 1_000_000_000) as u32,
        (f.t_ns % 1_000_000_000) as u32,
    );
    ch.log_with_meta(
        &CompressedImage {
            timestamp: stamp,
            frame_id: f.camera.clone(),
            data: data.into(),
            format: "jpeg".into(),
        },
        PartialMetadata {
            log_time: Some(f.t_ns),
        },
    );
}

fn encode_jpeg(f: &Frame) -> Option<Vec<u8>> {
    crate::exec::observe::jpeg(f.width, f.height, f.mono, &f.data)
        .map_err(|e| tracing::debug!("frame of {} not encoded: {e}", f.camera))
        .ok()
}

struct Tap {
    hub: Arc<Hub>,
    /// Per camera: the run time of its last frame sent, and whether that one
    /// is still being encoded.
    last_frame: Mutex<HashMap<String, (f64, Arc<AtomicBool>)>>,
}

impl RobotTap for Tap {
    fn robot(&self, joint_names: &[String], cameras: &[String]) {
        *self.hub.names.lock().unwrap_or_else(|p| p.into_inner()) = joint_names.to_vec();
        let mut channels = self.hub.cameras.lock().unwrap_or_else(|p| p.into_inner());
        for cam in cameras {
            channels.entry(cam.clone()).or_insert_with(|| {
                self.hub
                    .ctx
                    .channel_builder(format!("/moa/camera/{cam}"))
                    .build()
            });
        }
    }

    fn observed(&self, t: f64, obs: &moa_plugin_api::Observation) {
        let _ = self.hub.robot.send(Robot::Joints(
            "/moa/joints",
            "position",
            t,
            obs.joints.to_vec(),
        ));
        let mut last = self.last_frame.lock().unwrap_or_else(|p| p.into_inner());
        for img in obs.images.iter() {
            let (prev, busy) = last
                .entry(img.camera.to_string())
                .or_insert_with(|| (f64::NEG_INFINITY, Arc::default()));
            let due = t - *prev >= 1.0 / MAX_FPS || t < *prev;
            // A camera whose last frame is still being encoded loses this one:
            // a slow encoder costs frames, never the loop's period.
            if !due || busy.load(Ordering::Acquire) {
                continue;
            }
            *prev = t;
            busy.store(true, Ordering::Release);
            let busy = busy.clone();
            let frame = Frame {
                t_ns: now_ns(),
                camera: img.camera.to_string(),
                width: img.width,
                height: img.height,
                mono: img.encoding == moa_plugin_api::ImageEncoding::Mono8,
                data: img.data.to_vec(),
                busy: busy.clone(),
            };
            if self.hub.robot.send(Robot::Frame(frame)).is_err() {
                busy.store(false, Ordering::Release);
            }
        }
    }

    fn commanded(&self, t: f64, target: &[f64]) {
        let _ = self
            .hub
            .robot
            .send(Robot::Joints("/moa/targets", "target", t, target.to_vec()));
    }
}

/// The most one chunk of a recording may unpack to (its header declares it,
/// and the decoder stops there), and all of them together.
pub const MAX_CHUNK: u64 = 256 << 20;
pub const MAX_UNPACKED: u64 = 4 << 30;

/// The recording's chunks as their headers declare them, before any is unpacked
/// (zstd and lz4, as ROS 2 bags and Foxglove write them): none above
/// [`MAX_CHUNK`], all together at most [`MAX_UNPACKED`]. A file whose records
/// cannot be walked is left to the reader to name.
fn check_chunks(bytes: &[u8]) -> Result<(), String> {
    const CHUNK: u8 = 0x06;
    const DATA_END: u8 = 0x0F;
    let u64_at = |at: usize| -> Option<u64> {
        Some(u64::from_le_bytes(bytes.get(at..at + 8)?.try_into().ok()?))
    };
    let mut at = 8; // the magic
    let mut total = 0u64;
    while let (Some(&op), Some(len)) = (bytes.get(at), u64_at(at + 1)) {
        if op == DATA_END {
            break;
        }
        if op == CHUNK {
            // Start and end times, then the unpacked size.
            let Some(size) = u64_at(at + 9 + 16) else {
                break;
            };
            if size > MAX_CHUNK {
                return Err(format!(
                    "the chunk at byte {at} declares {size} bytes unpacked; at most {MAX_CHUNK}"
                ));
            }
            total = total.saturating_add(size);
            if total > MAX_UNPACKED {
                return Err(format!("the chunks up to byte {at} unpack to {total} bytes; at most {MAX_UNPACKED} in all"));
            }
        }
        let Some(next) = usize::try_from(len)
            .ok()
            .and_then(|l| (at + 9).checked_add(l))
        else {
            break;
        };
        at = next;
    }
    Ok(())
}

/// The session stream recorded in an MCAP file (`/moa/stream`), as JSON lines.
pub fn stream_lines(path: &Path) -> Result<String, String> {
    let size = std::fs::metadata(path)
        .map_err(|e| format!("{}: {e}", path.display()))?
        .len();
    if size > MAX_RECORDING {
        return Err(format!(
            "{}: {size} bytes; a recording is read whole, and at most {MAX_RECORDING} bytes",
            path.display()
        ));
    }
    let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    check_chunks(&bytes).map_err(|why| format!("{}: {why}", path.display()))?;
    let mut out = String::new();
    let stream = mcap::MessageStream::new(&bytes)
        .map_err(|e| format!("{}: not an MCAP file: {e}", path.display()))?;
    for m in stream {
        let m = m.map_err(|e| format!("{}: {e}", path.display()))?;
        if m.channel.topic == "/moa/stream" {
            out.push_str(&String::from_utf8_lossy(&m.data));
            out.push('\n');
        }
    }
    if out.is_empty() {
        return Err(format!(
            "{}: no /moa/stream channel: not a moa-console recording",
            path.display()
        ));
    }
    Ok(out)
}

#[cfg(test)]
mod recorded_elsewhere {
    use super::*;

    /// A recording as another tool writes one: the stream's lines on
    /// /moa/stream, beside a channel of its own, in chunks `compression` packs.
    fn recording(compression: Option<mcap::Compression>, lines: &[&str]) -> Vec<u8> {
        let mut cur = std::io::Cursor::new(Vec::new());
        let mut w = mcap::WriteOptions::new()
            .compression(compression)
            .chunk_size(Some(64))
            .create(&mut cur)
            .unwrap();
        let schema = w.add_schema("moa", "jsonschema", b"{}").unwrap();
        let stream = w
            .add_channel(schema, "/moa/stream", "json", &Default::default())
            .unwrap();
        let other = w
            .add_channel(0, "/rosout", "cdr", &Default::default())
            .unwrap();
        for (k, line) in lines.iter().enumerate() {
            for (channel_id, data) in [(stream, line.as_bytes()), (other, &[0u8; 40][..])] {
                let header = mcap::records::MessageHeader {
                    channel_id,
                    sequence: k as u32,
                    log_time: k as u64,
                    publish_time: k as u64,
                };
                w.write_to_known_channel(&header, data).unwrap();
            }
        }
        w.finish().unwrap();
        drop(w);
        cur.into_inner()
    }

    const LINES: [&str; 3] = [
        r#"{"event":"STREAM","version":1,"command":"exec"}"#,
        r#"{"t":0.0,"event":"TRANSITION","uid":1,"id":"Sequence","from":"IDLE","to":"RUNNING"}"#,
        r#"{"t":0.5,"event":"TRANSITION","uid":1,"id":"Sequence","from":"RUNNING","to":"SUCCESS"}"#,
    ];

    #[test]
    fn zstd_and_lz4_chunks_are_unpacked() {
        let dir = tempfile::tempdir().unwrap();
        for (name, c) in [
            ("zstd", Some(mcap::Compression::Zstd)),
            ("lz4", Some(mcap::Compression::Lz4)),
            ("none", None),
        ] {
            let bytes = recording(c, &LINES);
            if c.is_some() {
                let packed = name;
                assert!(
                    bytes.windows(packed.len()).any(|w| w == packed.as_bytes()),
                    "{name}: a {packed} chunk"
                );
            }
            let p = dir.path().join(format!("{name}.mcap"));
            std::fs::write(&p, &bytes).unwrap();
            assert_eq!(stream_lines(&p).unwrap(), LINES.join("\n") + "\n", "{name}");
        }
    }

    #[test]
    fn a_chunk_declaring_more_than_the_bound_unpacked_is_refused_before_it_is() {
        let dir = tempfile::tempdir().unwrap();
        let mut bytes = recording(Some(mcap::Compression::Zstd), &LINES);
        // The first chunk record: opcode 0x06 after the magic and the header record.
        let header_len = u64::from_le_bytes(bytes[9..17].try_into().unwrap()) as usize;
        let chunk = 8 + 9 + header_len;
        assert_eq!(bytes[chunk], 0x06, "a chunk follows the header");
        bytes[chunk + 25..chunk + 33].copy_from_slice(&(1u64 << 40).to_le_bytes());
        let p = dir.path().join("bomb.mcap");
        std::fs::write(&p, &bytes).unwrap();
        let e = stream_lines(&p).unwrap_err();
        assert_eq!(
            e,
            format!(
                "{}: the chunk at byte {chunk} declares 1099511627776 bytes unpacked; at most {MAX_CHUNK}",
                p.display()
            )
        );
    }
}
