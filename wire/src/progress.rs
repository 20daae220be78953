//! The one progress bar of sph-lcs, drawn on stderr by `solver` (standalone)
//! and `launch` (for the whole run): sim time against end time, steps/s,
//! frames, ETA. On a terminal it redraws one line five times a second;
//! otherwise (a log, a pipe) it prints a plain line every 5 s.

use std::io::Write;
use std::time::{Duration, Instant};

/// What the bar shows.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ProgressState {
    /// Simulation time (s).
    pub time: f64,
    /// End time (s).
    pub end: f64,
    /// Solver steps so far.
    pub step: u64,
    /// Particle frames (written or recorded).
    pub frames: u64,
    /// FTLE⁽⁻⁾ and FTLE⁽⁺⁾ frames, where known.
    pub ftle: Option<(u64, u64)>,
}

/// The bar's text for `s` after `wall` seconds at `steps_per_s` (pure, for tests).
pub fn progress_text(s: &ProgressState, steps_per_s: f64, wall: f64) -> String {
    let frac = if s.end > 0.0 && s.time.is_finite() {
        (s.time / s.end).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let eta = if frac > 0.0 {
        fmt_eta(wall * (1.0 - frac) / frac)
    } else {
        "?".into()
    };
    let w = 24;
    let filled = ((frac * w as f64).round() as usize).min(w);
    let ftle = match s.ftle {
        Some((b, f)) => format!(" (FTLE- {b}, FTLE+ {f})"),
        None => String::new(),
    };
    format!(
        "[{}{}] t {:.3}/{:.3} s | step {} | {:.0} steps/s | frames {}{} | ETA {}",
        "#".repeat(filled),
        ".".repeat(w - filled),
        s.time,
        s.end,
        s.step,
        steps_per_s,
        s.frames,
        ftle,
        eta
    )
}

/// `m:ss`, or `?` when not finite.
fn fmt_eta(s: f64) -> String {
    if !s.is_finite() || s < 0.0 {
        return "?".into();
    }
    let s = s.round() as u64;
    format!("{}:{:02}", s / 60, s % 60)
}

/// A progress bar on stderr.
#[derive(Debug)]
pub struct ProgressBar {
    tty: bool,
    start: Instant,
    last_draw: Option<Instant>,
    rate_from: Option<(Instant, u64)>,
    drawn: bool,
}

impl ProgressBar {
    /// A bar; `tty` redraws one line in place, otherwise a line every 5 s.
    pub fn new(tty: bool) -> Self {
        Self {
            tty,
            start: Instant::now(),
            last_draw: None,
            rate_from: None,
            drawn: false,
        }
    }

    /// A bar that redraws in place when stderr is a terminal.
    pub fn for_stderr() -> Self {
        use std::io::IsTerminal;
        Self::new(std::io::stderr().is_terminal())
    }

    /// True when drawing in place on a terminal.
    pub fn is_tty(&self) -> bool {
        self.tty
    }

    fn period(&self) -> Duration {
        if self.tty {
            Duration::from_millis(200)
        } else {
            Duration::from_secs(5)
        }
    }

    /// Draw when a redraw is due (or `force`).
    pub fn draw(&mut self, s: &ProgressState, force: bool) {
        let now = Instant::now();
        if !force && self.last_draw.is_some_and(|t| now - t < self.period()) {
            return;
        }
        self.last_draw = Some(now);
        let (t0, s0) = *self.rate_from.get_or_insert((now, s.step));
        let dt = (now - t0).as_secs_f64();
        let rate = if dt > 0.0 {
            s.step.saturating_sub(s0) as f64 / dt
        } else {
            0.0
        };
        let line = progress_text(s, rate, self.start.elapsed().as_secs_f64());
        let mut e = std::io::stderr().lock();
        if self.tty {
            let _ = write!(e, "\r{line}\x1b[K");
        } else {
            let _ = writeln!(e, "{line}");
        }
        let _ = e.flush();
        self.drawn = true;
    }

    /// Clear the bar's line so a message can be printed on its own line.
    pub fn interrupt(&self) {
        if self.tty && self.drawn {
            eprint!("\r\x1b[K");
        }
    }

    /// End the bar's line.
    pub fn finish(&mut self) {
        if self.tty && self.drawn {
            eprintln!();
        }
        self.drawn = false;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_shows_fraction_rate_frames_and_eta() {
        let s = ProgressState {
            time: 0.5,
            end: 1.0,
            step: 100,
            frames: 11,
            ftle: Some((11, 6)),
        };
        let t = progress_text(&s, 42.4, 10.0);
        assert!(t.starts_with(&format!("[{}{}]", "#".repeat(12), ".".repeat(12))));
        assert!(t.contains("t 0.500/1.000 s"), "{t}");
        assert!(t.contains("42 steps/s"), "{t}");
        assert!(t.contains("frames 11 (FTLE- 11, FTLE+ 6)"), "{t}");
        // Half-way after 10 s: 10 s to go.
        assert!(t.ends_with("ETA 0:10"), "{t}");
        let t0 = progress_text(&ProgressState::default(), 0.0, 0.0);
        assert!(
            t0.ends_with("ETA ?") && t0.contains(&".".repeat(24)),
            "{t0}"
        );
        // Past the end or a zero end time never overfills the bar.
        let over = progress_text(
            &ProgressState {
                time: 3.0,
                end: 1.0,
                ..s
            },
            1.0,
            1.0,
        );
        assert!(over.contains(&"#".repeat(24)), "{over}");
    }
}
