//! Child processes: start, capture stderr, describe how they ended, stop them.

use sph_wire::messages::Message;
use std::collections::VecDeque;
use std::io::{BufRead, BufReader};
use std::os::unix::process::ExitStatusExt;
use std::path::Path;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::mpsc::Sender;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Lines of stderr kept per process.
const LOG_LINES: usize = 400;

/// A started child process.
#[derive(Debug)]
pub struct Proc {
    /// Short name (`solver`, `ftle-daemon`, `recorder`).
    pub name: &'static str,
    child: Child,
    started: Instant,
    /// When and how it ended.
    pub ended: Option<(Instant, ExitStatus)>,
    /// True once launch asked it to stop.
    pub stop_sent: bool,
    /// A companion ([`crate::plan::ProcSpec::companion`]): stopped by launch
    /// once the others have ended.
    pub companion: bool,
    log: Arc<Mutex<VecDeque<String>>>,
    /// The stderr reader thread; it ends at the pipe's end of file.
    reader: Option<std::thread::JoinHandle<()>>,
}

/// How long [`Proc::poll`] waits, after seeing the process end, for its
/// last stderr lines to be read (so a report quotes them).
const DRAIN: Duration = Duration::from_secs(1);

/// Name of a signal number.
pub fn signal_name(sig: i32) -> String {
    match sig {
        libc::SIGKILL => "SIGKILL".into(),
        libc::SIGTERM => "SIGTERM".into(),
        libc::SIGINT => "SIGINT".into(),
        libc::SIGSEGV => "SIGSEGV".into(),
        libc::SIGABRT => "SIGABRT".into(),
        libc::SIGBUS => "SIGBUS".into(),
        libc::SIGPIPE => "SIGPIPE".into(),
        n => format!("signal {n}"),
    }
}

/// "exit code 3" / "killed by SIGKILL".
pub fn describe(status: &ExitStatus) -> String {
    match (status.code(), status.signal()) {
        (Some(c), _) => format!("exit code {c}"),
        (None, Some(s)) => format!("killed by {}", signal_name(s)),
        _ => "ended".into(),
    }
}

impl Proc {
    /// Start `exe args…` with stderr captured (and stdout read when
    /// `stdout`). Machine lines ([`Message`]) on either go to `messages`
    /// with the process's name; every other stderr line is kept for reports.
    pub fn spawn(
        name: &'static str,
        exe: &Path,
        args: &[String],
        stdout: bool,
        messages: Sender<(&'static str, Message)>,
    ) -> std::io::Result<Self> {
        let mut child = Command::new(exe)
            .args(args)
            .stdin(Stdio::null())
            .stdout(if stdout {
                Stdio::piped()
            } else {
                Stdio::null()
            })
            .stderr(Stdio::piped())
            .spawn()?;
        let log = Arc::new(Mutex::new(VecDeque::new()));
        let mut reader = None;
        if let Some(out) = child.stdout.take() {
            let tx = messages.clone();
            std::thread::spawn(move || {
                for line in BufReader::new(out).lines() {
                    let Ok(line) = line else { break };
                    if let Some(m) = Message::parse(&line) {
                        if tx.send((name, m)).is_err() {
                            break;
                        }
                    }
                }
            });
        }
        if let Some(err) = child.stderr.take() {
            let log = log.clone();
            let tx = messages;
            reader = Some(std::thread::spawn(move || {
                // Progress bars redraw with '\r': split on both.
                let mut r = BufReader::new(err);
                let mut buf = Vec::new();
                while r
                    .read_until(b'\n', &mut buf)
                    .map(|n| n > 0)
                    .unwrap_or(false)
                {
                    let text = String::from_utf8_lossy(&buf);
                    for part in text.split(['\r', '\n']).filter(|s| !s.trim().is_empty()) {
                        if let Some(m) = Message::parse(part) {
                            let _ = tx.send((name, m));
                            continue;
                        }
                        if let Ok(mut l) = log.lock() {
                            if l.len() == LOG_LINES {
                                l.pop_front();
                            }
                            l.push_back(part.to_string());
                        }
                    }
                    buf.clear();
                }
            }));
        }
        Ok(Self {
            name,
            child,
            started: Instant::now(),
            ended: None,
            stop_sent: false,
            companion: false,
            log,
            reader,
        })
    }

    /// Process id.
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Poll; returns the status the first time the process is seen ended.
    pub fn poll(&mut self) -> Option<ExitStatus> {
        if self.ended.is_some() {
            return None;
        }
        match self.child.try_wait() {
            Ok(Some(st)) => {
                self.ended = Some((Instant::now(), st));
                // Let the reader take the last lines the process wrote
                // before it ended (bounded: a grandchild may hold the pipe).
                if let Some(r) = self.reader.take() {
                    let t0 = Instant::now();
                    while !r.is_finished() && t0.elapsed() < DRAIN {
                        std::thread::sleep(Duration::from_millis(5));
                    }
                    if r.is_finished() {
                        let _ = r.join();
                    }
                }
                Some(st)
            }
            _ => None,
        }
    }

    /// Still running.
    pub fn running(&self) -> bool {
        self.ended.is_none()
    }

    /// Wall time from start to end (or to now).
    pub fn wall(&self) -> Duration {
        match self.ended {
            Some((t, _)) => t - self.started,
            None => self.started.elapsed(),
        }
    }

    /// Send a signal if still running.
    pub fn signal(&mut self, sig: i32) {
        if self.running() {
            // SAFETY: plain kill(2) on our own child's pid, which is not yet reaped.
            unsafe {
                libc::kill(self.child.id() as libc::pid_t, sig);
            }
            self.stop_sent = true;
        }
    }

    /// Last `n` captured stderr lines.
    pub fn tail(&self, n: usize) -> Vec<String> {
        self.log
            .lock()
            .map(|l| l.iter().skip(l.len().saturating_sub(n)).cloned().collect())
            .unwrap_or_default()
    }

    /// Resident and peak resident memory (MB) from `/proc/PID/status`, while running.
    pub fn memory_mb(&self) -> (Option<f64>, Option<f64>) {
        if !self.running() {
            return (None, None);
        }
        sph_wire::proc_memory_mb(&self.pid().to_string())
    }

    /// Captured lines containing `needle`.
    pub fn grep(&self, needle: &str) -> Vec<String> {
        self.log
            .lock()
            .map(|l| l.iter().filter(|s| s.contains(needle)).cloned().collect())
            .unwrap_or_default()
    }
}
