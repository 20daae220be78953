//! Reading a scene file with bounds: a size limit (reading `/dev/zero` must
//! not exhaust memory), no device files, and pipes read without blocking
//! forever (a FIFO nobody writes to reads as empty; one that stalls is given
//! up after [`PIPE_TIMEOUT`]).

use crate::SceneLoadError;
use std::io::Read;
use std::os::unix::fs::{FileTypeExt, OpenOptionsExt};
use std::os::unix::io::AsRawFd;
use std::path::Path;
use std::time::{Duration, Instant};

/// The largest scene file read (1 MiB; the shipped scenes are under 3 KB).
pub const MAX_SCENE_BYTES: u64 = 1 << 20;

/// How long a pipe may stay silent before its reading is given up.
pub const PIPE_TIMEOUT: Duration = Duration::from_secs(10);

/// The text of a scene file: a regular file of at most [`MAX_SCENE_BYTES`],
/// or a pipe / FIFO (e.g. `<(cat scene.toml)`) read to its end within the
/// same bound. Devices, directories and sockets are refused.
pub fn read_scene_text(path: &Path) -> Result<String, SceneLoadError> {
    let read_err = |source| SceneLoadError::Read {
        path: path.to_owned(),
        source,
    };
    let meta = std::fs::metadata(path).map_err(read_err)?;
    let ft = meta.file_type();
    let bytes = if ft.is_file() {
        if meta.len() > MAX_SCENE_BYTES {
            return Err(too_big(path));
        }
        let f = std::fs::File::open(path).map_err(read_err)?;
        let mut buf = Vec::new();
        f.take(MAX_SCENE_BYTES + 1)
            .read_to_end(&mut buf)
            .map_err(read_err)?;
        buf
    } else if ft.is_fifo() {
        read_pipe(path, PIPE_TIMEOUT)?
    } else {
        let kind = if ft.is_dir() {
            "a directory"
        } else if ft.is_char_device() || ft.is_block_device() {
            "a device"
        } else if ft.is_socket() {
            "a socket"
        } else {
            "not a regular file"
        };
        return Err(SceneLoadError::NotAFile {
            path: path.to_owned(),
            kind,
        });
    };
    if bytes.len() as u64 > MAX_SCENE_BYTES {
        return Err(too_big(path));
    }
    String::from_utf8(bytes).map_err(|e| SceneLoadError::Parse {
        path: path.to_owned(),
        message: format!(
            "expected UTF-8 text (TOML), found a non-UTF-8 byte at offset {}",
            e.utf8_error().valid_up_to()
        ),
    })
}

fn too_big(path: &Path) -> SceneLoadError {
    SceneLoadError::TooBig {
        path: path.to_owned(),
        limit: MAX_SCENE_BYTES,
    }
}

/// Read a pipe without blocking on open (a FIFO with no writer would block
/// there) and with a silence timeout, bounded to `MAX_SCENE_BYTES + 1` bytes.
fn read_pipe(path: &Path, timeout: Duration) -> Result<Vec<u8>, SceneLoadError> {
    let read_err = |source| SceneLoadError::Read {
        path: path.to_owned(),
        source,
    };
    let mut f = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NONBLOCK)
        .open(path)
        .map_err(read_err)?;
    let mut buf = Vec::new();
    let mut chunk = [0u8; 8192];
    let mut last = Instant::now();
    loop {
        match f.read(&mut chunk) {
            Ok(0) => return Ok(buf),
            Ok(n) => {
                buf.extend_from_slice(&chunk[..n]);
                if buf.len() as u64 > MAX_SCENE_BYTES {
                    return Ok(buf);
                }
                last = Instant::now();
            }
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                if last.elapsed() > timeout {
                    return Err(read_err(std::io::Error::new(
                        std::io::ErrorKind::TimedOut,
                        format!("the pipe sent nothing for {:.1} s", timeout.as_secs_f64()),
                    )));
                }
                let mut pfd = libc::pollfd {
                    fd: f.as_raw_fd(),
                    events: libc::POLLIN,
                    revents: 0,
                };
                // SAFETY: one valid pollfd for the open descriptor, 100 ms timeout.
                unsafe { libc::poll(&mut pfd, 1, 100) };
            }
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(read_err(e)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dev_zero_is_refused_without_reading() {
        let e = read_scene_text(Path::new("/dev/zero")).expect_err("a device");
        assert!(e.to_string().contains("a device"), "{e}");
    }

    #[test]
    fn a_directory_is_refused() {
        let e = read_scene_text(Path::new("/")).expect_err("a directory");
        assert!(e.to_string().contains("a directory"), "{e}");
    }

    #[test]
    fn an_oversized_file_is_refused() {
        let p = std::env::temp_dir().join(format!("sph_scene_big_{}.toml", std::process::id()));
        std::fs::write(&p, vec![b'#'; MAX_SCENE_BYTES as usize + 1]).expect("write");
        let e = read_scene_text(&p).expect_err("too big");
        let _ = std::fs::remove_file(&p);
        assert!(e.to_string().contains("larger than"), "{e}");
    }

    #[test]
    fn a_fifo_without_writer_reads_empty_instead_of_blocking() {
        let p = fifo("fifo1");
        let t0 = Instant::now();
        let r = read_scene_text(&p);
        let _ = std::fs::remove_file(&p);
        assert_eq!(r.expect("reads"), "");
        assert!(t0.elapsed() < PIPE_TIMEOUT, "blocked {:?}", t0.elapsed());
    }

    fn fifo(tag: &str) -> std::path::PathBuf {
        let p = std::env::temp_dir().join(format!("sph_scene_{tag}_{}", std::process::id()));
        let _ = std::fs::remove_file(&p);
        let c = std::ffi::CString::new(p.to_str().expect("utf-8 path")).expect("c path");
        // SAFETY: a valid NUL-terminated path.
        assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0, "mkfifo");
        p
    }

    /// A reader held open (so that a writer's open does not block), non-blocking.
    fn hold_reader(p: &Path) -> std::fs::File {
        std::fs::OpenOptions::new()
            .read(true)
            .custom_flags(libc::O_NONBLOCK)
            .open(p)
            .expect("reader")
    }

    #[test]
    fn a_fifo_with_a_writer_is_read_to_its_end() {
        let p = fifo("fifo2");
        let held = hold_reader(&p);
        let mut w = std::fs::OpenOptions::new()
            .write(true)
            .open(&p)
            .expect("writer");
        std::io::Write::write_all(&mut w, crate::shipped::DEFAULT.as_bytes()).expect("write");
        drop(w);
        let text = read_scene_text(&p);
        drop(held);
        let _ = std::fs::remove_file(&p);
        assert_eq!(text.expect("reads"), crate::shipped::DEFAULT);
    }

    #[test]
    fn a_silent_pipe_is_given_up_after_the_timeout() {
        let p = fifo("fifo3");
        let held = hold_reader(&p);
        let w = std::fs::OpenOptions::new()
            .write(true)
            .open(&p)
            .expect("writer");
        let t0 = Instant::now();
        let r = read_pipe(&p, Duration::from_millis(300));
        drop((w, held));
        let _ = std::fs::remove_file(&p);
        let e = r.expect_err("times out");
        assert!(e.to_string().contains("sent nothing"), "{e}");
        assert!(t0.elapsed() < Duration::from_secs(5), "{:?}", t0.elapsed());
    }
}
