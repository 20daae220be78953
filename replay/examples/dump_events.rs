//! Print the event order of a recording: `topic index time exact`.
fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = std::env::args().nth(1).ok_or("usage: dump_events FILE")?;
    let mut r = sph_replay::RecordingReader::open(std::path::Path::new(&path))?;
    while let Some(ev) = r.next_event()? {
        match ev {
            sph_replay::Event::Particles(f) => {
                println!(
                    "/particles {} {} {}",
                    f.header.index, f.header.time, f.exact_header
                )
            }
            sph_replay::Event::Ftle { topic, frame } => println!(
                "{topic} {} {} {} kind {}",
                frame.header.index, frame.header.time, frame.exact_header, frame.header.kind
            ),
            _ => {}
        }
    }
    Ok(())
}
