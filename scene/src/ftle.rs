//! FTLE windows in seconds: the scene's `[ftle]` table.
//!
//! The FTLE daemon counts its windows in output frames (the FTLE⁽⁺⁾ lag, the
//! optional sliding FTLE⁽⁻⁾ window), so the same frame count means 2.5 s on
//! the double gyre (output every 0.5 s) and 0.05 s on a dam break written
//! every 0.01 s. A scene names its windows in seconds instead; this module
//! turns them into whole frames of the scene's output interval and refuses a
//! window that is not one.
//!
//! ```toml
//! [ftle]
//! forward_horizon = 0.1   # FTLE⁺ of frame t uses frame t + 0.1 s
//! backward_horizon = 0.5  # FTLE⁻ over [t − 0.5 s, t]; absent: from t0
//! method = "composed"     # FTLE⁻ as a product of frame-to-frame gradients
//! ```

use crate::Scene;
use serde::Deserialize;

/// The `[ftle]` table: windows in seconds.
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct FtleWindows {
    /// T of FTLE⁽⁺⁾ (s): a whole number of output intervals. Default: the
    /// whole number of intervals nearest to [`DEFAULT_FORWARD_FRACTION`] of
    /// the run (at least one), see [`Scene::forward_lag_frames`].
    #[serde(default)]
    pub forward_horizon: Option<f64>,
    /// Sliding FTLE⁽⁻⁾ window (s), a whole number of output intervals.
    /// Absent: FTLE⁽⁻⁾ against the solver's reference positions (t0 = 0),
    /// the paper's choice.
    #[serde(default)]
    pub backward_horizon: Option<f64>,
    /// How FTLE⁽⁻⁾ is evaluated. Absent: [`FtleMethod::Direct`].
    #[serde(default)]
    pub method: Option<FtleMethod>,
}

/// How FTLE⁽⁻⁾ is evaluated (the daemon's `--backward-method`).
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum FtleMethod {
    /// The paper's direct evaluation (eqs. 16–18) against the reference.
    #[default]
    Direct,
    /// The product of frame-to-frame gradients: no saturation once
    /// neighbours have drifted beyond the kernel support (long windows).
    Composed,
}

impl std::str::FromStr for FtleMethod {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "direct" => Ok(FtleMethod::Direct),
            "composed" => Ok(FtleMethod::Composed),
            _ => Err(format!(
                "`{s}` is not an FTLE method: use direct or composed"
            )),
        }
    }
}

impl FtleMethod {
    /// The name the daemon and the run metadata use.
    pub fn name(self) -> &'static str {
        match self {
            FtleMethod::Direct => "direct",
            FtleMethod::Composed => "composed",
        }
    }
}

/// Without `ftle.forward_horizon`, FTLE⁽⁺⁾ looks this fraction of the run
/// ahead (rounded to whole frames): long enough to show structure on any
/// time scale the scene was written for, short enough that most frames get
/// an FTLE⁽⁺⁾ before the run ends.
pub const DEFAULT_FORWARD_FRACTION: f64 = 0.1;

/// Relative slack when a window in seconds is matched to whole frames: the
/// frame times are k · interval in f64, so 0.1 s at 0.02 s is 5.000000000000001
/// intervals.
const WHOLE_FRAME_TOLERANCE: f64 = 1e-6;

