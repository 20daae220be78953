//! What a recording says about its run: the live FTLE parameters (metadata
//! `run`) and the scene's periodic axes (the attached scene file, read by
//! `sph-scene`).

use sph_core::Periodicity;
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

    /// The output interval of the attached scene (s), if it parses.
    pub fn output_interval(&self) -> Option<f64> {
        let (name, text) = self.scene.as_ref()?;
        sph_scene::Scene::parse(text, std::path::Path::new(name))
            .ok()
            .map(|s| s.time.output_interval)
    }

    /// The live backward window: `None` = solver reference positions.
    pub fn backward_window(&self) -> Option<usize> {
        self.run("backward_window_frames")
            .and_then(|v| v.parse().ok())
    }

    /// The live FTLE⁽⁻⁾ method (`ftle_backward_method`; direct if absent, as
    /// in recordings made before composition existed).
    pub fn backward_method(&self) -> ftle_daemon::composed::BackwardMethod {
        self.run("ftle_backward_method")
            .and_then(ftle_daemon::composed::BackwardMethod::from_name)
            .unwrap_or_default()
    }

    /// A key of metadata `run`.
    pub fn run(&self, key: &str) -> Option<&str> {
        self.metadata.get("run")?.get(key).map(String::as_str)
    }

    /// The particle selection of a recording made with a λT threshold
    /// (`recorder record --ftle-threshold`, `launch --record-threshold`);
    /// `None` for a recording of every particle.
    pub fn selection(&self) -> Option<&str> {
        self.run(recorder::SELECTION_KEY)
    }

    /// Refuse `what` on a recording that keeps only a selection of each
    /// frame's particles: `what` needs every neighbour, and on a selection
    /// it would give wrong numbers rather than none.
    pub fn require_complete(
        &self,
        path: &std::path::Path,
        what: &str,
    ) -> Result<(), crate::ReplayError> {
        match self.selection() {
            None => Ok(()),
            Some(sel) => Err(crate::ReplayError::Content {
                path: path.to_path_buf(),
                what: format!(
                    "{what} needs every particle of a frame, but this recording keeps only a selection ({sel}; recorded with an FTLE threshold)"
                ),
            }),
        }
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

/// The drawn solids and the periodic axes of the attached scene are read by
/// the typed scene of `sph-scene`; re-exported here for existing callers.
pub use sph_scene::{bodies_of_scene, periodicity_of_scene, Body};
