//! `replay png`: one frame of a recording drawn with [`sph_render::draw`].

use crate::assemble::{Assembler, FullFrame};
use crate::ReplayError;
pub use sph_render::draw::{draw, has, values, Field, RenderOptions};
pub use sph_render::{viridis, Image};
use std::path::Path;

/// Why frame `k` (or, with `None`, every frame) has no values of `field`,
/// and what gets them.
fn missing(field: Field, k: Option<u64>) -> String {
    let which = match k {
        Some(k) => format!("frame {k} has no"),
        None => "no particle frame has".into(),
    };
    match field {
        Field::FtleBackward => format!(
            "{which} FTLE⁽⁻⁾ values (the run recorded none for it: FTLE off, or the daemon's messages are missing); `replay ftle FILE -o OUT` computes them"
        ),
        Field::FtleForward => format!(
            "{which} FTLE⁽⁺⁾ values (FTLE⁽⁺⁾ of a frame needs the next L frames, so the last L frames never get it; pick an earlier frame, or `replay ftle FILE -o OUT --forward-lag N` with a shorter lag)"
        ),
        Field::Speed | Field::Pressure | Field::Vorticity | Field::Q => {
            format!("{which} {} values", field.label())
        }
    }
}

/// Frame index `frame` of `input` with its values of `field` (`None` = the
/// last frame that has them), and the recording's scene text.
pub fn find_frame(
    input: &Path,
    frame: Option<u64>,
    field: Field,
) -> Result<(FullFrame, Vec<f64>, Option<String>), ReplayError> {
    let mut a = Assembler::open(input)?;
    let content = |what: String| ReplayError::Content {
        path: input.to_path_buf(),
        what,
    };
    // The requested frame, or the last with the field; its values are
    // computed once (vorticity and Q are a neighbour pass each).
    let mut found = None;
    let mut any = false;
    while let Some(f) = a.next_frame()? {
        any = true;
        match frame {
            Some(k) if f.index() == k => {
                if !has(&f, field) {
                    return Err(content(missing(field, Some(k))));
                }
                found = Some(f);
                break;
            }
            Some(_) => {}
            None => {
                if has(&f, field) {
                    found = Some(f);
                }
            }
        }
    }
    let Some(f) = found else {
        return Err(content(match frame {
            Some(k) => format!("no particle frame with index {k}"),
            None if !any => "no particle frame".into(),
            None => missing(field, None),
        }));
    };
    if matches!(field, Field::Vorticity | Field::Q) {
        a.meta.require_complete(
            input,
            "vorticity and Q (a velocity gradient over the neighbours)",
        )?;
    }
    let vals = values(&f, field).ok_or_else(|| content(missing(field, Some(f.index()))))?;
    let scene = a.meta.scene.as_ref().map(|(_, t)| t.clone());
    Ok((f, vals, scene))
}

/// Render frame index `frame` of `input` to `output`; `None` = the last frame
/// that has values of the requested field (FTLE⁽⁺⁾ of the last L frames is
/// never computed). Returns the frame index drawn.
pub fn render_png(
    input: &Path,
    frame: Option<u64>,
    output: &Path,
    o: &RenderOptions,
) -> Result<u64, ReplayError> {
    let (f, vals, scene) = find_frame(input, frame, o.field)?;
    draw_frame(input, &f, &vals, scene.as_deref(), o, output)?;
    Ok(f.index())
}

/// Draw `f` to `output`, with the bodies where the recording says they are
/// at this frame (`/bodies`; at their scene pose when nothing was recorded).
pub fn draw_frame(
    input: &Path,
    f: &FullFrame,
    vals: &[f64],
    scene: Option<&str>,
    o: &RenderOptions,
    output: &Path,
) -> Result<(), ReplayError> {
    let mut o = o.clone();
    if o.bodies.is_empty() {
        if let Some(text) = scene {
            let states = crate::bodies::bodies_at(input, f.particles.header.time)?;
            o.bodies = sph_scene::bodies_of_scene_at(text, |k| {
                states
                    .iter()
                    .find(|s| s.id as usize == k)
                    .map(|s| crate::bodies::drawn_pose(&s.pose))
            });
        }
    }
    draw(f, vals, &o).write_png(output)?;
    Ok(())
}
