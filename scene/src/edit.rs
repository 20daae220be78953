//! Edits of scene text that keep everything else the author wrote (the
//! accuracy study runs the shipped scenes with other output intervals).

use crate::{Scene, SceneLoadError};
use std::path::Path;

/// `text` with `[time] output_interval` set to `interval` (s), validated as a
/// scene; `path` names the scene in messages.
pub fn with_output_interval(
    text: &str,
    interval: f64,
    path: &Path,
) -> Result<String, SceneLoadError> {
    let invalid = |message: String| SceneLoadError::Invalid {
        path: path.to_owned(),
        key: "time.output_interval".into(),
        message,
    };
    let mut v: toml::Table = toml::from_str(text).map_err(|e| SceneLoadError::Parse {
        path: path.to_owned(),
        message: e.to_string(),
    })?;
    let time = v
        .get_mut("time")
        .and_then(|t| t.as_table_mut())
        .ok_or_else(|| invalid("the scene has no [time] table".into()))?;
    time.insert("output_interval".into(), toml::Value::Float(interval));
    let out = toml::to_string(&v).map_err(|e| invalid(e.to_string()))?;
    // The edited text must still be a valid scene (an interval of 0 or one
    // longer than the run is refused here, naming the key).
    Scene::parse(&out, path)?;
    Ok(out)
}

/// `text` without its `[ftle]` table (the windows in seconds), validated as
/// a scene: for a caller that gives the FTLE windows in frames on the command
/// line and changes the output interval, which the seconds might not divide.
pub fn without_ftle_windows(text: &str, path: &Path) -> Result<String, SceneLoadError> {
    let mut v: toml::Table = toml::from_str(text).map_err(|e| SceneLoadError::Parse {
        path: path.to_owned(),
        message: e.to_string(),
    })?;
    if v.remove("ftle").is_none() {
        return Ok(text.to_string());
    }
    let out = toml::to_string(&v).map_err(|e| SceneLoadError::Parse {
        path: path.to_owned(),
        message: e.to_string(),
    })?;
    Scene::parse(&out, path)?;
    Ok(out)
}

/// `text` with every relative motion-table path (`[solid.motion] type =
/// "table"`, `file`) and mesh path (`shape = { type = "mesh", file }`) made
/// absolute against the directory of `path`, the
/// scene file it was read from (made absolute against the current directory
/// when it is relative). `launch` hands its processes a copy of the scene in
/// a private directory; this keeps the copy's tables where the original's
/// are. A scene without a relative table path is returned unchanged, byte for
/// byte; one with such a path is rewritten through the TOML table (its
/// comments and layout are not kept). Text that is not TOML is returned
/// unchanged (the scene parser reports it).
pub fn with_absolute_paths(text: &str, path: &Path) -> std::io::Result<String> {
    let Ok(mut v) = toml::from_str::<toml::Table>(text) else {
        return Ok(text.to_string());
    };
    let mut dir = path.parent().unwrap_or(Path::new("")).to_path_buf();
    if dir.is_relative() {
        dir = std::env::current_dir()?.join(dir);
    }
    let mut changed = false;
    let solids = v.get_mut("solid").and_then(|s| s.as_array_mut());
    for solid in solids.into_iter().flatten() {
        // A motion table's CSV and a mesh shape's STL.
        for (table, kind) in [("motion", "table"), ("shape", "mesh")] {
            let Some(m) = solid.get_mut(table).and_then(|m| m.as_table_mut()) else {
                continue;
            };
            if m.get("type").and_then(|t| t.as_str()) != Some(kind) {
                continue;
            }
            let Some(file) = m.get("file").and_then(|f| f.as_str()) else {
                continue;
            };
            if Path::new(file).is_relative() {
                let abs = dir.join(file).display().to_string();
                m.insert("file".into(), toml::Value::String(abs));
                changed = true;
            }
        }
    }
    if !changed {
        return Ok(text.to_string());
    }
    toml::to_string(&v).map_err(std::io::Error::other)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shipped;

    /// A relative mesh path and a relative motion table become absolute
    /// against the scene's directory; an absolute one is kept. Without the
    /// mesh arm `launch`'s copy of the scene would look for the STL in its
    /// run directory.
    #[test]
    fn relative_mesh_and_table_paths_become_absolute() {
        let text = r#"
[[solid]]
shape = { type = "mesh", file = "meshes/hull.stl" }
[solid.motion]
type = "table"
file = "pose.csv"
[[solid]]
shape = { type = "mesh", file = "/abs/other.stl" }
"#;
        let out = with_absolute_paths(text, Path::new("/scenes/ship.toml")).expect("edit");
        let v: toml::Table = toml::from_str(&out).expect("toml");
        let solids = v["solid"].as_array().expect("solids");
        let file = |i: usize, t: &str| solids[i][t]["file"].as_str().map(str::to_string);
        assert_eq!(file(0, "shape").as_deref(), Some("/scenes/meshes/hull.stl"));
        assert_eq!(file(0, "motion").as_deref(), Some("/scenes/pose.csv"));
        assert_eq!(file(1, "shape").as_deref(), Some("/abs/other.stl"));
    }

    /// The interval changes and nothing else does.
    #[test]
    fn only_the_output_interval_changes() {
        let p = Path::new("default.toml");
        let before = Scene::parse(shipped::DEFAULT, p).expect("default scene");
        let text = with_output_interval(shipped::DEFAULT, 0.01, p).expect("edit");
        let after = Scene::parse(&text, p).expect("edited scene");
        assert_eq!(after.time.output_interval, 0.01);
        assert_ne!(before.time.output_interval, 0.01);
        let mut same = after.clone();
        same.time.output_interval = before.time.output_interval;
        assert_eq!(format!("{same:?}"), format!("{before:?}"));
    }

    /// A bad interval and a scene without `[time]` are errors naming the key.
    #[test]
    fn a_bad_interval_names_the_key() {
        let p = Path::new("default.toml");
        let e = with_output_interval(shipped::DEFAULT, -1.0, p).expect_err("negative");
        assert_eq!(e.key(), Some("time.output_interval"), "{e}");
        let e = with_output_interval("name = \"x\"\ndim = 2\n", 0.1, p).expect_err("no [time]");
        assert!(e.to_string().contains("time.output_interval"), "{e}");
    }

    /// The double gyre's FTLE⁺ horizon (2.5 s) is not a whole number of 1 s
    /// intervals: the edit is refused naming the window; without the
    /// `[ftle]` table the same edit is a valid scene with the default window.
    #[test]
    fn an_interval_that_breaks_the_ftle_window_is_refused_unless_it_is_dropped() {
        let p = Path::new("double_gyre_2d.toml");
        let e = with_output_interval(shipped::DOUBLE_GYRE_2D, 1.0, p).expect_err("2.5 s / 1 s");
        assert_eq!(e.key(), Some("ftle.forward_horizon"), "{e}");
        let bare = without_ftle_windows(shipped::DOUBLE_GYRE_2D, p).expect("drop [ftle]");
        let s =
            Scene::parse(&with_output_interval(&bare, 1.0, p).expect("edit"), p).expect("scene");
        assert_eq!(s.ftle, crate::FtleWindows::default());
        assert_eq!(s.time.output_interval, 1.0);
        // A scene without [ftle] comes back unchanged.
        assert_eq!(
            without_ftle_windows(shipped::DEFAULT, p).expect("default"),
            shipped::DEFAULT
        );
    }
}
