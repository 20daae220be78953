//! Degenerate inputs: every case yields finite output and the documented
//! validity flag (README, "Validity flags"), never NaN/∞, never a panic.

mod common;

use common::*;
use ftle::{
    Configuration, EvaluatorCreateError, FtleEvaluateError, FtleEvaluator, FtleInput, FtleParams,
    KernelConfiguration, Validity,
};
use glam::{DMat2, DVec2, DVec3};

const DX: f64 = 0.05;

fn grid() -> Vec<DVec2> {
    lattice2(16, 16, DX, DVec2::ZERO, 0.2, 21)
}

fn all_finite(f: &ftle::FtleField) -> bool {
    f.lambda.iter().chain(&f.lambda_t).all(|v| v.is_finite())
}

/// Identity map: Λ_max = 1 up to round-off, which may fall below 1; λ is clamped
/// to ≥ 0 (tolerance 1e-13: a few ulps of ln σ over T = 1). A past configuration
/// 0.9× the present one gives Λ_max = 0.81 < 1: λ = 0 exactly, still Valid.
#[test]
fn lambda_below_one_from_round_off_or_contraction_is_clamped_to_zero() {
    let x = grid();
    let vol = vec![DX * DX; x.len()];
    let out = evaluate(
        FtleParams::new(2.0 * DX),
        &vol,
        &x,
        1.0,
        Some((&x, 0.0)),
        Some((&x, 2.0)),
    );
    for f in [&out.backward, &out.forward] {
        assert_eq!(f.count(Validity::Valid), x.len());
        assert!(f.lambda.iter().all(|&l| (0.0..1e-13).contains(&l)));
    }
    let x0: Vec<DVec2> = x.iter().map(|p| *p * 0.9).collect();
    let out = evaluate(
        FtleParams::new(2.0 * DX),
        &vol,
        &x,
        1.0,
        Some((&x0, 0.0)),
        None,
    );
    assert_eq!(out.backward.count(Validity::Valid), x.len());
    assert!(out
        .backward
        .lambda
        .iter()
        .chain(&out.backward.lambda_t)
        .all(|&l| l == 0.0));
}

/// |T| = 0 and |T| = 1e-15 < min_window (1e-12): ZeroWindow, λ = λT = 0; the
/// other direction is still computed.
#[test]
fn zero_and_tiny_windows_are_flagged_and_give_zero() {
    let x = grid();
    let vol = vec![DX * DX; x.len()];
    let xf: Vec<DVec2> = x.iter().map(|p| DVec2::new(p.x * 2.0, p.y * 0.5)).collect();
    for &t0 in &[1.0, 1.0 - 1e-15] {
        let out = evaluate(
            FtleParams::new(2.0 * DX),
            &vol,
            &x,
            1.0,
            Some((&xf, t0)),
            Some((&xf, 2.0)),
        );
        assert_eq!(out.backward.count(Validity::ZeroWindow), x.len());
        assert!(out
            .backward
            .lambda
            .iter()
            .chain(&out.backward.lambda_t)
            .all(|&l| l == 0.0));
        assert_eq!(out.forward.count(Validity::Valid), x.len());
        assert!(max_err(&out.forward.lambda, 2f64.ln()) < 1e-9);
    }
}

