//! Published reference data the solver is validated against, shared by its
//! tests (`tests/dam_break.rs`) and the accuracy study (`sph-study`): one
//! copy of each table and of the interpolation used to compare with it.
//!
//! Tables as in `shared/reference/validation.md`.

/// Martin & Moyce (1952, Phil. Trans. R. Soc. A 244) dam-break surge-front
/// points (T, Z) with T ≤ 2.5: T = t √(2g/L), Z = front position / L.
pub const MARTIN_MOYCE: [(f64, f64); 3] = [(0.832, 1.217), (1.219, 1.474), (1.997, 2.292)];

/// Koshizuka & Oka (1996, Nucl. Sci. Eng. 123) dam-break surge-front points
/// (T, Z) with T ≤ 2.5, in the same units as [`MARTIN_MOYCE`].
pub const KOSHIZUKA_OKA: [(f64, f64); 6] = [
    (0.381, 1.111),
    (0.769, 1.252),
    (1.153, 1.505),
    (1.537, 1.892),
    (1.935, 2.241),
    (2.323, 2.615),
];

/// Linear interpolation of a history `(t, value)` sorted by `t` at `t`
/// (extrapolated linearly from the first or last two points outside its
/// range); NaN when the history has fewer than two points.
pub fn interp(hist: &[(f64, f64)], t: f64) -> f64 {
    if hist.len() < 2 {
        return f64::NAN;
    }
    let k = hist.partition_point(|p| p.0 < t).clamp(1, hist.len() - 1);
    let (a, b) = (hist[k - 1], hist[k]);
    a.1 + (b.1 - a.1) * (t - a.0) / (b.0 - a.0)
}

/// Buchner (2002) dam-break wall pressure on the right wall at y = 0.2H:
/// bin means (t*, p/(ρgH)) of the digitised signal, t* = t√(g/H)
/// (validation.md).
pub const BUCHNER_P: [(f64, f64); 19] = [
    (2.50, 0.230),
    (2.75, 0.639),
    (3.00, 0.610),
    (3.25, 0.544),
    (3.50, 0.539),
    (3.75, 0.539),
    (4.00, 0.553),
    (4.25, 0.553),
    (4.50, 0.550),
    (4.75, 0.525),
    (5.25, 0.525),
    (5.50, 0.575),
    (5.75, 0.753),
    (6.00, 0.642),
    (6.25, 0.568),
    (6.50, 0.482),
    (6.75, 0.494),
    (7.00, 0.470),
    (7.25, 0.440),
];

/// Buchner's onset: p/(ρgH) first exceeds 0.2 at t* = 2.51.
pub const BUCHNER_ONSET: (f64, f64) = (0.2, 2.51);

/// Buchner's plateau: mean p/(ρgH) = 0.546 over t* = 3.2–4.2.
pub const BUCHNER_PLATEAU: (f64, f64, f64) = (3.2, 4.2, 0.546);

/// What a wall-pressure signal shows against [`BUCHNER_P`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WallPressure {
    /// First time the signal exceeds the onset level (linear between
    /// samples); `None` if it never does.
    pub onset: Option<f64>,
    /// Mean over the plateau interval (sample mean; the samples are every
    /// step, nearly uniform in time).
    pub plateau_mean: f64,
    /// Standard deviation over the plateau interval of the signal about its
    /// centred moving mean of the given width: the acoustic noise.
    pub noise_std: f64,
    /// Samples in the plateau interval.
    pub plateau_samples: usize,
}

/// The onset, plateau mean and noise of a pressure series `(t, p)` sorted by
/// time: onset at `level`, plateau over `[t0, t1]`, noise about a moving
/// mean of width `window`. O(n) (two pointers). `None` without a sample in
/// the plateau interval.
pub fn wall_pressure(
    series: &[(f64, f64)],
    level: f64,
    (t0, t1): (f64, f64),
    window: f64,
) -> Option<WallPressure> {
    let onset = series.windows(2).find_map(|w| {
        let ((ta, pa), (tb, pb)) = (w[0], w[1]);
        (pa <= level && pb > level).then(|| ta + (level - pa) / (pb - pa) * (tb - ta))
    });
    let idx: Vec<usize> = (0..series.len())
        .filter(|&i| series[i].0 >= t0 && series[i].0 <= t1)
        .collect();
    if idx.is_empty() {
        return None;
    }
    let mean = idx.iter().map(|&i| series[i].1).sum::<f64>() / idx.len() as f64;
    let (mut lo, mut hi, mut sum) = (0usize, 0usize, 0.0f64);
    let mut var = 0.0;
    for &i in &idx {
        let t = series[i].0;
        while hi < series.len() && series[hi].0 <= t + 0.5 * window {
            sum += series[hi].1;
            hi += 1;
        }
        while series[lo].0 < t - 0.5 * window {
            sum -= series[lo].1;
            lo += 1;
        }
        let m = sum / (hi - lo) as f64;
        var += (series[i].1 - m).powi(2);
    }
    Some(WallPressure {
        onset,
        plateau_mean: mean,
        noise_std: (var / idx.len() as f64).sqrt(),
        plateau_samples: idx.len(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A ramp with a sine on top: the onset is where the ramp crosses the
    /// level, the plateau mean the ramp's mean, and the noise the sine's
    /// RMS (its period is short against the window, so the moving mean
    /// removes it and keeps the ramp).
    #[test]
    fn wall_pressure_statistics_of_a_known_signal() {
        let (a, f) = (0.05, 50.0);
        let s: Vec<(f64, f64)> = (0..=60_000)
            .map(|i| {
                let t = i as f64 * 1e-4;
                let base = if t < 2.0 {
                    0.0
                } else {
                    (0.5 * (t - 2.0)).min(0.5)
                };
                (
                    t,
                    base + if t > 3.0 {
                        a * (2.0 * std::f64::consts::PI * f * t).sin()
                    } else {
                        0.0
                    },
                )
            })
            .collect();
        let w = wall_pressure(&s, 0.2, (3.2, 4.2), 0.2).unwrap();
        assert!((w.onset.unwrap() - 2.4).abs() < 1e-9, "{w:?}");
        assert!((w.plateau_mean - 0.5).abs() < 1e-4, "{w:?}");
        let rms = a / 2f64.sqrt();
        assert!((w.noise_std - rms).abs() < 0.02 * rms, "{w:?}");
        assert!(wall_pressure(&s, 0.2, (7.0, 8.0), 0.2).is_none());
    }

    #[test]
    fn interp_is_linear_between_points_and_nan_without_two() {
        let h = [(0.0, 1.0), (1.0, 3.0), (2.0, 4.0)];
        assert_eq!(interp(&h, 0.5), 2.0);
        assert_eq!(interp(&h, 1.5), 3.5);
        assert_eq!(interp(&h, 3.0), 5.0);
        assert!(interp(&h[..1], 0.5).is_nan());
    }
}
