//! Report: the end-of-run summary. It says what is in the file: when the
//! recorder did not finish it (killed, crashed), launch reads the file back,
//! counts the frames a reader gets from it as it is, and prints the
//! `recorder recover` command to run.

use crate::supervise::{Ending, Supervisor};
use crate::{EXIT_INTERRUPTED, EXIT_PROCESS_FAILED, EXIT_STALLED};
use sph_wire::messages::Message;
use std::path::{Path, PathBuf};

/// What a reader gets from the output file as it is.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FileCheck {
    /// The file ends with a summary section (finished, indexed).
    pub finished: bool,
    /// Particle frames readable in file order before the first unreadable record.
    pub particles: u64,
    /// FTLE⁽⁻⁾ frames readable.
    pub ftle_backward: u64,
    /// FTLE⁽⁺⁾ frames readable.
    pub ftle_forward: u64,
    /// Why reading stopped early, if it did.
    pub problem: Option<String>,
}

/// Read `path` back (independently of what the recorder reported).
pub fn check_file(path: &Path) -> FileCheck {
    let mut c = FileCheck {
        finished: false,
        particles: 0,
        ftle_backward: 0,
        ftle_forward: 0,
        problem: None,
    };
    let buf = match std::fs::read(path) {
        Ok(b) => b,
        Err(e) => {
            c.problem = Some(format!("cannot read it: {e}"));
            return c;
        }
    };
    c.finished = matches!(mcap::Summary::read(&buf), Ok(Some(_)));
    let stream = match mcap::MessageStream::new(&buf) {
        Ok(s) => s,
        Err(e) => {
            c.problem = Some(format!("not readable as MCAP: {e}"));
            return c;
        }
    };
    for m in stream {
        match m {
            Ok(m) => match m.channel.topic.as_str() {
                "/particles" => c.particles += 1,
                "/ftle/backward" => c.ftle_backward += 1,
                "/ftle/forward" => c.ftle_forward += 1,
                _ => {}
            },
            Err(e) => {
                c.problem = Some(e.to_string());
                break;
            }
        }
    }
    c
}

/// The outcome of a run.
#[derive(Debug, Clone)]
pub struct LaunchSummary {
    /// MCAP file.
    pub output: PathBuf,
    /// Particle frames in the file (recorded, or readable when the recorder
    /// did not finish the file: see [`LaunchSummary::file_check`]).
    pub frames: u64,
    /// Frames the solver sent (its closing summary or the recorder's).
    pub frames_sent: Option<u64>,
    /// FTLE⁽⁻⁾ frames.
    pub ftle_backward: u64,
    /// FTLE⁽⁺⁾ frames.
    pub ftle_forward: u64,
    /// `(name, wall s, how it ended)` per process.
    pub processes: Vec<(String, f64, String)>,
    /// Total wall time (s).
    pub wall: f64,
    /// Exit code launch should return.
    pub exit_code: u8,
    /// One line per failure (which process, how).
    pub failures: Vec<String>,
    /// The live view's URL (with `--live`, once it printed it).
    pub live_url: Option<String>,
    /// The Foxglove WebSocket URL (with `--foxglove`, once it printed it).
    pub foxglove_url: Option<String>,
    /// Problems of optional processes (the live view), which did not stop the run.
    pub warnings: Vec<String>,
    /// The file read back, when the recorder did not end successfully.
    pub file_check: Option<FileCheck>,
    /// How the recorder ended, when it did not end successfully.
    pub recorder_end: Option<String>,
    /// Particle frames the recorder reported writing.
    pub recorded: u64,
    /// With `--record-threshold`: what the recorder's selection kept.
    pub selection: Option<String>,
}

/// Print the end-of-run summary (stdout).
pub fn print_summary(s: &LaunchSummary) {
    print!("{}", summary_text(s));
}

/// Failures in order of cause: deaths by signal and stalls first, then own
/// errors, then the peers that only reported a lost partner (exit code 3).
pub fn order_failures(failures: &mut [String]) {
    failures.sort_by_key(|f| {
        if f.contains("killed by") || f.contains("stalled the run") {
            0
        } else if f.ends_with("exit code 3") {
            2
        } else {
            1
        }
    });
}

/// The exit code of an ending.
pub fn exit_code(ending: Ending, failures: &[String]) -> u8 {
    match ending {
        Ending::Interrupted => EXIT_INTERRUPTED,
        Ending::Stalled => EXIT_STALLED,
        _ if failures.is_empty() => 0,
        _ => EXIT_PROCESS_FAILED,
    }
}

