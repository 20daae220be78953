//! Recording only the particles above a λT threshold (issue 18, the paper's
//! §V.D way of storing 3D runs): `launch --record-threshold θ` against the
//! same run recorded whole. The solver and the daemon are deterministic, so
//! the two runs send the same frames bit for bit, and the selected file must
//! hold exactly the complete file's records that pass:
//! - `/particles` of frame k: λT⁽⁻⁾ of frame k > θ, or flagged free surface,
//!   in the frame's own order, unchanged;
//! - `/ftle/backward` of frame k: λT⁽⁻⁾ > θ; `/ftle/forward`: λT⁽⁺⁾ > θ;
//!   unmatched (NaN) values never pass.
//!
//! The counts the recorder reports (`run_end`, launch's `selected` line)
//! are those of the file, and replay refuses what needs every neighbour
//! (FTLE, probes, ridges, vorticity) on the selection, while it still draws
//! the FTLE it holds.

mod common;

use common::{read, small_dam_break, Frames};
use sph_lcs_tests::procs::{fresh_dir, pipeline_bins, Launched};
use sph_wire::{ftle_flags, FrameHeader, FtleRecord, ParticleRecord};
use std::path::{Path, PathBuf};

/// θ on λT = FTLE·|T|: e¹ stretching, which a part of the collapsing column
/// and of the run-up exceeds by t = 3 and most of the still water does not.
const THETA: f64 = 1.0;

fn launch(dir: &Path, threshold: Option<f64>) -> (PathBuf, String) {
    let scene_path = dir.join("sx.toml");
    // To t = 3 (front near the far wall): 31 frames, T⁺ = 0.3.
    std::fs::write(&scene_path, small_dam_break(3.0)).expect("scene");
    let out = dir.join(if threshold.is_some() {
        "selected.mcap"
    } else {
        "whole.mcap"
    });
    let mut args = vec![
        scene_path.to_str().unwrap().to_string(),
        "-o".into(),
        out.to_str().unwrap().to_string(),
    ];
    if let Some(t) = threshold {
        args.push("--record-threshold".into());
        args.push(t.to_string());
    }
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let mut l = Launched::start(&pipeline_bins().join("launch"), &args, dir, &[], false);
    let st = l.wait(std::time::Duration::from_secs(240));
    assert!(st.success(), "launch failed: {st:?}\n{}", l.err());
    (out, l.out())
}

fn passes(h: &FrameHeader, r: &FtleRecord) -> bool {
    let lt = r.ftle * h.horizon.abs();
    r.flags & ftle_flags::UNMATCHED == 0 && lt.is_finite() && lt > THETA
}

fn filtered(f: &Frames<FtleRecord>) -> Frames<FtleRecord> {
    f.iter()
        .map(|(&k, (h, r))| {
            let kept: Vec<FtleRecord> = r.iter().filter(|x| passes(h, x)).copied().collect();
            let mut h = *h;
            h.count = kept.len() as u64;
            (k, (h, kept))
        })
        .collect()
}

