//! Vortex-shedding frequency from a body's lift history (issue 14: the
//! Strouhal number of the Fig. 1 cylinder at Re = 100, validation.md).
//!
//! The estimator counts upward zero crossings of the lift coefficient about
//! its mean after a start-up transient, with a Schmitt trigger against
//! acoustic noise, and times them by linear interpolation between samples:
//! the frequency is (crossings − 1) / (last − first crossing time). The mean
//! is taken over whole periods (between the first and the last crossing of a
//! first pass), so a window that is not a whole number of periods does not
//! bias the level. Linear interpolation at a crossing is exact to third
//! order in the sample spacing for a sine (its curvature vanishes there).

/// What [`shedding`] measured from a lift history.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Shedding {
    /// Shedding frequency f (1/s): (periods) / (last − first crossing).
    pub frequency: f64,
    /// Whole periods between the first and the last counted crossing.
    pub periods: usize,
    /// Time of the first and the last counted crossing (s).
    pub span: (f64, f64),
    /// Mean of the signal over those whole periods.
    pub mean: f64,
    /// Half the peak-to-peak range of the signal over those periods.
    pub amplitude: f64,
}

impl Shedding {
    /// The Strouhal number f D / U of a body of size `d` (m) in a stream of
    /// speed `u` (m/s).
    pub fn strouhal(&self, d: f64, u: f64) -> f64 {
        self.frequency * d / u
    }
}

/// The centred moving average of an evenly sampled history `(t, value)` over
/// `window` seconds (the nearest whole number of samples, at least one):
/// each output point is the mean time and the mean value of that many
/// consecutive samples. It removes a component whose period is the window
/// (and its harmonics) exactly and keeps a linear signal unchanged: in a
/// weakly compressible channel the acoustic sloshing across the width W has
/// period 2W/c0, and averaging over it leaves the slower shedding.
pub fn moving_average(hist: &[(f64, f64)], window: f64) -> Vec<(f64, f64)> {
    if hist.len() < 2 {
        return hist.to_vec();
    }
    let dt = (hist[hist.len() - 1].0 - hist[0].0) / (hist.len() - 1) as f64;
    let w = ((window / dt).round() as usize).clamp(1, hist.len());
    hist.windows(w)
        .map(|s| {
            let (a, b) = s.iter().fold((0.0, 0.0), |(a, b), p| (a + p.0, b + p.1));
            (a / w as f64, b / w as f64)
        })
        .collect()
}

/// The mean of a sampled history `(t, value)` (sorted by t) over `[t0, t1]`
/// by the trapezoidal rule on the samples inside plus linearly interpolated
/// end points; NaN when the interval is empty or the history too short.
pub fn mean_over(hist: &[(f64, f64)], t0: f64, t1: f64) -> f64 {
    if hist.len() < 2 || t1 <= t0 {
        return f64::NAN;
    }
    let at = |t: f64| crate::validation::interp(hist, t);
    let mut pts = vec![(t0, at(t0))];
    pts.extend(hist.iter().copied().filter(|p| p.0 > t0 && p.0 < t1));
    pts.push((t1, at(t1)));
    let area: f64 = pts
        .windows(2)
        .map(|w| 0.5 * (w[0].1 + w[1].1) * (w[1].0 - w[0].0))
        .sum();
    area / (t1 - t0)
}

/// Upward crossings of `level` by the samples with t ≥ `t_from`: a crossing
/// counts once the signal has been below `level − band` since the last one
/// (the Schmitt trigger), at the linearly interpolated time where it passes
/// `level` upward.
fn up_crossings(hist: &[(f64, f64)], t_from: f64, level: f64, band: f64) -> Vec<f64> {
    let mut armed = false;
    let mut out = Vec::new();
    let mut prev: Option<(f64, f64)> = None;
    for &(t, v) in hist.iter().filter(|p| p.0 >= t_from) {
        if let Some((tp, vp)) = prev {
            if armed && vp < level && v >= level {
                out.push(tp + (level - vp) * (t - tp) / (v - vp));
                armed = false;
            }
        }
        if v < level - band {
            armed = true;
        }
        prev = Some((t, v));
    }
    out
}

