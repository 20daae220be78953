//! A small HTTP/1.1 server on `std::net`: GET (and HEAD) of a few resources,
//! `Connection: close`.
//!
//! One event loop owns every socket, non-blocking: it accepts, reads request
//! heads, and writes responses. A request whose head is complete goes to one
//! of [`WORKERS`] threads that run the handler (the pictures take a while to
//! draw); the loop writes the response the worker hands back. So a client
//! that trickles its request, or never reads its response, costs one entry in
//! the loop's table and never a thread or a slot that a complete request needs:
//!
//! - the whole head must arrive within [`HEAD_TIMEOUT`] of the connection
//!   (then `408`), the whole response must be taken within [`WRITE_TIMEOUT`];
//! - when the table ([`MAX_CONNECTIONS`]) is full, the connection that has
//!   waited longest for its head is dropped to make room;
//! - malformed requests get their status at once: `400` (including a TLS
//!   hello sent to this plain-HTTP port), `405`, `414`, `431`, `505`.
//!
//! Why no crate: the page needs GET on localhost and nothing else of HTTP,
//! and this is a few hundred lines with no dependency to audit. The obvious
//! small blocking crate (tiny_http 0.12) reads each connection on a pooled
//! thread with no deadline for the whole head, the design that let trickling
//! clients lock the page out (issue 12); hyper-based servers would bring
//! tokio into the live view.

use std::collections::VecDeque;
use std::io::{ErrorKind, Read, Write};
use std::net::{Shutdown, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{self, Receiver, Sender, SyncSender, TrySendError};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// What answers a request: `(path, query) -> response`.
pub type Handler = Arc<dyn Fn(&str, &str) -> Response + Send + Sync>;

/// The whole request head must arrive within this time of the connection.
pub const HEAD_TIMEOUT: Duration = Duration::from_secs(5);
/// The whole response must be taken by the client within this time.
pub const WRITE_TIMEOUT: Duration = Duration::from_secs(10);
/// Connections held at once (reading, being answered or closing).
pub const MAX_CONNECTIONS: usize = 256;
/// Longest request line (method, target, version) accepted; longer is `414`.
pub const MAX_REQUEST_LINE: usize = 8 * 1024;
/// Longest request head (request line plus headers) accepted; longer is `431`.
pub const MAX_HEAD: usize = 16 * 1024;
/// Threads running the handler.
pub const WORKERS: usize = 4;
/// Complete requests waiting for a worker; more get `503`.
const QUEUE: usize = 64;
/// After a response, how long unread input is drained before closing (a
/// close with unread input resets the connection, and the client may lose
/// the response, e.g. a `414` sent before the rest of a long line was read).
const LINGER: Duration = Duration::from_secs(1);
/// Sleep of the loop when nothing happened (while connections are open / idle).
const TICK_BUSY: Duration = Duration::from_millis(5);
const TICK_IDLE: Duration = Duration::from_millis(20);

/// The server's limits ([`Limits::default`] is what `live-view` uses; tests
/// shrink them).
#[derive(Debug, Clone)]
pub struct Limits {
    /// See [`HEAD_TIMEOUT`].
    pub head_timeout: Duration,
    /// See [`WRITE_TIMEOUT`].
    pub write_timeout: Duration,
    /// See [`MAX_CONNECTIONS`].
    pub max_connections: usize,
    /// See [`MAX_REQUEST_LINE`].
    pub max_request_line: usize,
    /// See [`MAX_HEAD`].
    pub max_head: usize,
    /// See [`WORKERS`].
    pub workers: usize,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            head_timeout: HEAD_TIMEOUT,
            write_timeout: WRITE_TIMEOUT,
            max_connections: MAX_CONNECTIONS,
            max_request_line: MAX_REQUEST_LINE,
            max_head: MAX_HEAD,
            workers: WORKERS,
        }
    }
}