/// `seconds` as a whole number (≥ 1) of output intervals `interval`, or why
/// not (the message names the nearest windows that are).
pub fn frames_of(seconds: f64, interval: f64) -> Result<usize, String> {
    if !(seconds.is_finite() && seconds > 0.0) {
        return Err(format!(
            "expected a positive time in seconds, found {seconds}"
        ));
    }
    if !(interval.is_finite() && interval > 0.0) {
        return Err(format!(
            "the output interval {interval} s is not a positive time"
        ));
    }
    let k = seconds / interval;
    if k > u32::MAX as f64 {
        return Err(format!(
            "{seconds} s is {k:.3e} output intervals ({interval} s each); expected at most {}",
            u32::MAX
        ));
    }
    let n = k.round();
    if k < 1.0 - WHOLE_FRAME_TOLERANCE {
        return Err(format!(
            "{seconds} s is shorter than one output interval ({interval} s); the shortest window is {interval} s"
        ));
    }
    if (k - n).abs() > WHOLE_FRAME_TOLERANCE * n {
        let (lo, hi) = (k.floor().max(1.0), k.floor() + 1.0);
        return Err(format!(
            "{seconds} s is {k:.4} output intervals ({interval} s each); expected a whole number of them, e.g. {} s or {} s",
            lo * interval,
            hi * interval
        ));
    }
    Ok(n as usize)
}

impl Scene {
    /// The FTLE⁽⁺⁾ lag in output frames: `ftle.forward_horizon` in frames,
    /// else the whole number of frames nearest to
    /// [`DEFAULT_FORWARD_FRACTION`] · `time.end` (at least one).
    pub fn forward_lag_frames(&self) -> usize {
        let iv = self.time.output_interval;
        match self.ftle.forward_horizon {
            // Validated at load: a whole number of frames.
            Some(s) => frames_of(s, iv).unwrap_or(1),
            None => ((DEFAULT_FORWARD_FRACTION * self.time.end / iv).round() as usize).max(1),
        }
    }

    /// The sliding FTLE⁽⁻⁾ window in output frames (`ftle.backward_horizon`),
    /// or `None` for FTLE⁽⁻⁾ against the reference positions.
    pub fn backward_window_frames(&self) -> Option<usize> {
        let iv = self.time.output_interval;
        self.ftle
            .backward_horizon
            .map(|s| frames_of(s, iv).unwrap_or(1))
    }

    /// Validation of `[ftle]`: each window a whole number of output
    /// intervals. (A window longer than the run is only a warning,
    /// [`Scene::ftle_warnings`]: a shorter `--end` makes one of any window.)
    pub(crate) fn validate_ftle(&self) -> Result<(), (String, String)> {
        for (key, v) in [
            ("ftle.forward_horizon", self.ftle.forward_horizon),
            ("ftle.backward_horizon", self.ftle.backward_horizon),
        ] {
            let Some(s) = v else { continue };
            frames_of(s, self.time.output_interval).map_err(|m| (key.to_string(), m))?;
        }
        Ok(())
    }

