//! A run split over two hosts by iceoryx2's tunnel (issue 19), on one
//! machine: `launch --serve` runs the solver in one iceoryx2 domain,
//! `launch --attach` the daemon and the recorder in another. The two domains
//! have their own prefixes and their own iceoryx2 roots (`SPH_LCS_SHM_ROOT`),
//! so they share nothing; only the tunnel's TCP connection on 127.0.0.1
//! joins them.
//!
//! - The recording made across the tunnel holds every frame the solver sent,
//!   and its particle frames, FTLE⁽⁻⁾ and FTLE⁽⁺⁾ are bit for bit those of the
//!   same run on one host (the solver and the daemon are deterministic).
//! - `kill -9` of either side's tunnel is reported by both launches, each
//!   naming its tunnel, and leaves no process, shared memory or iceoryx2 file
//!   behind.
//! - A live view on the attaching side that is stopped (SIGSTOP) does not
//!   hold the run back: it subscribes to the tunnel's lossy relay.

mod common;

use common::{read, small_dam_break as scene};
use sph_lcs_tests::procs::{fresh_dir, pipeline_bins, Launched};
use std::path::{Path, PathBuf};
use std::time::Duration;

/// `launch args…` in `dir/<name>/` (its stderr there), with its own
/// iceoryx2 root `/tmp/slcs-<pid>-<case>-<name>` (short: iceoryx2's sockets
/// live under it, see `sph_wire::transport::SHM_ROOT_MAX`).
fn start(dir: &Path, case: &str, name: &str, args: &[&str]) -> (Launched, PathBuf) {
    let own = dir.join(name);
    let root = PathBuf::from(format!("/tmp/slcs-{}-{case}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(&own).expect("dirs");
    std::fs::create_dir_all(&root).expect("dirs");
    let l = Launched::start(
        &pipeline_bins().join("launch"),
        args,
        &own,
        &[("SPH_LCS_SHM_ROOT", root.to_str().expect("UTF-8"))],
        false,
    );
    (l, root)
}

/// The address `launch --serve 0` listens on, from its stderr.
fn served_port(serve: &Launched) -> String {
    let line = serve.wait_line("tunnel listening on ", Duration::from_secs(60));
    let addr = line
        .split("tunnel listening on ")
        .nth(1)
        .and_then(|r| r.split(';').next())
        .expect("address");
    addr.rsplit(':').next().expect("port").to_string()
}

/// Files a run left: in its iceoryx2 root (any file at all) and in
/// `/dev/shm` (any name with its prefix).
fn leftovers(root: &Path, prefix: &str) -> Vec<String> {
    fn walk(dir: &Path, out: &mut Vec<String>) {
        for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(&p, out);
            } else {
                out.push(p.display().to_string());
            }
        }
    }
    let mut v = Vec::new();
    walk(root, &mut v);
    for e in std::fs::read_dir("/dev/shm")
        .into_iter()
        .flatten()
        .flatten()
    {
        if e.file_name().to_string_lossy().contains(prefix) {
            v.push(e.path().display().to_string());
        }
    }
    v
}

fn alive(pid: i32) -> bool {
    // SAFETY: signal 0 only checks for existence.
    unsafe { libc::kill(pid, 0) == 0 }
}

/// No process of either side runs, and neither root nor `/dev/shm` holds a
/// file of its run; then the roots are removed.
fn nothing_left<'a>(
    pids: impl Iterator<Item = &'a (String, i32)>,
    roots: [(&PathBuf, &String); 2],
) {
    for (name, pid) in pids {
        assert!(!alive(*pid), "{name} (pid {pid}) is still running");
    }
    for (root, prefix) in roots {
        assert_eq!(leftovers(root, prefix), Vec::<String>::new());
    }
    for (root, _) in roots {
        let _ = std::fs::remove_dir_all(root);
    }
}