/// A response.
#[derive(Debug, Clone)]
pub struct Response {
    /// Status code.
    pub status: u16,
    /// `Content-Type`.
    pub content_type: &'static str,
    /// Body.
    pub body: Arc<Vec<u8>>,
    /// Extra header lines (`Name: value`).
    pub headers: Vec<String>,
}

impl Response {
    /// A response with a body.
    pub fn new(status: u16, content_type: &'static str, body: impl Into<Vec<u8>>) -> Self {
        Self {
            status,
            content_type,
            body: Arc::new(body.into()),
            headers: Vec::new(),
        }
    }

    /// A plain-text response.
    pub fn text(status: u16, body: impl Into<String>) -> Self {
        Self::new(
            status,
            "text/plain; charset=utf-8",
            body.into().into_bytes(),
        )
    }

    /// Status line and headers (`Content-Length` of the body, also for HEAD).
    fn head_bytes(&self) -> Vec<u8> {
        let mut h = format!(
            "HTTP/1.1 {} {}\r\nContent-Type: {}\r\nContent-Length: {}\r\nCache-Control: no-store\r\nConnection: close\r\n",
            self.status,
            reason(self.status),
            self.content_type,
            self.body.len()
        );
        for l in &self.headers {
            h.push_str(l);
            h.push_str("\r\n");
        }
        h.push_str("\r\n");
        h.into_bytes()
    }
}

fn reason(status: u16) -> &'static str {
    match status {
        200 => "OK",
        204 => "No Content",
        400 => "Bad Request",
        404 => "Not Found",
        405 => "Method Not Allowed",
        408 => "Request Timeout",
        414 => "URI Too Long",
        431 => "Request Header Fields Too Large",
        500 => "Internal Server Error",
        503 => "Service Unavailable",
        505 => "HTTP Version Not Supported",
        _ => "Error",
    }
}

/// A complete, valid GET or HEAD request.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Request {
    /// Path of the target (before `?`).
    pub path: String,
    /// Query of the target (after `?`, may be empty).
    pub query: String,
    /// HEAD: answer without the body.
    pub head_only: bool,
}

/// What the bytes received so far make of a request head.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Head {
    /// Not complete yet: wait for more.
    Incomplete,
    /// A complete request.
    Request(Request),
    /// Answer with this status and message, then close.
    Reject(u16, &'static str),
}

/// `tchar` of RFC 9110 (method and header-name characters).
fn is_tchar(c: u8) -> bool {
    c.is_ascii_alphanumeric() || b"!#$%&'*+-.^_`|~".contains(&c)
}

fn strip_cr(l: &[u8]) -> &[u8] {
    l.strip_suffix(b"\r").unwrap_or(l)
}