/// Print the failures and the last lines of the failed processes, echo the
/// closing lines, and build the summary.
pub fn report(sup: &mut Supervisor<'_>, output: &Path, wall: f64) -> LaunchSummary {
    order_failures(&mut sup.failures);
    let exit_code = exit_code(sup.ending, &sup.failures);
    if !sup.failures.is_empty() {
        for f in &sup.failures {
            eprintln!("launch: {f}");
        }
        for p in sup.procs.iter() {
            if let Some((_, st)) = &p.ended {
                if !st.success() {
                    eprintln!("launch: --- last lines of {} ---", p.name);
                    for l in p.tail(8) {
                        eprintln!("  {l}");
                    }
                }
            }
        }
    }
    // The closing lines, as the processes wrote them (human text).
    for (name, needle) in [
        ("solver", "particle-steps/s"),
        ("solver", "fluid particles:"),
        ("solver", "fluid volume Σ m/ρ:"),
        ("solver", "the particles' volumes m/ρ changed"),
        ("ftle-daemon", "peak"),
        ("recorder", "particle frames"),
        ("tunnel", "tunnel done"),
        ("tunnel", "the viewers' relay"),
        ("solver", "did not acknowledge the end"),
        ("ftle-daemon", "did not acknowledge the end"),
    ] {
        if let Some(p) = sup.procs.iter().find(|p| p.name == name) {
            for l in p.grep(needle) {
                eprintln!(
                    "launch: {name}: {}",
                    l.trim_start_matches(&format!("{name}: "))
                );
            }
        }
    }
    // The same summaries as typed message lines, for tools that drive launch
    // (the accuracy study reads the solver's steps and wall time from it).
    let t = &sup.tally;
    for m in [
        t.solver.clone().map(Message::SolverDone),
        t.daemon.clone().map(Message::DaemonDone),
        t.recorder.clone().map(Message::RecorderDone),
    ]
    .into_iter()
    .flatten()
    {
        eprintln!("launch: {}", m.line());
    }
    let processes = sup
        .procs
        .iter()
        .chain(sup.optional.iter())
        .map(|p| {
            let how = p
                .ended
                .as_ref()
                .map(|(_, st)| crate::procs::describe(st))
                .unwrap_or_default();
            (p.name.to_string(), p.wall().as_secs_f64(), how)
        })
        .collect();
    let recorder_end = sup
        .procs
        .iter()
        .find(|p| p.name == "recorder")
        .and_then(|p| p.ended.as_ref())
        .filter(|(_, st)| !st.success() && st.code() != Some(3) && st.code() != Some(130))
        .map(|(_, st)| crate::procs::describe(st));
    let file_check = recorder_end.as_ref().map(|_| check_file(output));
    let t = &sup.tally;
    let frames_sent = t
        .solver
        .as_ref()
        .map(|s| s.frames)
        .or(t.recorder.as_ref().and_then(|r| r.frames_sent));
    let (frames, fb, ff) = match &file_check {
        Some(c) => (c.particles, c.ftle_backward, c.ftle_forward),
        None => (t.frames, t.ftle_backward, t.ftle_forward),
    };
    LaunchSummary {
        output: output.to_path_buf(),
        frames,
        frames_sent,
        ftle_backward: fb,
        ftle_forward: ff,
        processes,
        wall,
        exit_code,
        failures: sup.failures.clone(),
        live_url: sup.live_url.clone(),
        foxglove_url: sup.foxglove_url.clone(),
        warnings: sup.warnings.clone(),
        file_check,
        recorder_end,
        recorded: t.frames,
        selection: t.recorder.as_ref().and_then(|r| r.selection.clone()),
    }
}

