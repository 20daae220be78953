//! Write the shipped simplified hull ([`sph_scene::hull::Hull::SHIPPED`], in
//! its own frame) as a binary STL file:
//! `cargo run -p sph-scene --example write_hull_stl -- scene/scenes/meshes/simple_hull.stl`.
fn main() -> std::process::ExitCode {
    let Some(path) = std::env::args_os().nth(1) else {
        eprintln!("usage: write_hull_stl OUT.stl");
        return std::process::ExitCode::FAILURE;
    };
    match sph_scene::hull::Hull::SHIPPED.write_stl(std::path::Path::new(&path)) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}: {e}", std::path::Path::new(&path).display());
            std::process::ExitCode::FAILURE
        }
    }
}