/// Parse a request head from the start of `buf`. Lines end in CRLF or a
/// bare LF (RFC 9112 §2.2 lets a recipient accept LF alone); a request line
/// without a version (`GET /`, the HTTP/0.9 form) has no headers and is
/// complete at its end. Limits: request line `max_request_line` (`414`),
/// whole head `max_head` (`431`); both are checked as bytes arrive, so an
/// over-long request is refused without waiting for its end.
pub fn parse_head(buf: &[u8], limits: &Limits) -> Head {
    // Empty lines before the request line are ignored (RFC 9112 §2.2).
    let Some(start) = buf.iter().position(|&c| c != b'\r' && c != b'\n') else {
        return if buf.len() > 64 {
            Head::Reject(400, "empty request\n")
        } else {
            Head::Incomplete
        };
    };
    let b = &buf[start..];
    if !is_tchar(b[0]) {
        // 0x16 is a TLS handshake record: someone opened https://.
        return Head::Reject(
            400,
            "not an HTTP request (TLS?): this server speaks plain http://\n",
        );
    }
    let line_end = b.iter().position(|&c| c == b'\n');
    let line = strip_cr(&b[..line_end.unwrap_or(b.len())]);
    if line.iter().any(|&c| c < 0x20 || c >= 0x7f) {
        return Head::Reject(400, "control or non-ASCII byte in the request line\n");
    }
    if line.len() > limits.max_request_line {
        return Head::Reject(414, "request line (URI) too long\n");
    }
    let Some(line_end) = line_end else {
        return Head::Incomplete;
    };
    // ASCII checked above.
    let line = String::from_utf8_lossy(line);
    let parts: Vec<&str> = line.split(' ').collect();
    let (method, target, version) = match parts[..] {
        [m, t] => (m, t, None),
        [m, t, v] => (m, t, Some(v)),
        _ => {
            return Head::Reject(
                400,
                "malformed request line (want: METHOD /path HTTP/1.1)\n",
            )
        }
    };
    if method.is_empty() || !method.bytes().all(is_tchar) || !target.starts_with('/') {
        return Head::Reject(
            400,
            "malformed request line (want: METHOD /path HTTP/1.1)\n",
        );
    }
    match version {
        None | Some("HTTP/1.0") | Some("HTTP/1.1") => {}
        Some(v) if is_http_version(v) => {
            return Head::Reject(505, "only HTTP/1.0 and HTTP/1.1\n");
        }
        Some(_) => {
            return Head::Reject(
                400,
                "malformed request line (want: METHOD /path HTTP/1.1)\n",
            )
        }
    }
    if method != "GET" && method != "HEAD" {
        return Head::Reject(405, "only GET and HEAD\n");
    }
    let (path, query) = target.split_once('?').unwrap_or((target, ""));
    let request = Head::Request(Request {
        path: path.to_string(),
        query: query.to_string(),
        head_only: method == "HEAD",
    });
    if version.is_none() {
        return request;
    }
    let mut pos = start + line_end + 1;
    loop {
        let rest = &buf[pos..];
        let Some(n) = rest.iter().position(|&c| c == b'\n') else {
            return if buf.len() > limits.max_head {
                Head::Reject(431, "request headers too large\n")
            } else {
                Head::Incomplete
            };
        };
        let l = strip_cr(&rest[..n]);
        pos += n + 1;
        if pos > limits.max_head {
            return Head::Reject(431, "request headers too large\n");
        }
        if l.is_empty() {
            return request;
        }
        if !valid_header_line(l) {
            return Head::Reject(400, "malformed header line\n");
        }
    }
}

/// `HTTP/d.d`.
fn is_http_version(v: &str) -> bool {
    let b = v.as_bytes();
    b.len() == 8
        && v.starts_with("HTTP/")
        && b[5].is_ascii_digit()
        && b[6] == b'.'
        && b[7].is_ascii_digit()
}

/// `name: value` with a token name (no space before the colon, no folded
/// continuation line) and no control byte but tab in the value.
fn valid_header_line(l: &[u8]) -> bool {
    let Some(colon) = l.iter().position(|&c| c == b':') else {
        return false;
    };
    colon > 0
        && l[..colon].iter().all(|&c| is_tchar(c))
        && l[colon + 1..]
            .iter()
            .all(|&c| c == b'\t' || (c >= 0x20 && c != 0x7f))
}

/// A complete request waiting for a worker.
struct Job {
    id: u64,
    request: Request,
}

/// What the loop is doing with a connection.
enum State {
    /// Reading the head (bytes so far).
    Reading(Vec<u8>),
    /// A worker runs the handler.
    Handling,
    /// Writing `head` then `body`; `sent` bytes of both so far.
    Writing {
        head: Vec<u8>,
        body: Arc<Vec<u8>>,
        sent: usize,
        by: Instant,
    },
    /// Response sent, write side shut: discard input until EOF or `until`.
    Draining { until: Instant },
    /// Finished: remove.
    Closed,
}

struct Conn {
    id: u64,
    stream: TcpStream,
    since: Instant,
    state: State,
}