/// Every particle duplicated at the same position (r = 0 pairs): those pairs
/// carry no gradient and are skipped; the linear-map oracle stays exact (1e-9).
/// Particles that only have coincident neighbours are NoPartner with λ = 0.
#[test]
fn coincident_particles_are_skipped_and_all_coincident_is_no_partner() {
    let base = grid();
    let x: Vec<DVec2> = base.iter().flat_map(|&p| [p, p]).collect();
    let vol = vec![0.5 * DX * DX; x.len()];
    let xf: Vec<DVec2> = x
        .iter()
        .map(|p| DVec2::new(p.x * 3f64.exp(), p.y / 3f64.exp()))
        .collect();
    let out = evaluate(
        FtleParams::new(2.0 * DX),
        &vol,
        &x,
        0.0,
        None,
        Some((&xf, 3.0)),
    );
    assert_eq!(out.forward.count(Validity::Valid), x.len());
    assert!(max_err(&out.forward.lambda, 1.0) < 1e-9);

    let x = vec![DVec2::new(0.3, 0.3); 3];
    let out = evaluate(
        FtleParams::new(2.0 * DX),
        &[1e-3; 3],
        &x,
        0.0,
        Some((&x, -1.0)),
        Some((&x, 1.0)),
    );
    assert_eq!(out.backward.validity, vec![Validity::NoPartner; 3]);
    assert_eq!(out.forward.validity, vec![Validity::NoPartner; 3]);
    assert!(all_finite(&out.backward) && out.backward.lambda.iter().all(|&l| l == 0.0));
}

#[test]
fn single_particle_is_isolated_and_empty_frame_is_empty() {
    let x = [DVec2::new(1.0, 2.0)];
    let out = evaluate(
        FtleParams::new(0.1),
        &[0.01],
        &x,
        0.0,
        Some((&x, -1.0)),
        Some((&x, 1.0)),
    );
    assert_eq!(out.backward.validity, vec![Validity::Isolated]);
    assert_eq!(out.forward.validity, vec![Validity::Isolated]);
    assert_eq!(out.backward.lambda, vec![0.0]);

    let e: [DVec3; 0] = [];
    let out = evaluate(
        FtleParams::new(0.1),
        &[],
        &e,
        0.0,
        Some((&e, -1.0)),
        Some((&e, 1.0)),
    );
    assert!(out.backward.is_empty() && out.forward.is_empty());
    assert_eq!(out.backward.window, 1.0);
}

/// A splash particle far from the bulk is Isolated (λ = 0). Sparse
/// neighbourhoods (a pair, a straight filament, a nearly flat triangle) are
/// IllConditioned with the finite fallback F ≈ B/‖M‖₂, which is exact along the
/// resolved direction: a filament along x under the strain (a x, −a y) gives
/// λ = a (1e-9), and it never exceeds the true stretch.
#[test]
fn splash_particle_is_isolated_and_sparse_neighbourhoods_use_the_fallback() {
    let a: f64 = 0.8;
    let t: f64 = 2.0;
    let map = |p: &DVec2| DVec2::new(p.x * (a * t).exp(), p.y * (-a * t).exp());
    let mut x = grid();
    let n_bulk = x.len();
    x.push(DVec2::new(50.0, 50.0)); // splash
    x.extend([DVec2::new(20.0, 0.0), DVec2::new(20.03, 0.01)]); // pair
    x.extend((0..10).map(|k| DVec2::new(-20.0 + 0.03 * k as f64, 5.0))); // filament
    x.extend([
        DVec2::new(30.0, 0.0),
        DVec2::new(30.05, 1e-7),
        DVec2::new(30.02, 2e-7),
    ]); // flat triangle
    let vol = vec![DX * DX; x.len()];
    let xf: Vec<DVec2> = x.iter().map(map).collect();
    let out = evaluate(
        FtleParams::new(2.0 * DX),
        &vol,
        &x,
        0.0,
        None,
        Some((&xf, t)),
    );
    let f = &out.forward;
    assert!(all_finite(f));
    assert_eq!(f.count(Validity::Valid), n_bulk);
    assert_eq!(f.validity[n_bulk], Validity::Isolated);
    assert_eq!(f.lambda[n_bulk], 0.0);
    for i in n_bulk + 1..x.len() {
        assert_eq!(f.validity[i], Validity::IllConditioned, "particle {i}");
        assert!(
            f.lambda[i] <= a + 1e-9,
            "fallback never exceeds the true stretch"
        );
    }
    for i in n_bulk + 3..n_bulk + 13 {
        assert!(
            (f.lambda[i] - a).abs() < 1e-9,
            "filament particle {i}: {}",
            f.lambda[i]
        );
    }
}