    /// Warnings about `[ftle]` for the preflight: a window longer than the
    /// run means no frame gets that FTLE.
    pub fn ftle_warnings(&self) -> Vec<crate::SceneWarning> {
        let end = self.time.end;
        [
            ("ftle.forward_horizon", self.ftle.forward_horizon, "FTLE⁺"),
            (
                "ftle.backward_horizon",
                self.ftle.backward_horizon,
                "sliding FTLE⁻",
            ),
        ]
        .into_iter()
        .filter_map(|(key, v, what)| {
            let s = v?;
            (s > end * (1.0 + WHOLE_FRAME_TOLERANCE)).then(|| crate::SceneWarning {
                key: key.into(),
                message: format!(
                    "{s} s is longer than the run (time.end = {end} s): no frame will get an {what}"
                ),
            })
        })
        .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn scene(ftle: &str, end: f64, iv: f64) -> Result<Scene, crate::SceneLoadError> {
        let text = format!(
            "name = \"t\"\nkind = \"kinematic\"\ndim = 2\n\
             [domain]\nmin = [0.0, 0.0]\nmax = [2.0, 1.0]\n\
             [resolution]\ndx = 0.05\n\
             [time]\nend = {end}\noutput_interval = {iv}\ndt = 0.01\n\
             [flow]\ntype = \"double-gyre\"\na = 0.1\nepsilon = 0.25\nomega = 0.6\n\
             [[fluid-block]]\nmin = [0.0, 0.0]\nmax = [2.0, 1.0]\n{ftle}"
        );
        Scene::parse(&text, Path::new("t.toml"))
    }

    #[test]
    fn windows_in_seconds_become_whole_frames() {
        let s = scene(
            "[ftle]\nforward_horizon = 0.1\nbackward_horizon = 0.3",
            1.0,
            0.02,
        )
        .unwrap();
        assert_eq!(s.forward_lag_frames(), 5);
        assert_eq!(s.backward_window_frames(), Some(15));
        // 2.5 s at 0.5 s: the double gyre's five frames.
        let s = scene("[ftle]\nforward_horizon = 2.5", 15.0, 0.5).unwrap();
        assert_eq!(s.forward_lag_frames(), 5);
        assert_eq!(s.backward_window_frames(), None);
    }

    #[test]
    fn the_method_is_direct_unless_the_scene_names_composed() {
        assert_eq!(scene("", 1.0, 0.02).unwrap().ftle.method, None);
        let s = scene("[ftle]\nmethod = \"composed\"", 1.0, 0.02).unwrap();
        assert_eq!(s.ftle.method, Some(FtleMethod::Composed));
        let e = scene("[ftle]\nmethod = \"grid\"", 1.0, 0.02)
            .unwrap_err()
            .to_string();
        assert!(e.contains("method") && e.contains("composed"), "{e}");
        assert_eq!("composed".parse(), Ok(FtleMethod::Composed));
        assert!("Composed".parse::<FtleMethod>().is_err());
    }

    #[test]
    fn default_horizon_is_a_tenth_of_the_run() {
        // end 1 s, 0.02 s: 0.1 s = 5 frames; end 0.6 s, 0.01 s: 6 frames;
        // a run of two frames still gets a lag of one.
        assert_eq!(scene("", 1.0, 0.02).unwrap().forward_lag_frames(), 5);
        assert_eq!(scene("", 0.6, 0.01).unwrap().forward_lag_frames(), 6);
        assert_eq!(scene("", 0.2, 0.1).unwrap().forward_lag_frames(), 1);
    }

    #[test]
    fn a_window_that_is_not_whole_frames_is_refused_by_key() {
        let e = scene("[ftle]\nforward_horizon = 0.09", 1.0, 0.02)
            .unwrap_err()
            .to_string();
        assert!(e.contains("ftle.forward_horizon"), "{e}");
        assert!(e.contains("4.5000 output intervals"), "{e}");
        assert!(e.contains("0.08 s or 0.1 s"), "{e}");
        let e = scene("[ftle]\nbackward_horizon = 0.01", 1.0, 0.02)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("ftle.backward_horizon") && e.contains("shorter than one"),
            "{e}"
        );
        let s = scene("[ftle]\nforward_horizon = 2.0", 1.0, 0.02).expect("a warning only");
        let w = s.ftle_warnings();
        assert_eq!(w.len(), 1);
        assert_eq!(w[0].key, "ftle.forward_horizon");
        assert!(w[0].message.contains("longer than the run"), "{}", w[0]);
        assert!(scene("[ftle]\nforward_horizon = 1.0", 1.0, 0.02)
            .unwrap()
            .ftle_warnings()
            .is_empty());
        let e = scene("[ftle]\nforward_horizon = -1.0", 1.0, 0.02)
            .unwrap_err()
            .to_string();
        assert!(e.contains("positive"), "{e}");
        let e = scene("[ftle]\nhorizon = 1.0", 1.0, 0.02)
            .unwrap_err()
            .to_string();
        assert!(e.contains("horizon"), "unknown key named: {e}");
    }

    #[test]
    fn frames_of_guards_its_inputs() {
        assert!(frames_of(f64::NAN, 0.1).is_err());
        assert!(frames_of(1.0, 0.0).is_err());
        assert!(frames_of(1e300, 1e-300).is_err());
        assert_eq!(frames_of(0.30000000000000004, 0.1), Ok(3));
    }
}
