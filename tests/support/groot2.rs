//! A Groot2 client (ZeroMQ REQ), as Groot2 asks a server.

/// A REQ client on its own runtime.
pub struct Client {
    rt: tokio::runtime::Runtime,
    sock: zeromq::ReqSocket,
}

impl Client {
    pub fn connect(port: u16) -> Client {
        use zeromq::Socket;
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .expect("runtime");
        let mut sock = zeromq::ReqSocket::new();
        rt.block_on(sock.connect(&format!("tcp://127.0.0.1:{port}")))
            .expect("connects");
        Client { rt, sock }
    }

    pub fn ask_raw(&mut self, frames: Vec<Vec<u8>>) -> Vec<Vec<u8>> {
        use zeromq::{SocketRecv, SocketSend};
        let msg = zeromq::ZmqMessage::try_from(
            frames
                .into_iter()
                .map(bytes::Bytes::from)
                .collect::<Vec<_>>(),
        )
        .expect("frames");
        let sock = &mut self.sock;
        self.rt.block_on(async {
            sock.send(msg).await.expect("request sent");
            let reply = tokio::time::timeout(std::time::Duration::from_secs(5), sock.recv())
                .await
                .expect("a reply within 5 s")
                .expect("reply");
            reply.into_vec().into_iter().map(|b| b.to_vec()).collect()
        })
    }

    pub fn ask(&mut self, letter: u8, payload: Option<&[u8]>) -> Vec<Vec<u8>> {
        let mut frames = vec![vec![2, letter, 0x44, 0x33, 0x22, 0x11]];
        frames.extend(payload.map(|p| p.to_vec()));
        self.ask_raw(frames)
    }

    /// HOOK_INSERT of one hook: `mode` 0 a breakpoint, 1 a replace hook.
    pub fn insert_hook(&mut self, uid: u32, position: u8, mode: u8, desired: &str) -> Vec<Vec<u8>> {
        let hook = serde_json::json!({
            "enabled": true, "uid": uid, "mode": mode, "once": false,
            "desired_status": desired, "position": position,
        });
        self.ask(b'I', Some(hook.to_string().as_bytes()))
    }

    /// BREAKPOINT_UNLOCK: go on (SKIPPED: tick the node) and remove it.
    pub fn unlock(&mut self, uid: u32, position: u8, desired: &str) -> Vec<Vec<u8>> {
        let j = serde_json::json!({
            "uid": uid, "position": position, "desired_status": desired, "remove_when_done": true,
        });
        self.ask(b'U', Some(j.to_string().as_bytes()))
    }
}