/// The shedding frequency of the lift history `hist` (`(t, Cl)` sorted by t)
/// after `t_from` (the end of the start-up transient). The trigger band is
/// `band` times the signal's half range after `t_from` (0.3 rejects noise
/// of up to 30% of the amplitude). `None` with fewer than two counted
/// crossings (less than one period).
pub fn shedding(hist: &[(f64, f64)], t_from: f64, band: f64) -> Option<Shedding> {
    let tail: Vec<(f64, f64)> = hist.iter().copied().filter(|p| p.0 >= t_from).collect();
    let (lo, hi) = tail
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
            (a.min(p.1), b.max(p.1))
        });
    if tail.len() < 3 || hi.partial_cmp(&lo) != Some(std::cmp::Ordering::Greater) {
        return None;
    }
    let half = 0.5 * (hi - lo);
    let t_end = tail[tail.len() - 1].0;
    // First pass about the mean of the whole tail, then about the mean over
    // the whole periods that pass found.
    let first = up_crossings(&tail, t_from, mean_over(&tail, t_from, t_end), band * half);
    let (&a, &b) = (first.first()?, first.last()?);
    if first.len() < 2 {
        return None;
    }
    let level = mean_over(&tail, a, b);
    let c = up_crossings(&tail, t_from, level, band * half);
    if c.len() < 2 {
        return None;
    }
    let (a, b) = (c[0], c[c.len() - 1]);
    let periods = c.len() - 1;
    let inside = tail.iter().filter(|p| p.0 >= a && p.0 <= b);
    let (lo, hi) = inside.fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), p| {
        (l.min(p.1), h.max(p.1))
    });
    Some(Shedding {
        frequency: periods as f64 / (b - a),
        periods,
        span: (a, b),
        mean: mean_over(&tail, a, b),
        amplitude: 0.5 * (hi - lo),
    })
}

