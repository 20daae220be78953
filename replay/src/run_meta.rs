//! What a recording says about its run: the live FTLE parameters (metadata
//! `run`) and the scene's periodic axes (the attached scene file).

use sph_core::Periodicity;
pub use sph_render::body::{bodies_of_scene, Body};
use std::collections::BTreeMap;

/// The live daemon's parameters as the recording states them.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RunMeta {
    /// Metadata records by name.
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    /// Attached scene text, if any.
    pub scene: Option<(String, String)>,
}

impl RunMeta {
    /// The live forward lag (`forward_lag_frames`, launch's default 5 if absent).
    pub fn forward_lag(&self) -> usize {
        self.run("forward_lag_frames")
            .and_then(|v| v.parse().ok())
            .unwrap_or(5)
    }

    /// The live backward window: `None` = solver reference positions.
    pub fn backward_window(&self) -> Option<usize> {
        self.run("backward_window_frames")
            .and_then(|v| v.parse().ok())
    }

    /// A key of metadata `run`.
    pub fn run(&self, key: &str) -> Option<&str> {
        self.metadata.get("run")?.get(key).map(String::as_str)
    }

    /// Periodic axes from the attached scene's `[domain]` (`min`, `max`,
    /// `periodic`), as `launch` passes them to the daemon.
    pub fn periodicity(&self) -> Periodicity {
        self.scene
            .as_ref()
            .map(|(_, t)| periodicity_of_scene(t))
            .unwrap_or(Periodicity::NONE)
    }

    /// Read the metadata records and attachments that come before a
    /// recording's first message; returns them and that first other event
    /// (`None` for a file with no messages).
    pub fn read_leading(
        reader: &mut crate::RecordingReader,
    ) -> Result<(Self, Option<crate::Event>), crate::ReplayError> {
        let mut meta = Self::default();
        while let Some(ev) = reader.next_event()? {
            match ev {
                crate::Event::Metadata { .. } | crate::Event::Attachment { .. } => meta.absorb(&ev),
                other => return Ok((meta, Some(other))),
            }
        }
        Ok((meta, None))
    }

    /// Take a metadata record or attachment into account.
    pub fn absorb(&mut self, ev: &crate::Event) {
        match ev {
            crate::Event::Metadata { name, metadata } => {
                self.metadata.insert(name.clone(), metadata.clone());
            }
            crate::Event::Attachment {
                name,
                media_type,
                data,
            } if self.scene.is_none()
                && (media_type == "application/toml" || name.ends_with(".toml")) =>
            {
                self.scene = Some((name.clone(), String::from_utf8_lossy(data).into_owned()));
            }
            _ => {}
        }
    }
}

/// Periodic axes of a scene text (`[domain] min, max, periodic`); none when the
/// keys are absent or malformed.
pub fn periodicity_of_scene(text: &str) -> Periodicity {
    let mut p = Periodicity::NONE;
    let Ok(v) = toml::from_str::<toml::Table>(text) else {
        return p;
    };
    let Some(d) = v.get("domain") else {
        return p;
    };
    let arr = |k: &str| -> Vec<toml::Value> {
        d.get(k)
            .and_then(|a| a.as_array())
            .cloned()
            .unwrap_or_default()
    };
    let num = |x: &toml::Value| x.as_float().or_else(|| x.as_integer().map(|i| i as f64));
    let (min, max, per) = (arr("min"), arr("max"), arr("periodic"));
    for (k, flag) in per.iter().enumerate().take(3) {
        if flag.as_bool() != Some(true) {
            continue;
        }
        if let (Some(lo), Some(hi)) = (min.get(k).and_then(num), max.get(k).and_then(num)) {
            p.axes[k] = Some((lo, hi));
        }
    }
    p
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scene_solids_and_periodic_axes_are_read() {
        let t = r#"
[domain]
min = [0.0, 0.0]
max = [1.0, 2.0]
periodic = [true, false]
[[solid]]
shape = { type = "container", min = [0.0, 0.0], max = [4.0, 3.0] }
[[solid]]
shape = { type = "circle", center = [1.0, 1.0], radius = 0.5 }
"#;
        let b = bodies_of_scene(t);
        assert_eq!(b.len(), 2);
        assert!(b[1].contains(1.2, 1.2) && !b[1].contains(1.6, 1.0));
        let p = periodicity_of_scene(t);
        assert_eq!(p.axes[0], Some((0.0, 1.0)));
        assert_eq!(p.axes[1], None);
    }
}