/// validation.md's hard requirement: a hyperbolic stretch run until Λ_max passes
/// 1e200 gives λ exactly. Strain rate 1 along axes rotated by 0.3 rad: T = 240
/// gives Λ_max = e^480 ≈ 3.5e208 (F entries ~1e104), T = 360 gives
/// Λ_max = e^720 ≈ 1e312, beyond f64::MAX, so C = FᵀF cannot even be formed and
/// only the log-space path (ln σ_max of F scaled by its max entry) works.
/// Tolerance 1e-12 on λ (ln σ ≈ T to relative round-off 1e-15, divided by T).
/// 3D: diag(1, 0, −1) over T = 300 (Λ_max = e^600), same tolerance; the eq. 16
/// option (kernel at X) stays finite there: X is so stretched that no particle
/// has a neighbour within 2h in it (Isolated), the documented limit of eq. 16.
#[test]
fn stretch_beyond_1e200_gives_lambda_exactly() {
    let x = grid();
    let vol = vec![DX * DX; x.len()];
    let r = DMat2::from_angle(0.3);
    for &t in &[240.0, 360.0] {
        let e = |s: f64| {
            r * DMat2::from_diagonal(DVec2::new((s * t).exp(), (-s * t).exp())) * r.transpose()
        };
        let (fwd_map, back_map) = (e(1.0), e(-1.0));
        let xf: Vec<DVec2> = x.iter().map(|p| fwd_map * *p).collect();
        let x0: Vec<DVec2> = x.iter().map(|p| back_map * *p).collect();
        let out = evaluate(
            FtleParams::new(2.0 * DX),
            &vol,
            &x,
            0.0,
            Some((&x0, -t)),
            Some((&xf, t)),
        );
        for f in [&out.backward, &out.forward] {
            assert_eq!(f.count(Validity::Valid), x.len());
            assert!(
                max_err(&f.lambda, 1.0) < 1e-12,
                "T={t}: {:e}",
                max_err(&f.lambda, 1.0)
            );
            assert!(max_err(&f.lambda_t, t) < 1e-12 * t * 10.0);
        }
    }
    // 3D, eq. 16 option too: Λ_max = e^600.
    let x3 = lattice3(8, 0.1, 0.2, 4);
    let vol3 = vec![1e-3; x3.len()];
    let t: f64 = 300.0;
    let xf: Vec<DVec3> = x3
        .iter()
        .map(|p| DVec3::new(p.x * t.exp(), p.y, p.z * (-t).exp()))
        .collect();
    let x0: Vec<DVec3> = x3
        .iter()
        .map(|p| DVec3::new(p.x * (-t).exp(), p.y, p.z * t.exp()))
        .collect();
    for kc in [KernelConfiguration::Present, KernelConfiguration::Reference] {
        let p = FtleParams::new(0.2).with_kernel_configuration(kc);
        let out = evaluate(p, &vol3, &x3, 0.0, Some((&x0, -t)), Some((&xf, t)));
        let f = &out.forward;
        assert!(all_finite(f) && all_finite(&out.backward));
        if kc == KernelConfiguration::Present {
            assert_eq!(f.count(Validity::Valid), x3.len());
            assert!(max_err(&f.lambda, 1.0) < 1e-12);
            assert!(max_err(&out.backward.lambda, 1.0) < 1e-12);
        } else {
            // With the kernel at X the reference lattice is stretched by e^300
            // along z: no particle keeps a neighbour within 2h there (Isolated),
            // and no estimate exceeds the true stretch.
            for g in [f, &out.backward] {
                let counts: Vec<usize> = Validity::ALL.iter().map(|&v| g.count(v)).collect();
                assert_eq!(g.count(Validity::Isolated), x3.len(), "{counts:?}");
                assert!(g.lambda.iter().all(|&l| (0.0..=1.0 + 1e-9).contains(&l)));
            }
        }
    }
}