/// The end-of-run summary text (stdout).
pub fn summary_text(s: &LaunchSummary) -> String {
    let recorded = s.recorded;
    let mut o = String::new();
    let size = std::fs::metadata(&s.output).map(|m| m.len()).unwrap_or(0);
    let file = s.output.display();
    match (&s.file_check, &s.recorder_end) {
        (Some(c), Some(how)) if !c.finished => {
            o += &format!(
                "file      {file} ({:.1} MB) NOT FINISHED: the recorder {how}\n",
                size as f64 / 1e6
            );
            o += &format!(
                "frames    {} readable as it is (the recorder had written {recorded}{})\n",
                c.particles,
                s.frames_sent
                    .map(|n| format!(", the solver sent {n}"))
                    .unwrap_or_default()
            );
            if let Some(p) = &c.problem {
                o += &format!("damage    {p}\n");
            }
            o += &format!("recover   recorder recover {file}\n");
        }
        _ => {
            o += &format!("file      {file} ({:.1} MB)\n", size as f64 / 1e6);
            o += &format!("frames    {}\n", s.frames);
        }
    }
    o += &format!(
        "ftle      {} backward, {} forward\n",
        s.ftle_backward, s.ftle_forward
    );
    if let Some(l) = &s.selection {
        o += &format!("selected  {l}\n");
    }
    for (name, wall, how) in &s.processes {
        o += &format!("process   {name:<15} {wall:>8.2} s  {how}\n");
    }
    o += &format!("wall      {:.2} s\n", s.wall);
    if let Some(u) = &s.live_url {
        o += &format!("live      {u} (stopped with the run)\n");
    }
    if let Some(u) = &s.foxglove_url {
        o += &format!("foxglove  {u} (stopped with the run)\n");
    }
    for w in &s.warnings {
        o += &format!("warning   {w}\n");
    }
    if !s.failures.is_empty() {
        o += &format!("failed    {}\n", s.failures.join("; "));
    }
    o
}

#[cfg(test)]
mod tests {
    use super::*;

    fn summary() -> LaunchSummary {
        LaunchSummary {
            output: PathBuf::from("/nonexistent/run.mcap"),
            frames: 20,
            frames_sent: Some(25),
            ftle_backward: 20,
            ftle_forward: 15,
            processes: vec![("solver".into(), 1.5, "exit code 0".into())],
            wall: 2.0,
            exit_code: 0,
            failures: Vec::new(),
            live_url: None,
            foxglove_url: None,
            warnings: Vec::new(),
            file_check: None,
            recorder_end: None,
            selection: None,
            recorded: 20,
        }
    }

    #[test]
    fn a_finished_run_reports_its_counts() {
        let t = summary_text(&summary());
        assert!(t.contains("frames    20\n"), "{t}");
        assert!(t.contains("ftle      20 backward, 15 forward"), "{t}");
        assert!(!t.contains("recover"), "{t}");
    }

    #[test]
    fn an_unfinished_file_is_reported_with_the_recover_command() {
        let s = LaunchSummary {
            frames: 0,
            file_check: Some(FileCheck {
                finished: false,
                particles: 0,
                ftle_backward: 0,
                ftle_forward: 0,
                problem: Some("unexpected end of chunk".into()),
            }),
            recorder_end: Some("killed by SIGKILL".into()),
            ..summary()
        };
        let t = summary_text(&s);
        assert!(
            t.contains("NOT FINISHED: the recorder killed by SIGKILL"),
            "{t}"
        );
        assert!(
            t.contains(
                "frames    0 readable as it is (the recorder had written 20, the solver sent 25)"
            ),
            "{t}"
        );
        assert!(
            t.contains("recover   recorder recover /nonexistent/run.mcap"),
            "{t}"
        );
        assert!(!t.contains("frames    20"), "{t}");
    }

    #[test]
    fn a_file_that_is_not_mcap_reads_as_nothing() {
        let p = std::env::temp_dir().join(format!("launch-check-{}.mcap", std::process::id()));
        std::fs::write(&p, b"not an mcap file").unwrap();
        let c = check_file(&p);
        assert!(
            !c.finished && c.particles == 0 && c.problem.is_some(),
            "{c:?}"
        );
        let _ = std::fs::remove_file(&p);
    }

    #[test]
    fn exit_codes_and_failure_order() {
        let mut f = vec![
            "recorder (pid 2) exit code 3".to_string(),
            "ftle-daemon (pid 3) exit code 1".to_string(),
            "solver (pid 1) killed by SIGKILL".to_string(),
        ];
        order_failures(&mut f);
        assert!(
            f[0].starts_with("solver") && f[2].starts_with("recorder"),
            "{f:?}"
        );
        assert_eq!(exit_code(Ending::Done, &[]), 0);
        assert_eq!(exit_code(Ending::Failed, &f), EXIT_PROCESS_FAILED);
        assert_eq!(exit_code(Ending::Interrupted, &f), EXIT_INTERRUPTED);
        assert_eq!(exit_code(Ending::Stalled, &f), EXIT_STALLED);
    }
}
