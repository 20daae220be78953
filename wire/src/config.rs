//! The run's iceoryx2 configuration, built in code: the per-run prefix, the
//! streams' QoS (also the config's defaults, for what a tunnel mirrors), and
//! the optional separate root (`SPH_LCS_SHM_ROOT`).

use crate::WireError;
use iceoryx2::node::NodeState;
use iceoryx2::prelude::*;

/// Samples a subscriber may hold queued per stream (lossless: the publisher
/// blocks when one subscriber's queue is full).
pub const SUBSCRIBER_BUFFER: usize = 4;
/// Samples a subscriber may hold borrowed at once.
pub const SUBSCRIBER_BORROWED: usize = 2;
/// Upper bound on subscribers per stream (recorder, daemon, tests, viewers).
pub const MAX_SUBSCRIBERS: usize = 8;
/// Publishers per stream: the stream's own, and a tunnel's
/// (`iceoryx2-link` opens a publisher and a subscriber on every service it
/// bridges).
pub const MAX_PUBLISHERS: usize = 2;
/// Node name of the `tunnel` process (`sph-tunnel`): a lossless subscriber of
/// this node stands for the subscribers on the far side of the tunnel.
pub const TUNNEL_NODE: &str = "tunnel";
/// Environment variable naming the iceoryx2 root directory (default
/// iceoryx2's own, `/tmp/iceoryx2/`): two runs with different roots share
/// nothing, as two hosts would. At most [`SHM_ROOT_MAX`] bytes.
pub const SHM_ROOT_ENV: &str = "SPH_LCS_SHM_ROOT";
/// The longest `SPH_LCS_SHM_ROOT`: iceoryx2 keeps the event services' Unix
/// sockets under the root, named by the run prefix and a service hash, and a
/// socket path has at most 107 bytes (a 39-byte root works, a 51-byte one
/// fails to create the listeners).
pub const SHM_ROOT_MAX: usize = 32;

/// A fresh per-run prefix: `sphlcs_<pid>_<nanos>_`.
pub fn new_run_prefix() -> String {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos())
        .unwrap_or(0);
    format!(
        "sphlcs_{}_{}_",
        std::process::id(),
        nanos % 1_000_000_000_000
    )
}

/// The iceoryx2 `Config` of a run, built in code (no `iceoryx2.toml` lookup):
/// `global.prefix = prefix`, the root from `SPH_LCS_SHM_ROOT` when set, and
/// the streams' QoS as the publish-subscribe defaults.
pub fn iceoryx_config(prefix: &str) -> Result<Config, WireError> {
    let ok = !prefix.is_empty()
        && prefix.len() <= 64
        && prefix
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-');
    if !ok {
        return Err(WireError::BadPrefix(prefix.to_string()));
    }
    let mut cfg = Config::default();
    cfg.global.prefix = FileName::new(prefix.as_bytes())
        .map_err(|e| WireError::BadPrefix(format!("{prefix}: {e:?}")))?;
    if let Some(root) = std::env::var_os(SHM_ROOT_ENV) {
        cfg.global
            .set_root_path(&shm_root(&root.to_string_lossy())?);
    }
    // The defaults are the streams' own settings, so that a service a tunnel
    // mirrors into this run (created with the defaults) is lossless and
    // opens with the settings every process asks for.
    let ps = &mut cfg.defaults.publish_subscribe;
    ps.enable_safe_overflow = false;
    ps.publisher_history_size = 0;
    ps.subscriber_max_buffer_size = SUBSCRIBER_BUFFER;
    ps.subscriber_max_borrowed_samples = SUBSCRIBER_BORROWED;
    ps.max_subscribers = MAX_SUBSCRIBERS;
    ps.max_publishers = MAX_PUBLISHERS;
    ps.max_nodes = ps.max_nodes.max(MAX_SUBSCRIBERS + 2);
    Ok(cfg)
}

/// The iceoryx2 root of a `SPH_LCS_SHM_ROOT` value: an absolute path of at
/// most [`SHM_ROOT_MAX`] bytes, as a directory.
fn shm_root(root: &str) -> Result<Path, WireError> {
    if root.len() > SHM_ROOT_MAX || !root.starts_with('/') {
        return Err(WireError::BadRoot(format!(
            "{root}: {} bytes; an absolute path of at most {SHM_ROOT_MAX} (iceoryx2's sockets live under it)",
            root.len()
        )));
    }
    let mut dir = root.to_string();
    if !dir.ends_with('/') {
        dir.push('/');
    }
    Path::new(dir.as_bytes()).map_err(|e| WireError::BadRoot(format!("{root}: {e:?}")))
}

/// True when any node of the run is dead (its process ended without cleanup).
pub fn any_dead_node(config: &Config) -> bool {
    let mut dead = false;
    let _ = Node::<ipc::Service>::list(config, |state| {
        if matches!(state, NodeState::Dead(_)) {
            dead = true;
            CallbackProgression::Stop
        } else {
            CallbackProgression::Continue
        }
    });
    dead
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_shared_memory_root_must_be_short_and_absolute() {
        let ok = shm_root("/tmp/slcs-a").expect("short absolute root");
        assert_eq!(ok.as_string().to_string(), "/tmp/slcs-a/");
        for bad in ["tmp/slcs", "/tmp/sphlcs-e2e-tunnel-kill-attach-12019/shm"] {
            let e = shm_root(bad).expect_err(bad).to_string();
            assert!(e.contains("SPH_LCS_SHM_ROOT") && e.contains(bad), "{e}");
        }
    }
}