#[test]
fn a_run_across_the_tunnel_records_bit_for_bit_what_it_records_on_one_host() {
    let dir = fresh_dir("tunnel");
    let scene_path = dir.join("dam.toml");
    std::fs::write(&scene_path, scene(1.5)).expect("scene");
    let sp = scene_path.to_str().expect("UTF-8");
    let local = dir.join("local.mcap");
    let remote = dir.join("remote.mcap");

    let (mut one, _) = start(&dir, "ok", "local", &[sp, "-o", local.to_str().unwrap()]);
    assert!(
        one.wait(Duration::from_secs(240)).success(),
        "{}",
        one.err()
    );

    let (mut serve, root_a) = start(&dir, "ok", "serve", &[sp, "--serve", "0"]);
    let port = served_port(&serve);
    let at = format!("127.0.0.1:{port}");
    let (mut attach, root_b) = start(
        &dir,
        "ok",
        "attach",
        &[sp, "--attach", &at, "-o", remote.to_str().unwrap()],
    );
    let (st_b, st_a) = (
        attach.wait(Duration::from_secs(240)),
        serve.wait(Duration::from_secs(60)),
    );
    assert!(st_b.success(), "launch --attach:\n{}", attach.err());
    assert!(st_a.success(), "launch --serve:\n{}", serve.err());

    let want = read(&local);
    let got = read(&remote);
    let meta = &got.metadata;
    assert_eq!(want.particles.len(), 16, "frames of the one-host run");
    let sent: usize = meta["run_end"]["frames_sent"].parse().expect("frames_sent");
    assert_eq!(got.particles.len(), sent, "every frame sent arrived");
    assert!(!got.forward.is_empty(), "FTLE+ across the tunnel");
    // Bit for bit: the frames, FTLE⁻ and FTLE⁺ of every frame.
    assert_eq!(got.particles, want.particles, "particle frames");
    assert_eq!(got.backward, want.backward, "FTLE- frames");
    assert_eq!(got.forward, want.forward, "FTLE+ frames");

    // Each side says what crossed; nothing was dropped for an unopened stream.
    let done = |l: &Launched| {
        l.err()
            .lines()
            .find(|x| x.contains("tunnel done"))
            .unwrap_or_default()
            .to_string()
    };
    let (a, b) = (done(&serve), done(&attach));
    assert!(a.contains(&format!("sent {} frames", sent + 1)), "{a}");
    assert!(b.contains(&format!("received {} frames", sent + 1)), "{b}");
    assert!(
        !a.contains("NOT sent") && !b.contains("NOT sent"),
        "{a}\n{b}"
    );
    let (pa, _) = serve.pids();
    let (pb, _) = attach.pids();
    assert_eq!(leftovers(&root_a, &pa), Vec::<String>::new());
    assert_eq!(leftovers(&root_b, &pb), Vec::<String>::new());
    let _ = (
        std::fs::remove_dir_all(&root_a),
        std::fs::remove_dir_all(&root_b),
    );
}

/// Start a long run across the tunnel, `kill -9` the tunnel of side
/// `victim` ("serve" or "attach") once frames flow, and check what both
/// launches say and leave.
fn kill_case(victim: &str) {
    let dir = fresh_dir(&format!("tunnel-kill-{victim}"));
    let scene_path = dir.join("dam.toml");
    std::fs::write(&scene_path, scene(20.0)).expect("scene");
    let sp = scene_path.to_str().expect("UTF-8");
    let out = dir.join("remote.mcap");
    let (mut serve, root_a) = start(&dir, victim, "serve", &[sp, "--serve", "0"]);
    let at = format!("127.0.0.1:{}", served_port(&serve));
    let (mut attach, root_b) = start(
        &dir,
        victim,
        "attach",
        &[sp, "--attach", &at, "-o", out.to_str().unwrap()],
    );
    let (prefix_a, pids_a) = serve.pids();
    let (prefix_b, pids_b) = attach.pids();
    attach.wait_line("tunnel connected", Duration::from_secs(60));
    std::thread::sleep(Duration::from_secs(2));
    let (pids, other) = if victim == "serve" {
        (&pids_a, &pids_b)
    } else {
        (&pids_b, &pids_a)
    };
    let tunnel = pids.iter().find(|(n, _)| n == "tunnel").expect("tunnel").1;
    // SAFETY: kill(2) on the tunnel process of this test's run.
    unsafe { libc::kill(tunnel, libc::SIGKILL) };
    let (st_a, st_b) = (
        serve.wait(Duration::from_secs(60)),
        attach.wait(Duration::from_secs(60)),
    );
    let (ea, eb) = (serve.err(), attach.err());
    assert!(
        !st_a.success() && !st_b.success(),
        "both fail:\n{ea}\n---\n{eb}"
    );
    let (e_victim, e_other) = if victim == "serve" {
        (&ea, &eb)
    } else {
        (&eb, &ea)
    };
    assert!(
        e_victim.contains(&format!("launch: tunnel (pid {tunnel}) killed by SIGKILL")),
        "the killed side names its tunnel:\n{e_victim}"
    );
    let peer = other.iter().find(|(n, _)| n == "tunnel").expect("tunnel").1;
    assert!(
        e_other.contains(&format!("launch: tunnel (pid {peer}) exit code 1"))
            && e_other.contains("the tunnel's connection was lost"),
        "the other side names its tunnel and the lost connection:\n{e_other}"
    );
    // The run really was cut short: the recorder kept what reached it.
    assert!(
        eb.contains("particle frames") && !eb.contains("201 particle frames"),
        "{eb}"
    );
    nothing_left(
        pids_a.iter().chain(pids_b.iter()),
        [(&root_a, &prefix_a), (&root_b, &prefix_b)],
    );
}

