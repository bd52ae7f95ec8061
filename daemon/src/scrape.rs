//! The HTTP side of the metrics exporter: one thread, non-blocking sockets, a bounded set of
//! connections.
//!
//! A scrape is a GET of a few hundred bytes, so a connection that sends more than [`MAX_HEAD`]
//! bytes, or takes longer than [`IO_TIMEOUT`], is dropped, and past [`MAX_CONNECTIONS`] the
//! oldest goes. tiny_http, used before, started a thread per connection and held each forever:
//! idle connections used up the daemon's file descriptors (its predictions then failed too), a
//! 400 MiB request line took 400 MB of memory, and a client that never read its answers blocked
//! every scrape and the daemon's shutdown. Here abuse costs scrapers at most a retry.

use std::collections::VecDeque;
use std::io::{ErrorKind, Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use tracing::warn;

/// The longest request head (request line and headers) read.
pub const MAX_HEAD: usize = 8 * 1024;
/// How long a connection may take to send its request head.
pub const IO_TIMEOUT: Duration = Duration::from_secs(2);
/// Connections held at once; a new one beyond closes the oldest.
pub const MAX_CONNECTIONS: usize = 32;
/// How long writing an answer may block: it fits a fresh socket's send buffer.
const WRITE_TIMEOUT: Duration = Duration::from_millis(100);
/// Sleep between sweeps: short while requests are arriving, longer when nothing is open.
const SWEEP: Duration = Duration::from_millis(5);
const IDLE: Duration = Duration::from_millis(50);
/// Failed accepts (out of descriptors, say) are logged at most this often.
const WARN_EVERY: Duration = Duration::from_secs(10);

/// An answer: status line, content type and body.
#[derive(Debug)]
pub struct Answer {
    pub status: &'static str,
    pub content_type: &'static str,
    pub body: String,
}

impl Answer {
    fn text(status: &'static str, body: &str) -> Self {
        Self { status, content_type: "text/plain; charset=utf-8", body: body.into() }
    }
}

/// Binds `addr` (an error names it); the bound address (its port when 0 was asked for).
pub fn bind(addr: SocketAddr) -> anyhow::Result<(TcpListener, SocketAddr)> {
    let listener = TcpListener::bind(addr)
        .and_then(|l| l.set_nonblocking(true).map(|()| l))
        .map_err(|e| anyhow::anyhow!("--metrics-addr {addr}: cannot listen there: {e}"))?;
    let bound = listener.local_addr().unwrap_or(addr);
    Ok((listener, bound))
}

/// Answers connections with `metrics` for `GET /metrics` until `stop` is set.
pub fn serve(listener: &TcpListener, stop: &AtomicBool, metrics: impl Fn() -> Answer) {
    let mut open: VecDeque<Connection> = VecDeque::new();
    let mut warned: Option<Instant> = None;
    while !stop.load(Ordering::Relaxed) {
        loop {
            match listener.accept() {
                Ok((stream, _)) => {
                    if stream.set_nonblocking(true).is_ok() {
                        if open.len() == MAX_CONNECTIONS {
                            open.pop_front();
                        }
                        open.push_back(Connection { stream, head: Vec::new(), since: Instant::now() });
                    }
                }
                Err(e) if e.kind() == ErrorKind::WouldBlock => break,
                Err(e) => {
                    if warned.is_none_or(|t| t.elapsed() >= WARN_EVERY) {
                        warn!("metrics server: accepting a connection failed: {e}");
                        warned = Some(Instant::now());
                    }
                    break;
                }
            }
        }
        open.retain_mut(|c| c.progress(&metrics));
        std::thread::sleep(if open.is_empty() { IDLE } else { SWEEP });
    }
}

/// One connection, reading its request head.
struct Connection {
    stream: TcpStream,
    head: Vec<u8>,
    since: Instant,
}

impl Connection {
    /// Reads what has arrived and answers a complete (or too long) head; whether to keep it.
    fn progress(&mut self, metrics: &impl Fn() -> Answer) -> bool {
        let mut chunk = [0u8; 1024];
        // A client may send its request and close its side at once (`nc`): answer it still.
        let mut closed = false;
        loop {
            match self.stream.read(&mut chunk) {
                Ok(0) => {
                    closed = true;
                    break;
                }
                Ok(n) => self.head.extend_from_slice(&chunk[..n]),
                Err(e) if e.kind() == ErrorKind::WouldBlock => break,
                Err(_) => return false,
            }
            if self.head.len() > MAX_HEAD || complete(&self.head) {
                break;
            }
        }
        if self.head.len() > MAX_HEAD {
            let answer = Answer::text("431 Request Header Fields Too Large", "request too large\n");
            self.send("", &answer);
            return false;
        }
        if complete(&self.head) {
            let (method, answer) = route(&self.head, metrics);
            let method = method.to_string();
            self.send(&method, &answer);
            return false;
        }
        !closed && self.since.elapsed() < IO_TIMEOUT
    }

    /// Writes the answer (the body unless `method` is HEAD); the connection is closed after.
    fn send(&mut self, method: &str, answer: &Answer) {
        let head = format!(
            "HTTP/1.1 {}\r\nContent-Type: {}\r\nContent-Length: {}\r\nConnection: close\r\n\r\n",
            answer.status,
            answer.content_type,
            answer.body.len()
        );
        let body = if method == "HEAD" { "" } else { answer.body.as_str() };
        let sent = self
            .stream
            .set_nonblocking(false)
            .and_then(|()| self.stream.set_write_timeout(Some(WRITE_TIMEOUT)))
            .and_then(|()| self.stream.write_all(head.as_bytes()))
            .and_then(|()| self.stream.write_all(body.as_bytes()));
        if let Err(e) = sent {
            if !matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut | ErrorKind::BrokenPipe) {
                warn!("metrics server: answering a scrape failed: {e}");
            }
        }
    }
}

fn complete(head: &[u8]) -> bool {
    head.windows(4).any(|w| w == b"\r\n\r\n")
}

/// The method and the answer for a request head.
fn route<'h>(head: &'h [u8], metrics: &impl Fn() -> Answer) -> (&'h str, Answer) {
    let line = head.split(|&b| b == b'\r').next().and_then(|l| std::str::from_utf8(l).ok());
    let mut parts = line.unwrap_or("").split(' ');
    let (method, path, version) = (parts.next(), parts.next(), parts.next());
    match (method, path, version) {
        (Some(m @ ("GET" | "HEAD")), Some("/metrics"), Some(v)) if v.starts_with("HTTP/") => (m, metrics()),
        (Some(m @ ("GET" | "HEAD")), Some(_), Some(v)) if v.starts_with("HTTP/") => {
            (m, Answer::text("404 Not Found", "not found: the metrics are at /metrics\n"))
        }
        (Some(m), Some(_), Some(v)) if v.starts_with("HTTP/") && !m.is_empty() => {
            (m, Answer::text("405 Method Not Allowed", "only GET and HEAD are served\n"))
        }
        _ => ("", Answer::text("400 Bad Request", "not an HTTP request\n")),
    }
}
