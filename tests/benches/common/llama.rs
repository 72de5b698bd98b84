//! llama.cpp's `llama-server` (`target/llama-server`, `make llama-server`) as a
//! child of a bench: started on a GGUF on a free port of 127.0.0.1, waited for
//! until `/health` answers, killed when dropped.

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

pub struct Server {
    child: Child,
    pub url: String,
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// `target/llama-server` serving `gguf` under the alias `alias` with a context
/// of `ctx` tokens; None (said on stderr) where it is not built or not ready.
pub fn start(root: &Path, gguf: &Path, ctx: u32, alias: &str) -> Option<Server> {
    let exe = root.join("target/llama-server");
    if !exe.is_file() {
        return None;
    }
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .ok()?
        .local_addr()
        .ok()?
        .port();
    let child = Command::new(&exe)
        .arg("-m")
        .arg(gguf)
        .args(["--host", "127.0.0.1", "--port", &port.to_string()])
        .args(["-c", &ctx.to_string(), "-np", "1", "-a", alias])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .ok()?;
    let server = Server {
        child,
        url: format!("http://127.0.0.1:{port}/v1"),
    };
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(120) {
        if health(port) {
            return Some(server);
        }
        std::thread::sleep(Duration::from_millis(250));
    }
    eprintln!("target/llama-server did not answer /health in 120 s");
    None
}

fn health(port: u16) -> bool {
    use std::io::{Read, Write};
    let Ok(mut s) = std::net::TcpStream::connect(("127.0.0.1", port)) else {
        return false;
    };
    let _ = s.set_read_timeout(Some(Duration::from_secs(2)));
    if s.write_all(b"GET /health HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n")
        .is_err()
    {
        return false;
    }
    let mut reply = String::new();
    let _ = s.read_to_string(&mut reply);
    reply.starts_with("HTTP/1.1 200")
}
