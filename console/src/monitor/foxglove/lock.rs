//! The Foxglove server behind the guard listens on a loopback port of its
//! own, where any local process could reach it past the guard's bounds: the
//! `foxglove` crate (0.30) binds TCP only and has no say over which peer it
//! accepts (no header, path or token it checks beyond its subprotocol). So the
//! kernel refuses the others: a classic BPF socket filter on the server's
//! listening socket passes only segments from 127.0.0.1 and from a source port
//! the guard holds bound for one of its connections. While the guard holds a
//! port bound, no other socket can send from it (no SO_REUSEADDR or
//! SO_REUSEPORT here); a connection refused so never completes (its SYN is
//! dropped). Forging segments needs CAP_NET_RAW.

use socket2::{SockFilter, SockRef};
use std::collections::BTreeSet;
use std::io;
use std::net::{Ipv4Addr, SocketAddr, SocketAddrV4};
use std::os::fd::{BorrowedFd, OwnedFd, RawFd};
use std::sync::{Arc, Mutex, MutexGuard};
use tokio::net::{TcpSocket, TcpStream};

/// The listening socket of a server in this process, admitting only the
/// connections made through [`PeerLock::connect`].
pub struct PeerLock {
    /// A copy of the server's descriptor: the same socket, so its filter.
    listener: OwnedFd,
    /// The source ports (on 127.0.0.1) that may connect.
    admitted: Mutex<BTreeSet<u16>>,
}

/// A connection through the lock. Its port leaves the filter before its
/// socket closes (so the port is never free while still admitted).
pub struct Admitted {
    lock: Arc<PeerLock>,
    port: u16,
    stream: Option<TcpStream>,
}

impl Admitted {
    pub fn stream(&mut self) -> &mut TcpStream {
        self.stream
            .as_mut()
            .expect("an admitted connection has its stream")
    }
}

impl Drop for Admitted {
    fn drop(&mut self) {
        let mut set = self.lock.lock();
        set.remove(&self.port);
        if let Err(e) = self.lock.apply(&set) {
            tracing::error!("Foxglove: the inner listener's filter: {e}");
        }
        // The stream closes after this, with the fields.
    }
}

impl PeerLock {
    /// Locks this process's listening socket on 127.0.0.1:`port`: from now on
    /// no one connects to it until admitted.
    pub fn on(port: u16) -> io::Result<Arc<PeerLock>> {
        let lock = PeerLock {
            listener: find_listener(port)?,
            admitted: Mutex::default(),
        };
        lock.apply(&BTreeSet::new())?;
        Ok(Arc::new(lock))
    }

    fn lock(&self) -> MutexGuard<'_, BTreeSet<u16>> {
        self.admitted.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Connects to `to` (the locked server) from a loopback port of its own,
    /// admitted for as long as the connection lives.
    pub async fn connect(self: &Arc<Self>, to: SocketAddr) -> io::Result<Admitted> {
        let socket = TcpSocket::new_v4()?;
        socket.bind(SocketAddr::from((Ipv4Addr::LOCALHOST, 0)))?;
        let port = socket.local_addr()?.port();
        {
            let mut set = self.lock();
            set.insert(port);
            if let Err(e) = self.apply(&set) {
                set.remove(&port);
                return Err(e);
            }
        }
        // From here a failure takes the port off the filter again (drop).
        let mut admitted = Admitted {
            lock: self.clone(),
            port,
            stream: None,
        };
        admitted.stream = Some(socket.connect(to).await?);
        Ok(admitted)
    }