impl Conn {
    fn respond(&mut self, resp: &Response, head_only: bool, write_timeout: Duration) {
        self.state = State::Writing {
            head: resp.head_bytes(),
            body: if head_only {
                Arc::new(Vec::new())
            } else {
                resp.body.clone()
            },
            sent: 0,
            by: Instant::now() + write_timeout,
        };
    }

    /// Advance by what the socket allows now; true when something moved.
    fn step(&mut self, limits: &Limits, jobs: &SyncSender<Job>) -> bool {
        match &mut self.state {
            State::Reading(_) => self.read_head(limits, jobs),
            State::Handling | State::Closed => false,
            State::Writing { .. } => self.write_some(),
            State::Draining { until } => {
                let until = *until;
                let (moved, eof) = drain(&mut self.stream);
                if eof || Instant::now() > until {
                    self.state = State::Closed;
                }
                moved
            }
        }
    }

    fn read_head(&mut self, limits: &Limits, jobs: &SyncSender<Job>) -> bool {
        let State::Reading(buf) = &mut self.state else {
            return false;
        };
        let mut moved = false;
        let mut eof = false;
        let mut chunk = [0u8; 4096];
        // Read no further than the head limit (plus one chunk to see it exceeded).
        while buf.len() <= limits.max_head {
            match self.stream.read(&mut chunk) {
                Ok(0) => {
                    eof = true;
                    break;
                }
                Ok(n) => {
                    buf.extend_from_slice(&chunk[..n]);
                    moved = true;
                }
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(e) if e.kind() == ErrorKind::WouldBlock => break,
                Err(_) => {
                    self.state = State::Closed;
                    return true;
                }
            }
        }
        let parsed = parse_head(buf, limits);
        let blank = buf.iter().all(|c| c.is_ascii_whitespace());
        let wt = limits.write_timeout;
        match parsed {
            Head::Request(request) => {
                match jobs.try_send(Job {
                    id: self.id,
                    request,
                }) {
                    Ok(()) => self.state = State::Handling,
                    Err(TrySendError::Full(_)) => {
                        self.respond(&Response::text(503, "busy\n"), false, wt)
                    }
                    Err(TrySendError::Disconnected(_)) => self.state = State::Closed,
                }
            }
            Head::Reject(status, msg) => {
                let mut r = Response::text(status, msg);
                if status == 405 {
                    r.headers.push("Allow: GET, HEAD".into());
                }
                self.respond(&r, false, wt);
            }
            Head::Incomplete if eof && blank => self.state = State::Closed,
            Head::Incomplete if eof => {
                self.respond(&Response::text(400, "incomplete request\n"), false, wt)
            }
            Head::Incomplete if self.since.elapsed() > limits.head_timeout => self.respond(
                &Response::text(408, "request head not received in time\n"),
                false,
                wt,
            ),
            Head::Incomplete => {}
        }
        moved
    }

    fn write_some(&mut self) -> bool {
        let State::Writing {
            head,
            body,
            sent,
            by,
        } = &mut self.state
        else {
            return false;
        };
        let total = head.len() + body.len();
        let mut moved = false;
        while *sent < total {
            let part = if *sent < head.len() {
                &head[*sent..]
            } else {
                &body[*sent - head.len()..]
            };
            match self.stream.write(part) {
                Ok(0) => break,
                Ok(n) => {
                    *sent += n;
                    moved = true;
                }
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(e) if e.kind() == ErrorKind::WouldBlock => break,
                Err(_) => {
                    self.state = State::Closed;
                    return true;
                }
            }
        }
        if *sent == total {
            let _ = self.stream.shutdown(Shutdown::Write);
            self.state = State::Draining {
                until: Instant::now() + LINGER,
            };
            return true;
        }
        if Instant::now() > *by {
            self.state = State::Closed;
        }
        moved
    }
}

