//! The scenes shipped with sph-lcs (`scene/scenes/*.toml`), embedded at build
//! time so that the solver's benchmarks and study, `launch` and the tests name
//! them through this crate instead of `include_str!`-ing another crate's folder.

/// `default.toml`: the scene `launch` runs when none is given (2D dam break at L/40).
pub const DEFAULT: &str = include_str!("../scenes/default.toml");
/// `buchner_wall_pressure_2d.toml` (the SPHinXsys dam break with Buchner's
/// wall-pressure sensor as a probe).
pub const BUCHNER_WALL_PRESSURE_2D: &str = include_str!("../scenes/buchner_wall_pressure_2d.toml");
/// `dam_break_2d.toml`.
pub const DAM_BREAK_2D: &str = include_str!("../scenes/dam_break_2d.toml");
/// `dam_break_3d.toml`.
pub const DAM_BREAK_3D: &str = include_str!("../scenes/dam_break_3d.toml");
/// `double_gyre_2d.toml` (kinematic).
pub const DOUBLE_GYRE_2D: &str = include_str!("../scenes/double_gyre_2d.toml");
/// `ellipse_free_surface_2d.toml` (paper §V.C, Fig. 10: inflow/outflow, splitting).
pub const ELLIPSE_FREE_SURFACE_2D: &str = include_str!("../scenes/ellipse_free_surface_2d.toml");
/// `floating_box_3d.toml` (3D free body, Archimedes).
pub const FLOATING_BOX_3D: &str = include_str!("../scenes/floating_box_3d.toml");
/// `hydrostatic_2d.toml`.
pub const HYDROSTATIC_2D: &str = include_str!("../scenes/hydrostatic_2d.toml");
/// `open_uniform_stream_2d.toml` (inflow/outflow buffers).
pub const OPEN_UNIFORM_STREAM_2D: &str = include_str!("../scenes/open_uniform_stream_2d.toml");
/// `open_cylinder_2d.toml` (paper Fig. 1: cylinder at Re = 100 with inflow/outflow).
pub const OPEN_CYLINDER_2D: &str = include_str!("../scenes/open_cylinder_2d.toml");
/// `open_cylinder_re20_2d.toml` (the Galilean counterpart of `towed_cylinder_2d.toml`:
/// a fixed cylinder at Re = 20 in a stream with inflow/outflow).
pub const OPEN_CYLINDER_RE20_2D: &str = include_str!("../scenes/open_cylinder_re20_2d.toml");
/// `open_poiseuille_2d.toml` (Poiseuille flow through inflow/outflow buffers).
pub const OPEN_POISEUILLE_2D: &str = include_str!("../scenes/open_poiseuille_2d.toml");
/// `poiseuille_2d.toml`.
pub const POISEUILLE_2D: &str = include_str!("../scenes/poiseuille_2d.toml");
/// `ship_3d.toml` (the simplified fast ship, Fr = 0.41, coarse).
pub const SHIP_3D: &str = include_str!("../scenes/ship_3d.toml");
/// `ship_low_froude_3d.toml` (the same hull towed at Fr = 0.05, wave gauges
/// beside it).
pub const SHIP_LOW_FROUDE_3D: &str = include_str!("../scenes/ship_low_froude_3d.toml");
/// `split_tank_2d.toml` (particle splitting).
pub const SPLIT_TANK_2D: &str = include_str!("../scenes/split_tank_2d.toml");
/// `sinking_box_2d.toml` (free body, the paper's §V.B).
pub const SINKING_BOX_2D: &str = include_str!("../scenes/sinking_box_2d.toml");
/// `sphinxsys_dam_break_2d.toml`.
pub const SPHINXSYS_DAM_BREAK_2D: &str = include_str!("../scenes/sphinxsys_dam_break_2d.toml");
/// `towed_cylinder_2d.toml` (moving body, Re = 20).
pub const TOWED_CYLINDER_2D: &str = include_str!("../scenes/towed_cylinder_2d.toml");
/// `towed_cylinder_re100_2d.toml` (moving body, Re = 100, the paper's Fig. 1).
pub const TOWED_CYLINDER_RE100_2D: &str = include_str!("../scenes/towed_cylinder_re100_2d.toml");
/// `towed_ellipse_2d.toml` (moving body, the paper's §V.A).
pub const TOWED_ELLIPSE_2D: &str = include_str!("../scenes/towed_ellipse_2d.toml");
/// `taylor_green_2d.toml`.
pub const TAYLOR_GREEN_2D: &str = include_str!("../scenes/taylor_green_2d.toml");

