//! The 3D threshold view from a camera (issue 18, the paper's Fig. 12 views):
//! `RenderOptions::camera` looks from an azimuth and elevation in parallel
//! projection, and nearer particles cover farther ones, whatever their
//! values. The x–y projection orders by value, so there the larger value
//! would be on top: the first assertion fails without the depth order.
//! With `surface`, free-surface particles below the threshold are drawn
//! blue; without it they are not drawn.

use sph_render::{draw, viridis, Field, Image, RenderOptions};
use sph_wire::{Frame, FrameHeader, FullFrame, ParticleRecord};

const SURFACE: u32 = sph_core::frame::flags::FREE_SURFACE;

/// Particles A (x = 6, λT = 1) and B (x = 2, λT = 9) on one line along x at
/// y = 5, z = 2; C (λT = 0, on the free surface) at (4, 3, 7).
fn frame() -> FullFrame {
    let p = |pos: [f64; 3], flags: u32| ParticleRecord {
        pos,
        flags,
        volume: 1e-3,
        ..Default::default()
    };
    FullFrame::new(Frame {
        header: FrameHeader {
            dim: 3,
            h: 0.2,
            ..Default::default()
        },
        log_time: 0,
        records: vec![
            p([6.0, 5.0, 2.0], 0),
            p([2.0, 5.0, 2.0], 0),
            p([4.0, 3.0, 7.0], SURFACE),
        ],
        exact_header: true,
    })
}

const VALS: [f64; 3] = [1.0, 9.0, 0.0];

/// The colour at picture coordinates (right, up) in the window
/// [−10, 10]²: 770 px for 20 m (1000 px wide less the margins and bar),
/// the lower left corner at pixel (40, 840).
fn at(img: &Image, r: f64, u: f64) -> [u8; 3] {
    let s = 770.0 / 20.0;
    let (px, py) = (
        (40.0 + (r + 10.0) * s) as u32,
        (840.0 - (u + 10.0) * s) as u32,
    );
    let i = ((py * img.w + px) * 3) as usize;
    [img.px[i], img.px[i + 1], img.px[i + 2]]
}

fn options(camera: Option<[f64; 2]>, surface: bool) -> RenderOptions {
    let mut o = RenderOptions::new(Field::Speed);
    o.threshold = Some(0.5);
    o.range = Some((0.0, 10.0));
    o.view = Some([-10.0, -10.0, 10.0, 10.0]);
    o.camera = camera;
    o.surface = surface;
    o
}

#[test]
fn a_camera_view_draws_the_nearer_particle_over_the_farther() {
    let f = frame();
    let (a, b) = (viridis(0.1), viridis(0.9));
    // From +x (azimuth 0, elevation 0): right = y, up = z; A (x = 6) is nearer.
    let img = draw(&f, &VALS, &options(Some([0.0, 0.0]), false));
    assert_eq!(at(&img, 5.0, 2.0), a, "from +x, A covers B");
    // From −x (azimuth 180): right = −y; B (x = 2) is nearer.
    let img = draw(&f, &VALS, &options(Some([180.0, 0.0]), false));
    assert_eq!(at(&img, -5.0, 2.0), b, "from -x, B covers A");
    // From above with x to the right (azimuth −90, elevation 90): right = x,
    // up = y, the x–y projection: A and B apart.
    let img = draw(&f, &VALS, &options(Some([-90.0, 90.0]), false));
    assert_eq!(at(&img, 6.0, 5.0), a);
    assert_eq!(at(&img, 2.0, 5.0), b);
    // The x–y projection without a camera orders by value instead: along z
    // both lie at (x, y), and here they are apart, so both show.
    let img = draw(&f, &VALS, &options(None, false));
    assert_eq!(at(&img, 6.0, 5.0), a);
}

#[test]
fn surface_particles_below_the_threshold_are_drawn_blue_only_when_asked() {
    let f = frame();
    // From +x: C at (right, up) = (3, 7).
    let without = draw(&f, &VALS, &options(Some([0.0, 0.0]), false));
    let with = draw(&f, &VALS, &options(Some([0.0, 0.0]), true));
    let c = at(&with, 3.0, 7.0);
    assert!(c[2] > 150 && c[0] < 120, "C drawn blue: {c:?}");
    assert_ne!(at(&without, 3.0, 7.0), c, "C not drawn without --surface");
}
