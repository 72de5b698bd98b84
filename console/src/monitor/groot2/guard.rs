//! A guard in front of the ZeroMQ sockets: clients connect here, and their
//! bytes reach the sockets only frame by frame, each at most [`MAX_FRAME`].
//!
//! The `zeromq` crate reserves a frame's declared length before reading it, so
//! one client declaring a huge frame would make the console allocate it (and
//! abort). Here the ZMTP 3 framing is read as it passes (a 64-byte greeting,
//! then frames: a flags byte, a 1- or 8-byte big-endian length, the body); a
//! frame over the limit closes that client's connection, and nothing else.

use std::net::SocketAddr;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};

/// The largest frame a client may send: a Groot2 request is a 6-byte header
/// and a short JSON or name list.
pub const MAX_FRAME: u64 = 1 << 20;
const GREETING: usize = 64;
const LONG: u8 = 0x02;

/// Accepts clients on `listener` and relays each to `inner` until it leaves.
pub async fn serve(listener: TcpListener, inner: SocketAddr) {
    loop {
        let Ok((client, from)) = listener.accept().await else {
            tokio::time::sleep(std::time::Duration::from_millis(10)).await;
            continue;
        };
        tokio::spawn(async move {
            if let Err(e) = relay(client, inner).await {
                tracing::debug!(%from, "Groot2 client dropped: {e}");
            }
        });
    }
}

async fn relay(client: TcpStream, inner: SocketAddr) -> std::io::Result<()> {
    let server = TcpStream::connect(inner).await?;
    let (mut from_client, mut to_client) = client.into_split();
    let (mut from_server, mut to_server) = server.into_split();
    let down = tokio::io::copy(&mut from_server, &mut to_client);
    let up = async {
        checked_copy(&mut from_client, &mut to_server).await?;
        to_server.shutdown().await
    };
    // Either side ending ends the relay.
    tokio::select! {
        r = down => r.map(drop),
        r = up => r,
    }
}

/// Copies ZMTP from a client, refusing a frame longer than [`MAX_FRAME`].
async fn checked_copy(
    from: &mut (impl AsyncReadExt + Unpin),
    to: &mut (impl AsyncWriteExt + Unpin),
) -> std::io::Result<()> {
    let mut greeting = [0u8; GREETING];
    from.read_exact(&mut greeting).await?;
    to.write_all(&greeting).await?;
    let mut body = vec![0u8; 64 * 1024];
    loop {
        let mut flags = [0u8; 1];
        if from.read(&mut flags).await? == 0 {
            return Ok(());
        }
        let len = if flags[0] & LONG != 0 {
            let mut l = [0u8; 8];
            from.read_exact(&mut l).await?;
            to.write_all(&flags).await?;
            to.write_all(&l).await?;
            u64::from_be_bytes(l)
        } else {
            let mut l = [0u8; 1];
            from.read_exact(&mut l).await?;
            to.write_all(&flags).await?;
            to.write_all(&l).await?;
            u64::from(l[0])
        };
        if len > MAX_FRAME {
            return Err(std::io::Error::new(
                std::io::ErrorKind::InvalidData,
                format!("a frame of {len} bytes (at most {MAX_FRAME})"),
            ));
        }
        let mut left = len as usize;
        while left > 0 {
            let n = left.min(body.len());
            from.read_exact(&mut body[..n]).await?;
            to.write_all(&body[..n]).await?;
            left -= n;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frames(parts: &[(u8, &[u8])]) -> Vec<u8> {
        let mut v = vec![0u8; GREETING];
        for (flags, body) in parts {
            if body.len() > 255 {
                v.push(flags | LONG);
                v.extend_from_slice(&(body.len() as u64).to_be_bytes());
            } else {
                v.push(*flags);
                v.push(body.len() as u8);
            }
            v.extend_from_slice(body);
        }
        v
    }

    #[test]
    fn frames_pass_whole_and_a_huge_declared_one_ends_the_relay() {
        let rt = tokio::runtime::Builder::new_current_thread()
            .build()
            .unwrap();
        rt.block_on(async {
            let big = vec![7u8; 300];
            let ok = frames(&[(0x04, b"READY"), (0x01, b""), (0, &big)]);
            let mut out = Vec::new();
            checked_copy(&mut ok.as_slice(), &mut out).await.unwrap();
            assert_eq!(out, ok);
            let mut bad = vec![0u8; GREETING];
            bad.push(LONG);
            bad.extend_from_slice(&u64::MAX.to_be_bytes());
            let mut out = Vec::new();
            let e = checked_copy(&mut bad.as_slice(), &mut out)
                .await
                .unwrap_err();
            assert!(e.to_string().contains("at most"), "{e}");
        });
    }
}