/// Every shipped scene as `(file name, text)`.
pub const ALL: &[(&str, &str)] = &[
    ("buchner_wall_pressure_2d.toml", BUCHNER_WALL_PRESSURE_2D),
    ("default.toml", DEFAULT),
    ("dam_break_2d.toml", DAM_BREAK_2D),
    ("dam_break_3d.toml", DAM_BREAK_3D),
    ("double_gyre_2d.toml", DOUBLE_GYRE_2D),
    ("ellipse_free_surface_2d.toml", ELLIPSE_FREE_SURFACE_2D),
    ("floating_box_3d.toml", FLOATING_BOX_3D),
    ("hydrostatic_2d.toml", HYDROSTATIC_2D),
    ("open_cylinder_2d.toml", OPEN_CYLINDER_2D),
    ("open_cylinder_re20_2d.toml", OPEN_CYLINDER_RE20_2D),
    ("open_poiseuille_2d.toml", OPEN_POISEUILLE_2D),
    ("open_uniform_stream_2d.toml", OPEN_UNIFORM_STREAM_2D),
    ("poiseuille_2d.toml", POISEUILLE_2D),
    ("ship_3d.toml", SHIP_3D),
    ("ship_low_froude_3d.toml", SHIP_LOW_FROUDE_3D),
    ("split_tank_2d.toml", SPLIT_TANK_2D),
    ("sinking_box_2d.toml", SINKING_BOX_2D),
    ("sphinxsys_dam_break_2d.toml", SPHINXSYS_DAM_BREAK_2D),
    ("taylor_green_2d.toml", TAYLOR_GREEN_2D),
    ("towed_cylinder_2d.toml", TOWED_CYLINDER_2D),
    ("towed_cylinder_re100_2d.toml", TOWED_CYLINDER_RE100_2D),
    ("towed_ellipse_2d.toml", TOWED_ELLIPSE_2D),
];

/// The text of a shipped scene by file name, with or without `.toml`
/// (`by_name("dam_break_2d")`).
pub fn by_name(name: &str) -> Option<&'static str> {
    let stem = name.strip_suffix(".toml").unwrap_or(name);
    ALL.iter()
        .find(|(f, _)| f.strip_suffix(".toml") == Some(stem))
        .map(|(_, t)| *t)
}

/// The folder of the shipped scene files in the source tree (for tests and
/// tools that need a path, e.g. to hand a scene to a process).
pub fn dir() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes")
}

/// The path of a shipped scene file in the source tree.
pub fn path(file_name: &str) -> std::path::PathBuf {
    dir().join(file_name)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_file_in_the_folder_is_embedded() {
        let mut on_disk: Vec<String> = std::fs::read_dir(dir())
            .expect("scenes folder")
            .filter_map(|e| e.ok()?.file_name().into_string().ok())
            .filter(|n| n.ends_with(".toml"))
            .collect();
        on_disk.sort();
        let mut embedded: Vec<String> = ALL.iter().map(|(n, _)| n.to_string()).collect();
        embedded.sort();
        assert_eq!(on_disk, embedded);
        for (n, t) in ALL {
            assert_eq!(std::fs::read_to_string(path(n)).expect("read"), *t, "{n}");
        }
    }

    #[test]
    fn by_name_finds_with_and_without_extension() {
        assert_eq!(by_name("dam_break_3d"), Some(DAM_BREAK_3D));
        assert_eq!(by_name("default.toml"), Some(DEFAULT));
        assert_eq!(by_name("nope"), None);
    }
}