/// NaN positions: the particle itself is NonFinite (λ = 0); in the reference
/// configuration a NaN also taints its kernel neighbours' backward F (they are
/// NonFinite too), while the forward field is unaffected. Output stays finite.
#[test]
fn non_finite_positions_are_flagged_not_propagated() {
    let x = grid();
    let vol = vec![DX * DX; x.len()];
    let mut x0 = x.clone();
    x0[100] = DVec2::new(f64::NAN, 0.0);
    let mut xf = x.clone();
    xf[7] = DVec2::new(f64::INFINITY, 0.0);
    let mut xp = x.clone();
    xp[200] = DVec2::new(f64::NAN, f64::NAN);
    let out = evaluate(
        FtleParams::new(2.0 * DX),
        &vol,
        &xp,
        0.0,
        Some((&x0, -1.0)),
        Some((&xf, 1.0)),
    );
    assert!(all_finite(&out.backward) && all_finite(&out.forward));
    assert_eq!(out.backward.validity[100], Validity::NonFinite);
    assert_eq!(out.backward.validity[200], Validity::NonFinite);
    assert_eq!(out.forward.validity[200], Validity::NonFinite);
    assert_eq!(out.forward.validity[7], Validity::NonFinite);
    assert_eq!(out.forward.validity[100], Validity::Valid);
    let tainted = out.backward.count(Validity::NonFinite);
    assert!(
        tainted > 2 && tainted < 60,
        "neighbours of particle 100: {tainted}"
    );
}

#[test]
fn malformed_input_and_parameters_are_errors_not_panics() {
    let x = grid();
    let vol = vec![DX * DX; x.len()];
    let mut ev = FtleEvaluator::<DVec2>::new(FtleParams::new(2.0 * DX)).unwrap();
    let short = &x[..10];
    let err = ev
        .evaluate_new(&FtleInput {
            volume: &vol,
            present: Configuration::new(&x, 0.0),
            reference: Some(Configuration::new(short, -1.0)),
            future: None,
        })
        .unwrap_err();
    assert!(matches!(
        err,
        FtleEvaluateError::LengthMismatch {
            what: "reference",
            ..
        }
    ));
    let mut bad = vol.clone();
    bad[3] = 0.0;
    let err = ev
        .evaluate_new(&FtleInput {
            volume: &bad,
            present: Configuration::new(&x, 0.0),
            reference: Some(Configuration::new(&x, -1.0)),
            future: None,
        })
        .unwrap_err();
    assert_eq!(
        err,
        FtleEvaluateError::InvalidVolume {
            index: 3,
            value: 0.0
        }
    );
    let err = ev
        .evaluate_new(&FtleInput {
            volume: &vol,
            present: Configuration::new(&x, f64::NAN),
            reference: None,
            future: None,
        })
        .unwrap_err();
    assert!(matches!(
        err,
        FtleEvaluateError::NonFiniteTime {
            what: "present",
            ..
        }
    ));
    let mut ev_ref = FtleEvaluator::<DVec2>::new(
        FtleParams::new(0.1).with_kernel_configuration(KernelConfiguration::Reference),
    )
    .unwrap();
    let err = ev_ref
        .evaluate_new(&FtleInput {
            volume: &vol,
            present: Configuration::new(&x, 0.0),
            reference: None,
            future: Some(Configuration::new(&x, 1.0)),
        })
        .unwrap_err();
    assert_eq!(err, FtleEvaluateError::MissingReference);
    assert!(matches!(
        FtleEvaluator::<DVec2>::new(FtleParams::new(0.0)),
        Err(EvaluatorCreateError::SmoothingLength(_))
    ));
    let mut p = FtleParams::new(0.1);
    p.min_window = 0.0;
    assert!(matches!(
        FtleEvaluator::<DVec2>::new(p),
        Err(EvaluatorCreateError::MinWindow(_))
    ));
    p = FtleParams::new(0.1);
    p.max_condition = f64::NAN;
    assert!(FtleEvaluator::<DVec2>::new(p).is_err());
    // Nothing requested: empty fields, no error.
    let out = ev
        .evaluate_new(&FtleInput {
            volume: &vol,
            present: Configuration::new(&x, 0.0),
            reference: None,
            future: None,
        })
        .unwrap();
    assert!(out.backward.is_empty() && out.forward.is_empty());
}

