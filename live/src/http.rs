//! A minimal HTTP/1.1 server on `std::net`: GET (and HEAD) of three
//! resources, one short-lived thread per connection, `Connection: close`.
//!
//! Why no crate: the page needs three routes on localhost and nothing of
//! HTTP beyond a request line; a hand-written loop of ~150 lines has no
//! dependency to audit and lets every socket get read/write timeouts, so a
//! client that stalls holds one thread for at most [`IO_TIMEOUT`] and
//! never anything the subscriber needs.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// What answers a request: `(path, query) -> response`.
pub type Handler = Arc<dyn Fn(&str, &str) -> Response + Send + Sync>;

/// Read and write timeout of every connection.
pub const IO_TIMEOUT: Duration = Duration::from_secs(10);
/// Connections served at once; more get `503`.
pub const MAX_CONNECTIONS: usize = 32;
/// Longest request head accepted (bytes).
const MAX_HEAD: u64 = 16 * 1024;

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
}

fn reason(status: u16) -> &'static str {
    match status {
        200 => "OK",
        204 => "No Content",
        400 => "Bad Request",
        404 => "Not Found",
        405 => "Method Not Allowed",
        503 => "Service Unavailable",
        _ => "Error",
    }
}

/// The request line of a connection: `(method, path, query)`.
pub fn read_request(stream: &TcpStream) -> std::io::Result<(String, String, String)> {
    let mut r = BufReader::new(stream.take(MAX_HEAD));
    let mut line = String::new();
    r.read_line(&mut line)?;
    let mut it = line.split_whitespace();
    let method = it.next().unwrap_or("").to_string();
    let target = it.next().unwrap_or("").to_string();
    // Skip the headers (nothing in them matters here).
    let mut h = String::new();
    loop {
        h.clear();
        if r.read_line(&mut h)? == 0 || h == "\r\n" || h == "\n" {
            break;
        }
    }
    let (path, query) = match target.split_once('?') {
        Some((p, q)) => (p.to_string(), q.to_string()),
        None => (target, String::new()),
    };
    Ok((method, path, query))
}

/// Write `resp` (without its body for HEAD).
pub fn write_response(mut stream: &TcpStream, resp: &Response, head: bool) -> std::io::Result<()> {
    let mut h = format!(
        "HTTP/1.1 {} {}\r\nContent-Type: {}\r\nContent-Length: {}\r\nCache-Control: no-store\r\nConnection: close\r\n",
        resp.status,
        reason(resp.status),
        resp.content_type,
        resp.body.len()
    );
    for l in &resp.headers {
        h.push_str(l);
        h.push_str("\r\n");
    }
    h.push_str("\r\n");
    stream.write_all(h.as_bytes())?;
    if !head {
        stream.write_all(&resp.body)?;
    }
    stream.flush()
}

/// Accept connections on `listener` until `stop` (or SIGINT/SIGTERM); each is
/// answered by `handle(path, query)` on its own thread.
pub fn serve(listener: TcpListener, stop: &AtomicBool, handle: Handler) -> std::io::Result<()> {
    listener.set_nonblocking(true)?;
    let open = Arc::new(AtomicUsize::new(0));
    loop {
        if stop.load(Ordering::Relaxed) || sph_wire::stop_requested() {
            return Ok(());
        }
        match listener.accept() {
            Ok((stream, _)) => {
                let _ = stream.set_nonblocking(false);
                let _ = stream.set_read_timeout(Some(IO_TIMEOUT));
                let _ = stream.set_write_timeout(Some(IO_TIMEOUT));
                let _ = stream.set_nodelay(true);
                if open.load(Ordering::Relaxed) >= MAX_CONNECTIONS {
                    let _ = write_response(&stream, &Response::text(503, "busy\n"), false);
                    continue;
                }
                open.fetch_add(1, Ordering::Relaxed);
                let (open, handle) = (open.clone(), handle.clone());
                std::thread::spawn(move || {
                    let _ = answer(&stream, &*handle);
                    open.fetch_sub(1, Ordering::Relaxed);
                });
            }
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                std::thread::sleep(Duration::from_millis(20));
            }
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(_) => std::thread::sleep(Duration::from_millis(20)),
        }
    }
}

fn answer(stream: &TcpStream, handle: &dyn Fn(&str, &str) -> Response) -> std::io::Result<()> {
    let (method, path, query) = read_request(stream)?;
    let resp = match method.as_str() {
        "GET" | "HEAD" => handle(&path, &query),
        _ => Response::text(405, "only GET and HEAD\n"),
    };
    write_response(stream, &resp, method == "HEAD")
}
