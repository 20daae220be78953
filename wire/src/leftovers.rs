//! What a run leaves in the shared-memory directory, and its removal.
//!
//! iceoryx2 removes a node's resources when the node is dropped and a dead
//! node's through `try_cleanup_dead_nodes`, but one 16-byte
//! `<prefix><hash>_node.0_10_0.global_mgmt` file per prefix stays in
//! `/dev/shm`. Every run has its own prefix (`sphlcs_<pid>_<nanos>_`), so
//! without removal they pile up. [`remove_run_leftovers`] removes it once no
//! node of the run is alive; [`remove_stale_runs`] does so for the runs of
//! processes that are gone (a `kill -9` of launch).

use crate::transport::{cleanup_dead_nodes, iceoryx_config};
use iceoryx2::node::NodeState;
use iceoryx2::prelude::*;
use std::path::Path;

/// Where iceoryx2 keeps its shared-memory files on Linux.
pub const SHM_DIR: &str = "/dev/shm";

/// Nodes of the run `prefix` that are alive (their process runs).
pub fn alive_nodes(prefix: &str) -> usize {
    let Ok(cfg) = iceoryx_config(prefix) else {
        return 0;
    };
    let mut n = 0;
    let _ = Node::<ipc::Service>::list(&cfg, |state| {
        if matches!(state, NodeState::Alive(_)) {
            n += 1;
        }
        CallbackProgression::Continue
    });
    n
}

/// Clean up the dead nodes of run `prefix` and, when no node of it is
/// alive any more, remove its `…global_mgmt` file from [`SHM_DIR`]. Returns
/// the number of files removed. Call when every process of the run ended.
pub fn remove_run_leftovers(prefix: &str) -> usize {
    let _ = cleanup_dead_nodes(prefix);
    if alive_nodes(prefix) > 0 {
        return 0;
    }
    remove_mgmt_files(Path::new(SHM_DIR), prefix)
}

fn remove_mgmt_files(dir: &Path, prefix: &str) -> usize {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return 0;
    };
    rd.flatten()
        .filter(|e| {
            let n = e.file_name();
            let n = n.to_string_lossy();
            n.starts_with(prefix) && n.ends_with("global_mgmt")
        })
        .filter(|e| std::fs::remove_file(e.path()).is_ok())
        .count()
}

/// The run prefix and pid of a file name made from [`crate::new_run_prefix`]
/// (`sphlcs_<pid>_<nanos>_…`).
pub fn run_prefix_of(name: &str) -> Option<(String, u32)> {
    let rest = name.strip_prefix("sphlcs_")?;
    let mut it = rest.splitn(3, '_');
    let pid: u32 = it.next()?.parse().ok()?;
    let nanos = it.next()?;
    if nanos.is_empty() || !nanos.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    it.next()?;
    Some((format!("sphlcs_{pid}_{nanos}_"), pid))
}

/// True when no process `pid` exists.
pub fn pid_is_dead(pid: u32) -> bool {
    let Ok(p) = libc::pid_t::try_from(pid) else {
        return false;
    };
    // SAFETY: kill with signal 0 only checks whether the process exists.
    let r = unsafe { libc::kill(p, 0) };
    r != 0 && std::io::Error::last_os_error().raw_os_error() == Some(libc::ESRCH)
}

/// Remove what runs of dead processes left: in [`SHM_DIR`] their iceoryx2
/// resources and `…global_mgmt` files, and in `tmp` (launch's temp
/// directory) every `sphlcs_<pid>_…` file or directory. Returns the number
/// of runs cleaned up.
pub fn remove_stale_runs(tmp: &Path) -> usize {
    let mut prefixes = std::collections::BTreeSet::new();
    for dir in [Path::new(SHM_DIR), tmp] {
        let Ok(rd) = std::fs::read_dir(dir) else {
            continue;
        };
        for e in rd.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            let Some((prefix, pid)) = run_prefix_of(&name) else {
                continue;
            };
            if pid == std::process::id() || !pid_is_dead(pid) {
                continue;
            }
            if dir == tmp {
                let p = e.path();
                let _ = if p.is_dir() {
                    std::fs::remove_dir_all(&p)
                } else {
                    std::fs::remove_file(&p)
                };
            }
            prefixes.insert(prefix);
        }
    }
    for p in &prefixes {
        remove_run_leftovers(p);
    }
    prefixes.len()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn run_prefix_is_read_back_from_file_names() {
        assert_eq!(
            run_prefix_of("sphlcs_123_456_9204dd_node.0_10_0.global_mgmt"),
            Some(("sphlcs_123_456_".into(), 123))
        );
        assert_eq!(
            run_prefix_of("sphlcs_77_88_default.toml"),
            Some(("sphlcs_77_88_".into(), 77))
        );
        assert_eq!(run_prefix_of("sphlcs-e2e-kill-12"), None);
        assert_eq!(run_prefix_of("sphlcs_x_1_a"), None);
        assert_eq!(run_prefix_of("fgbridge_1_2_a"), None);
    }

    #[test]
    fn a_run_leaves_no_mgmt_file_after_cleanup() {
        let prefix = crate::new_run_prefix();
        {
            let _n = crate::WireNode::create(&prefix, "t").unwrap();
            assert_eq!(alive_nodes(&prefix), 1);
        }
        let before: Vec<_> = std::fs::read_dir(SHM_DIR)
            .unwrap()
            .flatten()
            .filter(|e| e.file_name().to_string_lossy().starts_with(&prefix))
            .collect();
        assert!(
            !before.is_empty(),
            "iceoryx2 leaves a global_mgmt file (if this fails, the leak is fixed upstream)"
        );
        remove_run_leftovers(&prefix);
        let after = std::fs::read_dir(SHM_DIR)
            .unwrap()
            .flatten()
            .filter(|e| e.file_name().to_string_lossy().starts_with(&prefix))
            .count();
        assert_eq!(after, 0);
    }

    #[test]
    fn our_own_pid_is_alive_and_an_unused_pid_is_dead() {
        assert!(!pid_is_dead(std::process::id()));
        // pid_max is at most 2^22 on Linux.
        assert!(pid_is_dead(4_194_304 + 17));
    }
}