/// Read and discard what is there: `(moved, eof or error)`.
fn drain(s: &mut TcpStream) -> (bool, bool) {
    let mut chunk = [0u8; 4096];
    let mut moved = false;
    loop {
        match s.read(&mut chunk) {
            Ok(0) => return (moved, true),
            Ok(_) => moved = true,
            Err(e) if e.kind() == ErrorKind::Interrupted => {}
            Err(e) if e.kind() == ErrorKind::WouldBlock => return (moved, false),
            Err(_) => return (moved, true),
        }
    }
}

/// Best effort for a connection about to be dropped: one non-blocking write.
fn refuse(mut s: &TcpStream) {
    let r = Response::text(503, "busy\n");
    let mut out = r.head_bytes();
    out.extend_from_slice(&r.body);
    let _ = s.write(&out);
}

fn start_workers(
    n: usize,
    handle: Handler,
    done: Sender<(u64, Response, bool)>,
) -> SyncSender<Job> {
    let (tx, rx) = mpsc::sync_channel::<Job>(QUEUE);
    let rx = Arc::new(Mutex::new(rx));
    for _ in 0..n.max(1) {
        let (rx, handle, done) = (rx.clone(), handle.clone(), done.clone());
        std::thread::spawn(move || loop {
            let job = match rx.lock() {
                Ok(r) => r.recv(),
                Err(_) => return,
            };
            let Ok(Job { id, request }) = job else {
                return; // the loop has ended
            };
            let resp = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                handle(&request.path, &request.query)
            }))
            .unwrap_or_else(|_| Response::text(500, "internal error\n"));
            if done.send((id, resp, request.head_only)).is_err() {
                return;
            }
        });
    }
    tx
}

/// Accept connections on `listener` until `stop` (or SIGINT/SIGTERM); each
/// request is answered by `handle(path, query)`. Limits: [`Limits::default`].
pub fn serve(listener: TcpListener, stop: &AtomicBool, handle: Handler) -> std::io::Result<()> {
    serve_with(listener, stop, handle, &Limits::default())
}

/// [`serve`] with other limits.
pub fn serve_with(
    listener: TcpListener,
    stop: &AtomicBool,
    handle: Handler,
    limits: &Limits,
) -> std::io::Result<()> {
    listener.set_nonblocking(true)?;
    let (done_tx, done_rx) = mpsc::channel();
    let jobs = start_workers(limits.workers, handle, done_tx);
    let mut conns: VecDeque<Conn> = VecDeque::new();
    let mut next_id = 0u64;
    loop {
        if stop.load(Ordering::Relaxed) || sph_wire::stop_requested() {
            return Ok(());
        }
        let mut moved = accept_all(&listener, &mut conns, &mut next_id, limits);
        moved |= take_done(&done_rx, &mut conns, limits, None);
        for c in conns.iter_mut() {
            moved |= c.step(limits, &jobs);
        }
        conns.retain(|c| !matches!(c.state, State::Closed));
        if !moved {
            let tick = if conns.is_empty() {
                TICK_IDLE
            } else {
                TICK_BUSY
            };
            // Wakes at once when a worker finishes.
            match done_rx.recv_timeout(tick) {
                Ok(d) => {
                    take_done(&done_rx, &mut conns, limits, Some(d));
                }
                Err(mpsc::RecvTimeoutError::Timeout) => {}
                Err(mpsc::RecvTimeoutError::Disconnected) => {
                    return Err(std::io::Error::other("every HTTP worker thread ended"));
                }
            }
        }
    }
}