    /// The filter for `ports`: an IPv4 source of 127.0.0.1 and a TCP source
    /// port among them pass, nothing else does. A TCP socket's filter sees a
    /// segment from its TCP header on (offset 0: the source port), and its IP
    /// header at `SKF_NET_OFF`.
    fn apply(&self, ports: &BTreeSet<u16>) -> io::Result<()> {
        const LD_W: u16 = (libc::BPF_LD | libc::BPF_W | libc::BPF_ABS) as u16;
        const LD_H: u16 = (libc::BPF_LD | libc::BPF_H | libc::BPF_ABS) as u16;
        const JEQ: u16 = (libc::BPF_JMP | libc::BPF_JEQ | libc::BPF_K) as u16;
        const RET: u16 = (libc::BPF_RET | libc::BPF_K) as u16;
        // Jump offsets are a byte: the guard admits far fewer.
        let n = u8::try_from(ports.len())
            .ok()
            .filter(|n| *n < u8::MAX)
            .ok_or_else(|| io::Error::other(format!("{} ports to admit", ports.len())))?;
        let mut prog = vec![
            SockFilter::new(LD_W, 0, 0, (libc::SKF_NET_OFF + 12) as u32),
            SockFilter::new(JEQ, 0, n + 1, u32::from(Ipv4Addr::LOCALHOST)),
            SockFilter::new(LD_H, 0, 0, 0),
        ];
        for (i, port) in ports.iter().enumerate() {
            prog.push(SockFilter::new(JEQ, n - i as u8, 0, u32::from(*port)));
        }
        prog.push(SockFilter::new(RET, 0, 0, 0));
        prog.push(SockFilter::new(RET, 0, 0, u32::MAX));
        SockRef::from(&self.listener).attach_filter(&prog)
    }
}

/// A copy of the descriptor of this process's TCP listening socket bound to
/// 127.0.0.1:`port`.
fn find_listener(port: u16) -> io::Result<OwnedFd> {
    let want = SocketAddr::V4(SocketAddrV4::new(Ipv4Addr::LOCALHOST, port));
    for entry in std::fs::read_dir("/proc/self/fd")? {
        let Some(fd) = entry
            .ok()
            .and_then(|e| e.file_name().to_str()?.parse::<RawFd>().ok())
        else {
            continue;
        };
        // SAFETY: only duplicated here. A number closed meanwhile fails the
        // dup (EBADF); one reused meanwhile is another file, refused below on
        // the copy, which cannot change under us.
        let Ok(copy) = unsafe { BorrowedFd::borrow_raw(fd) }.try_clone_to_owned() else {
            continue;
        };
        let s = SockRef::from(&copy);
        let listening = s.is_listener().unwrap_or(false)
            && s.r#type().ok() == Some(socket2::Type::STREAM)
            && s.local_addr().ok().and_then(|a| a.as_socket()) == Some(want);
        if listening {
            return Ok(copy);
        }
    }
    Err(io::Error::new(
        io::ErrorKind::NotFound,
        format!("no listening socket on {want} in this process"),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A stranger's connection never completes, nor one from another
    /// loopback address with an admitted port, while the admitted ones do.
    /// Checked by what the listener accepted, not by a timer: loopback
    /// handles a SYN within the connect call, so one that passed would be
    /// queued before the admitted connection that followed it.
    #[test]
    fn only_an_admitted_socket_connects() {
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .unwrap();
        let socket = || {
            let s = socket2::Socket::new(socket2::Domain::IPV4, socket2::Type::STREAM, None);
            let s = s.unwrap();
            s.set_nonblocking(true).unwrap();
            s
        };
        rt.block_on(async {
            let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
            listener.set_nonblocking(true).unwrap();
            let at = listener.local_addr().unwrap();
            let lock = PeerLock::on(at.port()).unwrap();
            let stranger = socket();
            let _ = stranger.connect(&at.into());
            let first = lock.connect(at).await.unwrap();
            let (_, from) = listener.accept().expect("the admitted connection");
            assert_eq!(from.port(), first.port);
            // Bound to 127.0.0.2 with the admitted port (the kernel allows it
            // once that one is connected from 127.0.0.1).
            let spoof = socket();
            if spoof
                .bind(&SocketAddr::from(([127, 0, 0, 2], first.port)).into())
                .is_ok()
            {
                let _ = spoof.connect(&at.into());
            }
            let second = lock.connect(at).await.unwrap();
            let (_, from) = listener.accept().expect("the second admitted connection");
            assert_eq!(from.port(), second.port);
            assert_eq!(
                listener.accept().map(|_| ()).unwrap_err().kind(),
                io::ErrorKind::WouldBlock,
                "nothing else was accepted"
            );
            assert!(
                stranger.peer_addr().is_err(),
                "the stranger never connected"
            );
            // A port leaves the filter when its connection ends.
            drop(first);
            assert_eq!(*lock.lock(), BTreeSet::from([second.port]));
        });
    }
}
