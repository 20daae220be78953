//! `replay png`: one frame of a recording drawn with [`sph_render::draw`].

use crate::assemble::Assembler;
use crate::run_meta::bodies_of_scene;
use crate::ReplayError;
pub use sph_render::draw::{draw, values, Field, RenderOptions};
pub use sph_render::{viridis, Image};
use std::path::Path;

/// Render frame index `frame` (`None` = the last frame) of `input` to `output`.
pub fn render_png(
    input: &Path,
    frame: Option<u64>,
    output: &Path,
    o: &RenderOptions,
) -> Result<u64, ReplayError> {
    let mut a = Assembler::open(input)?;
    let mut last = None;
    while let Some(f) = a.next_frame()? {
        let k = f.index();
        let hit = frame == Some(k);
        last = Some(f);
        if hit {
            break;
        }
    }
    let Some(f) = last.filter(|f| frame.is_none_or(|k| f.index() == k)) else {
        return Err(ReplayError::Content {
            path: input.to_path_buf(),
            what: match frame {
                Some(k) => format!("no particle frame with index {k}"),
                None => "no particle frame".into(),
            },
        });
    };
    let vals = values(&f, o.field).ok_or_else(|| ReplayError::Content {
        path: input.to_path_buf(),
        what: format!(
            "frame {} has no {} values (FTLE⁽⁺⁾ of the last L frames is never computed; try `replay ftle` first, or an earlier frame)",
            f.index(),
            o.field.label()
        ),
    })?;
    let mut o = o.clone();
    if o.bodies.is_empty() {
        if let Some((_, text)) = &a.meta.scene {
            o.bodies = bodies_of_scene(text);
        }
    }
    draw(&f, &vals, &o).write_png(output)?;
    Ok(f.index())
}