#[test]
fn record_threshold_keeps_exactly_the_particles_above_it_and_the_free_surface() {
    let dir = fresh_dir("threshold");
    let (whole_path, _) = launch(&dir, None);
    let (sel_path, stdout) = launch(&dir, Some(THETA));
    let whole = read(&whole_path);
    let sel = read(&sel_path);
    assert_eq!(whole.particles.len(), 31, "frames of the whole run");
    assert_eq!(
        sel.particles.keys().collect::<Vec<_>>(),
        whole.particles.keys().collect::<Vec<_>>(),
        "every frame is recorded, selected"
    );

    // FTLE frames: the whole file's records above θ, headers counting them.
    assert_eq!(sel.backward, filtered(&whole.backward), "FTLE-");
    assert_eq!(sel.forward, filtered(&whole.forward), "FTLE+");

    // Particle frames: λT⁻ of the same frame above θ, or the free surface.
    let surface = sph_core::frame::flags::FREE_SURFACE;
    let (mut kept, mut total, mut surface_only) = (0usize, 0usize, 0usize);
    for (k, (h, recs)) in &whole.particles {
        let (bh, b) = &whole.backward[k];
        let above: std::collections::HashSet<u64> =
            b.iter().filter(|r| passes(bh, r)).map(|r| r.id).collect();
        let want: Vec<ParticleRecord> = recs
            .iter()
            .filter(|r| above.contains(&r.id) || r.flags & surface != 0)
            .copied()
            .collect();
        surface_only += want.iter().filter(|r| !above.contains(&r.id)).count();
        let (sh, got) = &sel.particles[k];
        assert_eq!(got, &want, "frame {k}: the selected particle records");
        assert_eq!(sh.count, want.len() as u64, "frame {k}: header count");
        assert_eq!((sh.time, sh.step, sh.h), (h.time, h.step, h.h), "frame {k}");
        kept += want.len();
        total += recs.len();
    }
    // Not a trivial selection: both criteria keep particles, and most of the
    // still water is left out.
    let fwd_kept: usize = sel.forward.values().map(|(_, r)| r.len()).sum();
    assert!(
        kept > 0 && 2 * kept < total && surface_only > 0 && fwd_kept > 0,
        "kept {kept} of {total} ({surface_only} for the surface only), FTLE+ {fwd_kept}"
    );

    // What the recorder reports is what the file holds.
    let run = &sel.metadata["run"];
    assert_eq!(run["ftle_threshold"], "1");
    assert!(run["particle_selection"].starts_with("lambda_T_backward > 1 or free surface"));
    let end = &sel.metadata["run_end"];
    assert_eq!(end["selected_particles_kept"], kept.to_string());
    assert_eq!(end["selected_particles_in"], total.to_string());
    assert_eq!(end["selected_surface_only"], surface_only.to_string());
    assert_eq!(end["selected_frames_whole"], "0");
    assert!(
        stdout.contains(&format!(
            "selected  lambda*T > 1: kept {kept} of {total} particle records"
        )),
        "launch's summary: {stdout}"
    );
    assert!(!whole.metadata["run"].contains_key("particle_selection"));

    // Replay refuses what needs every neighbour, on the selection only.
    let opts = sph_replay::ReplayOptions::default();
    let e = sph_replay::replay_ftle(&sel_path, &dir.join("re.mcap"), &opts)
        .expect_err("replay ftle on a selection");
    assert!(e.to_string().contains("keeps only a selection"), "{e}");
    sph_replay::replay_ftle(&whole_path, &dir.join("re_whole.mcap"), &opts)
        .expect("replay ftle on the whole recording");
    let png = |path: &Path, field| {
        let o = sph_replay::RenderOptions::new(field);
        sph_replay::render_png(path, Some(20), &dir.join("f.png"), &o)
    };
    let e = png(&sel_path, sph_replay::Field::Vorticity).expect_err("vorticity");
    assert!(e.to_string().contains("keeps only a selection"), "{e}");
    png(&whole_path, sph_replay::Field::Vorticity).expect("vorticity of the whole run");
    png(&sel_path, sph_replay::Field::FtleBackward).expect("the selection's own FTLE-");

    // `replay tubes` needs only the particles above θ: the selection gives
    // the same structures as the whole run, and refuses a lower threshold.
    let tubes = |path: &Path, threshold| {
        let o = sph_replay::TubeOptions {
            frame: Some(20),
            field: sph_replay::Field::FtleBackward,
            threshold,
            axis: 0,
            min_extent: 0.5,
            link: None,
            csv: None,
        };
        sph_replay::find_tubes(path, &o)
    };
    let (w, s) = (
        tubes(&whole_path, THETA).expect("tubes, whole"),
        tubes(&sel_path, THETA).expect("tubes, selection"),
    );
    assert!(w.above > 0, "frame 20 has particles above θ");
    assert_eq!(w.above, s.above);
    assert_eq!(w.tubes, s.tubes);
    let extents = |r: &sph_replay::TubeReport| -> Vec<(usize, [f64; 3])> {
        r.structures
            .iter()
            .map(|x| (x.members.len(), x.extent().to_array()))
            .collect()
    };
    assert_eq!(extents(&w), extents(&s));
    let e = tubes(&sel_path, 0.5).expect_err("a threshold below the recording's");
    assert!(e.to_string().contains("keeps only the particles"), "{e}");
    tubes(&whole_path, 0.5).expect("any threshold on the whole run");
    let _ = std::fs::remove_dir_all(&dir);
}