/// Kernel at X (eq. 16) with the present configuration collapsed onto a line
/// (x = (X, 0)): the geometry at X is fine but B_x is exactly singular, so every
/// particle falls back to F ≈ B / ‖B_x‖₂. The fallback is a ratio of moments, so
/// it must not depend on the volume scale: volumes ×1e6 give the same λ (1e-12
/// relative; a fallback missing its normalisation would add ln(1e6)/T ≈ 13.8),
/// and λ stays O(anisotropy of M) (< 0.5; measured ≤ 0.28 at the edges).
#[test]
fn reference_kernel_with_collapsed_present_configuration_falls_back() {
    let x0 = grid();
    let x: Vec<DVec2> = x0.iter().map(|p| DVec2::new(p.x, 0.0)).collect();
    let p = FtleParams::new(2.0 * DX).with_kernel_configuration(KernelConfiguration::Reference);
    let run = |scale: f64| {
        let vol = vec![scale * DX * DX; x0.len()];
        evaluate(p, &vol, &x, 1.0, Some((&x0, 0.0)), Some((&x, 2.0)))
    };
    let (a, b) = (run(1.0), run(1e6));
    for (fa, fb) in [(&a.backward, &b.backward), (&a.forward, &b.forward)] {
        assert_eq!(fb.count(Validity::IllConditioned), x0.len());
        for (la, lb) in fa.lambda.iter().zip(&fb.lambda) {
            assert!(
                (la - lb).abs() <= 1e-12 * la.max(1.0) && *lb < 0.5,
                "{la} {lb}"
            );
        }
    }
}

/// 3D: a filament whose particles lie on one line that is not an axis
/// (rotated, so round-off makes M's minor entries nonzero). M = Σ r⊗r w is
/// rank one, so no gradient exists: every filament particle must be flagged
/// IllConditioned with a finite fallback that never exceeds the true stretch
/// (the strain diag(a, 0, −a); 1e-9 as in the 2D filament above). Found by the
/// composed-FTLE⁺ work: the Frobenius condition estimate of such an M came
/// out near 230 from round-off (its adjugate and determinant are both
/// round-off), so the garbage gradient was taken as Valid.
#[test]
fn a_3d_filament_on_a_skew_line_is_ill_conditioned_not_valid() {
    let a: f64 = 0.8;
    let t: f64 = 1.0;
    let map = |p: &DVec3| DVec3::new(p.x * (a * t).exp(), p.y, p.z * (-a * t).exp());
    let d = DVec3::new(1.0, 0.7, 0.3).normalize();
    let x: Vec<DVec3> = (0..12)
        .map(|k| DVec3::new(0.1, -0.2, 0.3) + d * (0.03 * k as f64))
        .collect();
    let vol = vec![DX * DX * DX; x.len()];
    let xf: Vec<DVec3> = x.iter().map(map).collect();
    let out = evaluate(
        FtleParams::new(2.0 * DX),
        &vol,
        &x,
        0.0,
        None,
        Some((&xf, t)),
    );
    let f = &out.forward;
    assert!(f.lambda.iter().chain(&f.lambda_t).all(|v| v.is_finite()));
    for i in 0..x.len() {
        assert_eq!(
            f.validity[i],
            Validity::IllConditioned,
            "particle {i}: λ {}",
            f.lambda[i]
        );
        assert!(f.lambda[i] <= a + 1e-9, "particle {i}: {}", f.lambda[i]);
    }
}