/// The frequency (1/s) of the largest peak of the Hann-windowed spectrum of
/// `hist` (`(t, value)`, sorted, evenly sampled) after `t_from`, its mean
/// removed: the Fourier sum is scanned from 1/T (T: the window's length) to
/// the Nyquist frequency in steps of 1/(8T), and the best bracket refined by
/// golden-section search to 1e-10 of the frequency. The Hann window keeps the
/// leakage of the mirror frequency −f (and of other components) out of the
/// peak, so a sampled sine gives its frequency to about 1e-6 over a window of
/// tens of periods whatever its phase. `None` with fewer than 8 samples.
/// Robust where zero crossings are not: a weak, intermittent lift (coarse
/// SPH shedding) drops crossings, and the spectrum still peaks at the
/// shedding frequency.
pub fn spectral_peak(hist: &[(f64, f64)], t_from: f64) -> Option<f64> {
    let tail: Vec<(f64, f64)> = hist.iter().copied().filter(|p| p.0 >= t_from).collect();
    let n = tail.len();
    if n < 8 {
        return None;
    }
    let (t0, t1) = (tail[0].0, tail[n - 1].0);
    let span = t1 - t0;
    if span.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
        return None;
    }
    let mean = tail.iter().map(|p| p.1).sum::<f64>() / n as f64;
    let tau = 2.0 * std::f64::consts::PI;
    let weighted: Vec<(f64, f64)> = tail
        .iter()
        .map(|&(t, v)| {
            let w = 0.5 * (1.0 - (tau * (t - t0) / span).cos());
            (t - t0, w * (v - mean))
        })
        .collect();
    let power = |f: f64| {
        let (mut c, mut s) = (0.0, 0.0);
        for &(t, v) in &weighted {
            let (sn, cs) = (tau * f * t).sin_cos();
            c += v * cs;
            s += v * sn;
        }
        c * c + s * s
    };
    let nyquist = 0.5 * (n - 1) as f64 / span;
    let step = 1.0 / (8.0 * span);
    let (mut best, mut f_best) = (f64::NEG_INFINITY, f64::NAN);
    let mut f = 1.0 / span;
    while f <= nyquist {
        let p = power(f);
        if p > best {
            best = p;
            f_best = f;
        }
        f += step;
    }
    // Golden-section search on [f_best − step, f_best + step].
    let g = 0.5 * (5f64.sqrt() - 1.0);
    let (mut a, mut b) = (f_best - step, f_best + step);
    let (mut x1, mut x2) = (b - g * (b - a), a + g * (b - a));
    let (mut p1, mut p2) = (power(x1), power(x2));
    while b - a > 1e-10 * f_best {
        if p1 > p2 {
            b = x2;
            x2 = x1;
            p2 = p1;
            x1 = b - g * (b - a);
            p1 = power(x1);
        } else {
            a = x1;
            x1 = x2;
            p1 = p2;
            x2 = a + g * (b - a);
            p2 = power(x2);
        }
    }
    Some(0.5 * (a + b))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The spectral peak of a sampled sine with a mean and a faster second
    /// component (an acoustic mode at 4 f and half the amplitude) is its
    /// frequency to 1e-5 relative (measured 8e-9 .. 2.3e-8 for the three
    /// phases: the Hann window's residual leakage from the other peaks over
    /// ≈ 40 periods; the bound leaves room for other phases and platforms),
    /// over a window that is not a whole number of periods.
    #[test]
    fn spectral_peak_of_a_synthetic_sine_is_exact() {
        let f = 0.164;
        let dt = 0.25;
        for phi in [0.0, 0.9, 2.3] {
            let hist: Vec<(f64, f64)> = (0..1000)
                .map(|k| {
                    let t = k as f64 * dt;
                    let w = 2.0 * std::f64::consts::PI * f * t;
                    (
                        t,
                        1.6 + 0.3 * (w + phi).sin() + 0.15 * (4.0 * w + 1.0).sin(),
                    )
                })
                .collect();
            let p = spectral_peak(&hist, 10.0).expect("a peak");
            assert!((p / f - 1.0).abs() < 1e-5, "phase {phi}: {p}");
        }
        assert_eq!(spectral_peak(&[(0.0, 1.0); 4], 0.0), None);
    }

    /// A sampled sine c + A sin(2π f t + φ) after a transient: the frequency
    /// is recovered to 1e-6 relative (the interpolation error at a crossing
    /// is O((2π f Δt)³/6)·period fractions: 2e-7 here with 24 samples a
    /// period), and the mean and amplitude to the sampling's resolution.
    #[test]
    fn shedding_of_a_synthetic_sine_is_exact() {
        let (f, amp, c, phi) = (0.164, 0.3, 0.05, 0.7);
        let dt = 1.0 / (f * 24.0) * 0.987; // not commensurate with the period
        let hist: Vec<(f64, f64)> = (0..2000)
            .map(|k| {
                let t = k as f64 * dt;
                // A decaying transient before t = 20 that the window skips.
                let tr = if t < 20.0 {
                    5.0 * (-(t / 3.0)).exp()
                } else {
                    0.0
                };
                (
                    t,
                    c + tr + amp * (2.0 * std::f64::consts::PI * f * t + phi).sin(),
                )
            })
            .collect();
        let s = shedding(&hist, 20.0, 0.3).expect("periods");
        assert!((s.frequency / f - 1.0).abs() < 1e-6, "{s:?}");
        assert!(s.periods >= 40, "{s:?}");
        assert!((s.strouhal(1.0, 1.0) - f).abs() < 1e-6 * f);
        // The mean over whole periods by the trapezoidal rule: exact to the
        // rule's O(Δt²) error times the amplitude (≈ 1e-4).
        assert!((s.mean - c).abs() < 1e-3, "{s:?}");
        // Sampled peaks miss the true peak by at most 1 − cos(π/24).
        assert!(s.amplitude <= amp && s.amplitude > amp * 0.99, "{s:?}");
    }

    /// Noise of up to 25% of the amplitude (uniform, a fixed LCG sequence)
    /// adds no crossings: the frequency of a noisy sine is within 1% (each
    /// counted crossing moves by at most about a sample, 1/20 period, over
    /// ≥ 55 periods).
    #[test]
    fn the_trigger_rejects_sample_noise() {
        let f = 0.2;
        let dt = 0.25;
        let mut state = 12345u64;
        let hist: Vec<(f64, f64)> = (0..1200)
            .map(|k| {
                let t = k as f64 * dt;
                state = state
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                let noise = 0.25 * (2.0 * (state >> 11) as f64 / (1u64 << 53) as f64 - 1.0);
                (t, (2.0 * std::f64::consts::PI * f * t).sin() + noise)
            })
            .collect();
        let s = shedding(&hist, 0.0, 0.3).expect("periods");
        assert!(s.periods >= 55 && s.periods <= 60, "{s:?}");
        assert!((s.frequency / f - 1.0).abs() < 0.01, "{s:?}");
        // Without the trigger (band 0) the noise doubles crossings.
        let raw = shedding(&hist, 0.0, 0.0).expect("periods");
        assert!(raw.periods > s.periods, "{raw:?}");
    }

    /// The moving average over one period of a fast sine removes it
    /// exactly (to round-off) and keeps the linear part.
    #[test]
    fn the_moving_average_removes_a_component_of_its_period() {
        let dt = 0.25;
        let hist: Vec<(f64, f64)> = (0..200)
            .map(|k| {
                let t = k as f64 * dt;
                (
                    t,
                    0.5 + 0.1 * t + (2.0 * std::f64::consts::PI * t / 2.0).sin(),
                )
            })
            .collect();
        let m = moving_average(&hist, 2.0);
        assert_eq!(m.len(), 200 - 8 + 1);
        for &(t, v) in &m {
            assert!((v - (0.5 + 0.1 * t)).abs() < 1e-12, "{t} {v}");
        }
    }

    #[test]
    fn too_short_a_history_has_no_frequency() {
        let hist = [(0.0, 0.0), (1.0, 1.0), (2.0, -1.0)];
        assert_eq!(shedding(&hist, 0.0, 0.3), None);
        assert!(mean_over(&hist, 1.0, 1.0).is_nan());
        assert!((mean_over(&[(0.0, 0.0), (2.0, 2.0)], 0.0, 2.0) - 1.0).abs() < 1e-15);
    }
}