#[test]
fn kill_9_of_the_solver_sides_tunnel_is_reported_on_both_hosts() {
    kill_case("serve");
}

#[test]
fn kill_9_of_the_recorder_sides_tunnel_is_reported_on_both_hosts() {
    kill_case("attach");
}

/// Lets a stopped process go on when the test ends, passed or not.
struct Resume(i32);

impl Drop for Resume {
    fn drop(&mut self) {
        // SAFETY: kill(2) on this test's own live-view process.
        unsafe { libc::kill(self.0, libc::SIGCONT) };
    }
}

/// Before the relay, the attaching side's live view subscribed where the
/// link's publisher waits for every subscriber, so stopping it stopped the
/// delivery to the recorder and the daemon once its queue (4 frames)
/// filled: this test then failed with 9 of 31 frames recorded and the
/// attaching side's tunnel cut off.
#[test]
fn a_stopped_live_view_on_the_attaching_side_does_not_hold_the_run_back() {
    let dir = fresh_dir("tunnel-live");
    let scene_path = dir.join("dam.toml");
    std::fs::write(&scene_path, scene(3.0)).expect("scene");
    let sp = scene_path.to_str().expect("UTF-8");
    let out = dir.join("remote.mcap");
    let (mut serve, root_a) = start(&dir, "live", "serve", &[sp, "--serve", "0"]);
    let at = format!("127.0.0.1:{}", served_port(&serve));
    let (mut attach, root_b) = start(
        &dir,
        "live",
        "attach",
        &[sp, "--attach", &at, "-o", out.to_str().unwrap(), "--live=0"],
    );
    let (prefix_a, pids_a) = serve.pids();
    let (prefix_b, pids_b) = attach.pids();
    let live = pids_b
        .iter()
        .find(|(n, _)| n == "live-view")
        .expect("live-view")
        .1;
    attach.wait_line("tunnel connected", Duration::from_secs(60));
    // SAFETY: kill(2) on this test's own live-view process.
    assert_eq!(unsafe { libc::kill(live, libc::SIGSTOP) }, 0);
    let resume = Resume(live);
    // The solver's side ends on its own, with the live view still stopped.
    let st_a = serve.wait(Duration::from_secs(180));
    assert!(st_a.success(), "launch --serve:\n{}", serve.err());
    drop(resume);
    let st_b = attach.wait(Duration::from_secs(120));
    let eb = attach.err();
    assert!(st_b.success(), "launch --attach:\n{eb}");
    let got = read(&out);
    let sent: usize = got.metadata["run_end"]["frames_sent"]
        .parse()
        .expect("frames_sent");
    assert_eq!(sent, 31, "frames of t = 0..3 s");
    assert_eq!(got.particles.len(), sent, "every frame sent was recorded");
    let relayed = eb
        .lines()
        .find(|l| l.contains("the viewers' relay passed on"))
        .unwrap_or_else(|| panic!("no relay summary:\n{eb}"));
    let n: usize = relayed
        .split("passed on ")
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .and_then(|x| x.parse().ok())
        .expect("frame count");
    // Every particle and FTLE frame went to the relay, while the view slept.
    assert!(n >= 2 * sent, "{relayed}");
    // The relay's prefix starts with the run's: the check covers both.
    nothing_left(
        pids_a.iter().chain(pids_b.iter()),
        [(&root_a, &prefix_a), (&root_b, &prefix_b)],
    );
}