/// Accept what is waiting; a full table drops the connection that has waited
/// longest for its head (or, when none is reading, refuses the new one).
fn accept_all(
    listener: &TcpListener,
    conns: &mut VecDeque<Conn>,
    next_id: &mut u64,
    limits: &Limits,
) -> bool {
    let mut moved = false;
    for _ in 0..64 {
        let stream = match listener.accept() {
            Ok((s, _)) => s,
            Err(e) if e.kind() == ErrorKind::Interrupted => continue,
            Err(_) => break, // WouldBlock, or a transient error (EMFILE…): try next tick
        };
        moved = true;
        if stream.set_nonblocking(true).is_err() {
            continue;
        }
        let _ = stream.set_nodelay(true);
        if conns.len() >= limits.max_connections.max(1) {
            // Oldest first: conns is in accept order.
            let victim = conns
                .iter()
                .position(|c| matches!(c.state, State::Reading(_) | State::Draining { .. }));
            match victim.and_then(|k| conns.remove(k)) {
                Some(old) => {
                    if matches!(old.state, State::Reading(_)) {
                        refuse(&old.stream);
                    }
                }
                None => {
                    refuse(&stream);
                    continue;
                }
            }
        }
        conns.push_back(Conn {
            id: *next_id,
            stream,
            since: Instant::now(),
            state: State::Reading(Vec::new()),
        });
        *next_id += 1;
    }
    moved
}

/// Hand finished responses to their connections (`first` already received).
fn take_done(
    rx: &Receiver<(u64, Response, bool)>,
    conns: &mut VecDeque<Conn>,
    limits: &Limits,
    first: Option<(u64, Response, bool)>,
) -> bool {
    let mut moved = false;
    let mut next = first.or_else(|| rx.try_recv().ok());
    while let Some((id, resp, head_only)) = next {
        moved = true;
        if let Some(c) = conns.iter_mut().find(|c| c.id == id) {
            c.respond(&resp, head_only, limits.write_timeout);
            c.write_some();
        }
        next = rx.try_recv().ok();
    }
    moved
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(s: &[u8]) -> Head {
        parse_head(s, &Limits::default())
    }

    #[test]
    fn heads_parse_with_crlf_or_bare_lf() {
        let want = Head::Request(Request {
            path: "/frame.png".into(),
            query: "field=speed".into(),
            head_only: false,
        });
        assert_eq!(
            p(b"GET /frame.png?field=speed HTTP/1.1\r\nHost: x\r\n\r\n"),
            want
        );
        assert_eq!(p(b"GET /frame.png?field=speed HTTP/1.1\nHost: x\n\n"), want);
        assert_eq!(p(b"\r\nGET /frame.png?field=speed\n"), want);
        assert_eq!(p(b"GET / HTTP/1.1\r\nHost: x\r\n"), Head::Incomplete);
        assert_eq!(p(b"GET / HTT"), Head::Incomplete);
        assert!(matches!(p(b"HEAD / HTTP/1.0\r\n\r\n"), Head::Request(r) if r.head_only));
    }

    #[test]
    fn limits_are_checked_before_the_end_arrives() {
        let l = Limits {
            max_request_line: 100,
            max_head: 200,
            ..Limits::default()
        };
        let long = format!("GET /?{}", "a".repeat(101));
        assert_eq!(
            parse_head(long.as_bytes(), &l),
            Head::Reject(414, "request line (URI) too long\n")
        );
        let many = format!("GET / HTTP/1.1\r\n{}", "X: y\r\n".repeat(40));
        assert!(matches!(
            parse_head(many.as_bytes(), &l),
            Head::Reject(431, _)
        ));
        let one = format!("GET / HTTP/1.1\r\nX: {}", "y".repeat(300));
        assert!(matches!(
            parse_head(one.as_bytes(), &l),
            Head::Reject(431, _)
        ));
    }

    #[test]
    fn a_tls_hello_is_refused_at_its_first_byte() {
        assert!(matches!(p(&[0x16]), Head::Reject(400, _)));
        assert!(matches!(
            p(b"GET / HTTP/1.1\r\n folded\r\n\r\n"),
            Head::Reject(400, _)
        ));
        assert!(matches!(
            p(b"GET / HTTP/1.1\r\nX : y\r\n\r\n"),
            Head::Reject(400, _)
        ));
    }
}
