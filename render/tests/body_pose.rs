//! A 3D body is drawn at its recorded pose (issue 13): a box turned a
//! quarter turn about x shows its y–z extent in the picture, in the slice
//! (its section by the slice's plane) and in the projection (its shadow
//! along z), the way the particles are drawn there. The z-only drawing (a
//! 3D body turned by the twist about z of its quaternion, 0 here) filled
//! the unturned box's x–y rectangle: the pixel at y = 5.7 below was grey
//! and the test failed there.

use sph_render::{draw, Field, Image, RenderOptions};
use sph_scene::{bodies_of_scene_at, DrawnPose};
use sph_wire::{Frame, FrameHeader, FullFrame, ParticleRecord};

/// A 3D box 4 × 2 × 0.8 at rest centred on (5, 5, 5).
const BOX_3D: &str = r#"
[[solid]]
shape = { type = "rectangle", min = [3.0, 4.0, 4.6], max = [7.0, 6.0, 5.4] }
"#;

/// Two particles in opposite corners of the 10 × 10 window, at z = 4 and 6
/// (the slice's z0 is the middle, 5), spacing 0.1.
fn frame() -> FullFrame {
    let p = |x: f64, z: f64| ParticleRecord {
        pos: [x, x, z],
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
        records: vec![p(0.5, 4.0), p(9.5, 6.0)],
        exact_header: true,
    })
}

/// The colour of the pixel at world (x, y): the plot is 770 px for the
/// 10 m window (1000 px wide less margins 2 × 40 and the bar 150), its
/// lower left corner at pixel (40, 40 + 30 + 770).
fn at(img: &Image, x: f64, y: f64) -> [u8; 3] {
    let (px, py) = ((40.0 + x * 77.0) as u32, (840.0 - y * 77.0) as u32);
    let i = ((py * img.w + px) * 3) as usize;
    [img.px[i], img.px[i + 1], img.px[i + 2]]
}

const BODY_GREY: [u8; 3] = [120, 120, 120];

#[test]
fn a_box_turned_about_x_shows_its_y_z_extent() {
    let h = std::f64::consts::FRAC_1_SQRT_2;
    // The recorded pose: the centre (the reference point) stays, the box
    // turns 90° about x, so its half extent 0.4 along z now lies along y
    // and its half extent 1 along y lies along z.
    let pose = DrawnPose {
        position: [5.0, 5.0, 5.0],
        angle: 0.0, // the twist about z of this quaternion
        orientation: [h, 0.0, 0.0, h],
    };
    let f = frame();
    let vals = vec![1.0; f.particles.records.len()];
    for threshold in [None, Some(0.0)] {
        let mut o = RenderOptions::new(Field::Speed);
        o.view = Some([0.0, 0.0, 10.0, 10.0]);
        o.threshold = threshold;
        o.bodies = bodies_of_scene_at(BOX_3D, |_| Some(pose));
        let img = draw(&f, &vals, &o);
        // Pixels a few px inside and outside |y − 5| = 0.4, |x − 5| = 2
        // (77 px/m: 0.1 m is 7 px, far from round-off of the edge).
        assert_eq!(at(&img, 5.0, 5.3), BODY_GREY, "{threshold:?}");
        assert_eq!(at(&img, 6.8, 4.7), BODY_GREY, "{threshold:?}");
        assert_ne!(
            at(&img, 5.0, 5.7),
            BODY_GREY,
            "{threshold:?}: y extent 1 drawn"
        );
        assert_ne!(at(&img, 5.0, 4.3), BODY_GREY, "{threshold:?}");
        assert_ne!(at(&img, 7.2, 5.0), BODY_GREY, "{threshold:?}");
    }
    // At rest the same picture shows the x–y rectangle, |y − 5| < 1.
    let mut o = RenderOptions::new(Field::Speed);
    o.view = Some([0.0, 0.0, 10.0, 10.0]);
    o.bodies = bodies_of_scene_at(BOX_3D, |_| None);
    assert_eq!(at(&draw(&f, &vals, &o), 5.0, 5.7), BODY_GREY);
}

/// The slice misses a body whose section is empty: the box moved up to
/// centre z = 6 spans z ∈ [5.6, 6.4] and is not drawn in the z0 = 5 slice
/// (the old drawing filled its x–y rectangle in every slice), but its
/// shadow is in the projection.
#[test]
fn a_body_off_the_slice_is_not_drawn_in_it() {
    let pose = DrawnPose {
        position: [5.0, 5.0, 6.0],
        angle: 0.0,
        orientation: [0.0, 0.0, 0.0, 1.0],
    };
    let f = frame();
    let vals = vec![1.0; f.particles.records.len()];
    let mut o = RenderOptions::new(Field::Speed);
    o.view = Some([0.0, 0.0, 10.0, 10.0]);
    o.bodies = bodies_of_scene_at(BOX_3D, |_| Some(pose));
    assert_ne!(at(&draw(&f, &vals, &o), 5.0, 5.0), BODY_GREY, "slice");
    o.threshold = Some(0.0);
    assert_eq!(at(&draw(&f, &vals, &o), 5.0, 5.0), BODY_GREY, "projection");
}
