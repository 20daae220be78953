//! `live-view`: watch a running sph-lcs simulation in a browser.
//!
//! - [`subscribe`]: one lossy [`sph_wire::SubscriberRole::LiveView`]
//!   subscriber per stream (particles, FTLE⁽⁻⁾, FTLE⁽⁺⁾) keeps only the newest
//!   frame of each ([`store`]); the publishers never wait for it.
//! - [`render`]: `/frame.png` is drawn on the server with replay's renderer
//!   (particles coloured by λT, speed, pressure or vorticity, colour bar, free
//!   surface, walls and bodies of the scene; 3D slice or λT threshold), so the
//!   page loads one PNG however many particles the run has.
//! - the pictures frame the scene's domain (the tank), or the particles on
//!   request (`zoom=particles`); a scene with `[[probe]]`s gets its probe
//!   series plotted live beside the picture (`/probes.png`).
//! - [`http`]: `/`, `/frame.png`, `/probes.png`, `/status.json` on `127.0.0.1` (another
//!   address only with `--bind`); the page is self-contained (inline JS and
//!   CSS, no network beyond the server).
//! - [`status`]: `/status.json` joins the view's own stream counters with the
//!   status file `launch` writes (processes alive, steps/s, frames recorded,
//!   the daemon's memory).
#![warn(missing_docs)]

pub mod app;
pub mod http;
pub mod render;
pub mod status;
pub mod store;
pub mod subscribe;

pub use app::App;
pub use render::{FrameQuery, LiveField};

use std::net::{IpAddr, Ipv4Addr, SocketAddr, TcpListener};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// Port tried when none is given; when it is taken an ephemeral port is used.
pub const DEFAULT_PORT: u16 = 8765;

/// Errors of the live view.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum LiveError {
    /// The HTTP port could not be opened.
    #[error("cannot listen on {addr}: {source}")]
    Bind {
        /// The address.
        addr: SocketAddr,
        /// The cause.
        source: std::io::Error,
    },
    /// Serving failed.
    #[error("HTTP server: {0}")]
    Serve(std::io::Error),
    /// The shared-memory side failed.
    #[error(transparent)]
    Wire(#[from] sph_wire::WireError),
    /// A probe sample does not fit the scene's probe layouts.
    #[error("probe record (probe {probe}, slot {slot}) outside the scene's {layouts} probe layouts: is --scene the scene that runs?")]
    ProbeLayout {
        /// The record's probe index.
        probe: u32,
        /// The record's slot.
        slot: u32,
        /// Probes in the scene.
        layouts: usize,
    },
    /// The scene file could not be read.
    #[error("{path}: cannot read scene: {source}")]
    Scene {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
}

/// Command line of `live-view`.
#[derive(Debug, Clone, clap::Parser)]
#[command(
    name = "live-view",
    version,
    about = "Watch a running sph-lcs simulation in a browser (lossy subscriber, never slows the run)"
)]
pub struct LiveOptions {
    /// iceoryx2 prefix of the run (`launch` prints it).
    #[arg(long)]
    pub ipc_prefix: String,
    /// Address to serve on. The default serves this machine only; another
    /// address shows the run to anyone who can reach it.
    #[arg(long, default_value_t = IpAddr::V4(Ipv4Addr::LOCALHOST))]
    pub bind: IpAddr,
    /// Port (0 = any free port). Default: 8765, or any free port when 8765 is taken.
    #[arg(long)]
    pub port: Option<u16>,
    /// Status file written by `launch` (processes, steps/s, frames recorded).
    #[arg(long)]
    pub status_file: Option<PathBuf>,
    /// Scene file, for the walls and bodies in the pictures.
    #[arg(long)]
    pub scene: Option<PathBuf>,
}

/// Open the listening socket: `--port`, else [`DEFAULT_PORT`] falling back to
/// an ephemeral port.
pub fn bind(opts: &LiveOptions) -> Result<TcpListener, LiveError> {
    let at = |port| SocketAddr::new(opts.bind, port);
    let try_bind = |addr: SocketAddr| {
        TcpListener::bind(addr).map_err(|source| LiveError::Bind { addr, source })
    };
    match opts.port {
        Some(p) => try_bind(at(p)),
        None => try_bind(at(DEFAULT_PORT)).or_else(|_| try_bind(at(0))),
    }
}

/// The URL of a listener (`http://127.0.0.1:PORT/`).
pub fn url_of(l: &TcpListener) -> Result<String, LiveError> {
    let a = l.local_addr().map_err(LiveError::Serve)?;
    Ok(format!("http://{a}/"))
}

/// Run the live view until SIGINT/SIGTERM: subscriber thread plus HTTP server.
pub fn run(opts: &LiveOptions) -> Result<(), LiveError> {
    let _ = sph_wire::stop_requested(); // install the signal latch first
    let scene = match &opts.scene {
        Some(p) => Some(
            std::fs::read_to_string(p).map_err(|source| LiveError::Scene {
                path: p.clone(),
                source,
            })?,
        ),
        None => None,
    };
    let listener = bind(opts)?;
    let url = url_of(&listener)?;
    if !opts.bind.is_loopback() {
        eprintln!(
            "live-view: warning: serving on {}, not only this machine: anyone who can reach it sees the run",
            opts.bind
        );
    }
    eprintln!("live-view: {url}");
    let store = Arc::new(store::Store::new());
    if let (Some(text), Some(path)) = (&scene, &opts.scene) {
        store.lock().probes = store::ProbeHistory::of_scene(text, path);
    }
    let stop = Arc::new(AtomicBool::new(false));
    let sub = {
        let (store, stop, prefix) = (store.clone(), stop.clone(), opts.ipc_prefix.clone());
        std::thread::spawn(move || {
            let r = subscribe::run_subscriber(&prefix, &store, &stop);
            if let Err(e) = &r {
                store.lock().error = Some(e.to_string());
                stop.store(true, Ordering::Relaxed);
            }
            r
        })
    };
    let app = Arc::new(App::new(
        store,
        scene.as_deref(),
        opts.status_file.clone(),
        url,
    ));
    let served = http::serve(listener, &stop, Arc::new(move |p, q| app.handle(p, q)));
    stop.store(true, Ordering::Relaxed);
    let subscribed = sub.join().unwrap_or(Ok(()));
    subscribed?;
    served.map_err(LiveError::Serve)
}
