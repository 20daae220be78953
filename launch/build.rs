//! Embed `scenes/default.toml` (or, until it exists, the Taylor–Green scene) as
//! the scene `launch` runs with no argument.
use std::path::Path;

fn main() {
    let dir = Path::new("scenes");
    let pick = ["default.toml", "taylor_green_2d.toml", "dam_break_2d.toml"]
        .iter()
        .map(|n| dir.join(n))
        .find(|p| p.exists());
    let out = Path::new(&std::env::var("OUT_DIR").expect("cargo sets OUT_DIR"))
        .join("default_scene.toml");
    let text = match &pick {
        Some(p) => std::fs::read_to_string(p).expect("scene file readable"),
        None => String::new(),
    };
    std::fs::write(&out, text).expect("OUT_DIR writable");
    println!("cargo:rerun-if-changed=scenes");
    for n in ["default.toml", "taylor_green_2d.toml", "dam_break_2d.toml"] {
        println!("cargo:rerun-if-changed=scenes/{n}");
    }
}
