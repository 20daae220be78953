//! Supervise: start the planned processes, follow their messages (recorded
//! frames, stalls, closing summaries), draw the progress bar, write the
//! status file, and stop the run when a process fails, a lossless subscriber
//! stalls past the limit, or SIGINT/SIGTERM arrives.
//!
//! The decisions are in plain types ([`Tally`], [`StallWatch`]) that the unit
//! tests drive without processes.

use crate::plan::{Plan, ProcSpec};
use crate::procs::{describe, Proc};
use crate::status::{process_status, StatusFile, StepRate};
use crate::LaunchError;
use sph_wire::messages::{DaemonDone, Message, RecorderDone, RunStatus, SolverDone, Stall};
use sph_wire::progress::{ProgressBar, ProgressState};
use std::collections::BTreeMap;
use std::sync::mpsc::{self, Receiver};
use std::time::{Duration, Instant};

/// How long stopped processes get before SIGKILL.
pub const GRACE: Duration = Duration::from_secs(5);
/// A stall report older than this no longer counts as a current stall (the
/// publisher reports about once a second while it waits).
const STALL_FRESH: Duration = Duration::from_millis(2500);
/// How often launch repeats a stall warning while it lasts.
const STALL_REPEAT: Duration = Duration::from_secs(5);

/// Counts from the processes' messages.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Tally {
    /// Particle frames the recorder wrote.
    pub frames: u64,
    /// FTLE⁽⁻⁾ frames the recorder wrote.
    pub ftle_backward: u64,
    /// FTLE⁽⁺⁾ frames the recorder wrote.
    pub ftle_forward: u64,
    /// Simulation time of the last recorded particle frame (s).
    pub sim_time: f64,
    /// Step of the last recorded particle frame.
    pub step: u64,
    /// The solver's closing summary.
    pub solver: Option<SolverDone>,
    /// The recorder's closing summary.
    pub recorder: Option<RecorderDone>,
    /// The daemon's closing summary.
    pub daemon: Option<DaemonDone>,
}

impl Tally {
    /// Take one message; returns true when it was a new particle frame.
    pub fn apply(&mut self, m: &Message) -> bool {
        match m {
            Message::Recorded(r) => match r.topic.as_str() {
                "/particles" => {
                    self.frames += 1;
                    self.sim_time = r.time;
                    self.step = r.step;
                    return true;
                }
                "/ftle/backward" => self.ftle_backward += 1,
                "/ftle/forward" => self.ftle_forward += 1,
                _ => {}
            },
            Message::SolverDone(s) => self.solver = Some(s.clone()),
            Message::RecorderDone(s) => self.recorder = Some(s.clone()),
            Message::DaemonDone(s) => self.daemon = Some(s.clone()),
            _ => {}
        }
        false
    }
}

/// The latest stall report per held-back subscriber.
#[derive(Debug, Default)]
pub struct StallWatch {
    seen: BTreeMap<String, (Stall, Instant, Option<Instant>)>,
}

impl StallWatch {
    /// Take a report received at `now`; returns true when the user should be
    /// told (the first report of a stall, then every few seconds).
    pub fn report(&mut self, s: Stall, now: Instant) -> bool {
        let key = format!("{} <- {}", s.subscriber, s.publisher);
        let told = self.seen.get(&key).and_then(|e| {
            // A report after a gap is a new stall.
            (now - e.1 < STALL_FRESH).then_some(e.2).flatten()
        });
        let tell = told.is_none_or(|t| now - t >= STALL_REPEAT);
        let told = if tell { Some(now) } else { told };
        self.seen.insert(key, (s, now, told));
        tell
    }

    /// The longest current stall (reported within the last seconds).
    pub fn current(&self, now: Instant) -> Option<&Stall> {
        self.seen
            .values()
            .filter(|(_, t, _)| now - *t < STALL_FRESH)
            .map(|(s, _, _)| s)
            .max_by(|a, b| a.waited_s.total_cmp(&b.waited_s))
    }

    /// The subscriber at the root of the current stalls: one that is not
    /// itself held back as a publisher (a recorder stopped holds back the
    /// daemon, which in turn holds back the solver: the recorder is the
    /// cause). The longest such stall; any current one when there is a cycle.
    pub fn culprit(&self, now: Instant) -> Option<&Stall> {
        let current: Vec<&Stall> = self
            .seen
            .values()
            .filter(|(_, t, _)| now - *t < STALL_FRESH)
            .map(|(s, _, _)| s)
            .collect();
        let held = |name: &str| current.iter().any(|s| s.publisher == name);
        let by_wait = |a: &&&Stall, b: &&&Stall| a.waited_s.total_cmp(&b.waited_s);
        current
            .iter()
            .filter(|s| !held(&s.subscriber))
            .max_by(by_wait)
            .or_else(|| current.iter().max_by(by_wait))
            .copied()
    }

    /// The stall to stop the run for: when the longest current wait has
    /// lasted `limit` seconds or more (`limit` 0: never), the [`culprit`](Self::culprit).
    pub fn over_limit(&self, now: Instant, limit: f64) -> Option<&Stall> {
        let longest = self.current(now)?;
        (limit > 0.0 && longest.waited_s >= limit)
            .then(|| self.culprit(now))
            .flatten()
    }
}

/// How the supervision ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ending {
    /// Every essential process ended on its own, successfully.
    Done,
    /// A process failed.
    Failed,
    /// SIGINT/SIGTERM to launch.
    Interrupted,
    /// A lossless subscriber held the run back past the stall limit.
    Stalled,
}

/// The supervised run.
pub struct Supervisor<'p> {
    plan: &'p Plan,
    /// The run's essential processes (recorder, daemon, solver).
    pub procs: Vec<Proc>,
    /// Optional processes (live view, Foxglove bridge).
    pub optional: Vec<Proc>,
    rx: Receiver<(&'static str, Message)>,
    /// Counts so far.
    pub tally: Tally,
    rate: StepRate,
    stalls: StallWatch,
    /// One line per failure.
    pub failures: Vec<String>,
    /// Problems of optional processes.
    pub warnings: Vec<String>,
    /// The live view's URL.
    pub live_url: Option<String>,
    /// The Foxglove URL.
    pub foxglove_url: Option<String>,
    /// How the run ended (set by [`Supervisor::run`]).
    pub ending: Ending,
    stopping: Option<Instant>,
    /// SIGKILL has been sent after [`GRACE`] (said once).
    killed: bool,
    bar: ProgressBar,
    /// The tunnel's listening address and its connection were told.
    tunnel_said: (bool, bool),
    /// The solver progress line last echoed (`--serve`).
    solver_progress: Option<String>,
    status: Option<StatusFile>,
    start: Instant,
}

fn spawn_one(
    s: &ProcSpec,
    tx: &mpsc::Sender<(&'static str, Message)>,
) -> Result<Proc, LaunchError> {
    Proc::spawn(s.name, &s.exe, &s.args, s.stdout, tx.clone())
        .map_err(crate::io(format!("starting {}", s.name)))
}

impl<'p> Supervisor<'p> {
    /// Start every process of `plan` in order.
    pub fn spawn(plan: &'p Plan) -> Result<Self, LaunchError> {
        let (tx, rx) = mpsc::channel();
        let mut sup = Supervisor {
            plan,
            procs: Vec::new(),
            optional: Vec::new(),
            rx,
            tally: Tally::default(),
            rate: StepRate::default(),
            stalls: StallWatch::default(),
            failures: Vec::new(),
            warnings: Vec::new(),
            live_url: None,
            foxglove_url: None,
            ending: Ending::Done,
            stopping: None,
            killed: false,
            bar: ProgressBar::for_stderr(),
            tunnel_said: (false, false),
            solver_progress: None,
            status: plan.status_file.clone().map(StatusFile::new),
            start: Instant::now(),
        };
        for s in &plan.procs {
            match spawn_one(s, &tx) {
                Ok(mut p) if s.essential => {
                    p.companion = s.companion;
                    sup.procs.push(p);
                }
                Ok(p) => sup.optional.push(p),
                Err(e) => {
                    sup.kill_all();
                    return Err(e);
                }
            }
        }
        Ok(sup)
    }

    fn kill_all(&mut self) {
        for p in self.procs.iter_mut().chain(self.optional.iter_mut()) {
            p.signal(libc::SIGKILL);
            while p.running() {
                p.poll();
                std::thread::sleep(Duration::from_millis(5));
            }
        }
    }

    fn say(&self, line: &str) {
        self.bar.interrupt();
        eprintln!("launch: {line}");
    }

    fn pid_of(&self, name: &str) -> String {
        self.procs
            .iter()
            .find(|p| p.name == name)
            .map(|p| format!(" (pid {})", p.pid()))
            .unwrap_or_default()
    }

    fn take_messages(&mut self) {
        while let Ok((_from, m)) = self.rx.try_recv() {
            if let Message::Stall(s) = &m {
                let now = Instant::now();
                if self.stalls.report(s.clone(), now) {
                    self.say(&format!(
                        "{} is held back by {}{}: it has taken no sample of {} for {:.1} s{}",
                        s.publisher,
                        s.subscriber,
                        self.pid_of(&s.subscriber),
                        s.stream,
                        s.waited_s,
                        if self.plan.stall_limit > 0.0 {
                            format!(
                                " (the run stops at --stall-limit {} s)",
                                self.plan.stall_limit
                            )
                        } else {
                            String::new()
                        }
                    ));
                }
            }
            if self.tally.apply(&m) {
                self.rate.push(self.tally.step);
            }
        }
    }

    /// Stop every essential process (SIGTERM; SIGKILL after [`GRACE`]).
    /// A stopped (SIGSTOP) process is continued so it can act on SIGTERM.
    fn stop_all(&mut self) {
        for p in self.procs.iter_mut().chain(self.optional.iter_mut()) {
            p.signal(libc::SIGTERM);
            p.signal(libc::SIGCONT);
        }
        self.stopping.get_or_insert_with(Instant::now);
    }

    fn check_stall(&mut self) {
        if self.stopping.is_some() {
            return;
        }
        let Some(s) = self
            .stalls
            .over_limit(Instant::now(), self.plan.stall_limit)
            .cloned()
        else {
            return;
        };
        let f = format!(
            "{}{} stalled the run: {} waited {:.0} s for it to take a sample of {} (--stall-limit {} s); stopping, every frame received is kept",
            s.subscriber,
            self.pid_of(&s.subscriber),
            s.publisher,
            s.waited_s,
            s.stream,
            self.plan.stall_limit
        );
        self.say(&f);
        self.failures.push(f);
        self.ending = Ending::Stalled;
        self.stop_all();
    }

    fn watch_optional(&mut self) {
        let interrupted = self.ending == Ending::Interrupted;
        let mut said = Vec::new();
        for lp in self.optional.iter_mut() {
            let (needle, scheme, what, url) = if lp.name == "live-view" {
                ("live-view: http", "http", "live view", &mut self.live_url)
            } else {
                (
                    "foxglove-bridge: ws",
                    "ws",
                    "Foxglove WebSocket",
                    &mut self.foxglove_url,
                )
            };
            if url.is_none() {
                if let Some(u) = lp
                    .grep(needle)
                    .first()
                    .and_then(|l| l.split_whitespace().find(|w| w.starts_with(scheme)))
                {
                    *url = Some(u.to_string());
                    said.push(format!("{what} at {u}"));
                }
            }
            if let Some(st) = lp.poll() {
                let by_signal = (interrupted && st.code() == Some(130)) || lp.stop_sent;
                if !by_signal {
                    let w = format!(
                        "{} (pid {}) {}; the run goes on without it",
                        lp.name,
                        lp.pid(),
                        describe(&st)
                    );
                    let mut text = w.clone();
                    for l in lp.tail(6) {
                        text.push_str(&format!("\n  {l}"));
                    }
                    said.push(text);
                    self.warnings.push(w);
                }
            }
        }
        for s in said {
            self.say(&s);
        }
    }

    /// With `--serve` no recorder tells launch what was sent: echo the
    /// solver's own progress line (one every 5 s) instead of the bar.
    fn relay_solver_progress(&mut self) {
        let Some(p) = self.procs.iter().find(|p| p.name == "solver") else {
            return;
        };
        let Some(last) = p.grep("| step ").pop() else {
            return;
        };
        if self.solver_progress.as_deref() != Some(last.as_str()) {
            eprintln!("launch: solver: {}", last.trim());
            self.solver_progress = Some(last);
        }
    }

    /// Say where the tunnel listens (the port `--serve 0` picked) and when
    /// the other host has connected, once each.
    fn watch_tunnel(&mut self) {
        let mut said = Vec::new();
        for p in self.procs.iter().filter(|p| p.name == "tunnel") {
            for (needle, flag) in [
                ("tunnel listening", &mut self.tunnel_said.0),
                ("tunnel connected", &mut self.tunnel_said.1),
            ] {
                if *flag {
                    continue;
                }
                if let Some(l) = p.grep(needle).first() {
                    *flag = true;
                    said.push(match l.strip_prefix("tunnel listening ") {
                        Some(addr) => format!(
                            "tunnel listening on {addr}; on the other host run `launch {} --attach THIS_HOST:{}`",
                            self.plan.scene_label,
                            addr.rsplit(':').next().unwrap_or(addr)
                        ),
                        None => "tunnel connected to the other host".to_string(),
                    });
                }
            }
        }
        for s in said {
            self.say(&s);
        }
    }

    fn watch_essential(&mut self) {
        let interrupted = self.ending == Ending::Interrupted;
        for p in self.procs.iter_mut() {
            if let Some(st) = p.poll() {
                let by_signal = interrupted && st.code() == Some(130);
                if !st.success() && !p.stop_sent && !by_signal {
                    self.failures
                        .push(format!("{} (pid {}) {}", p.name, p.pid(), describe(&st)));
                }
            }
        }
        if !self.failures.is_empty() && self.stopping.is_none() {
            if self.ending == Ending::Done {
                self.ending = Ending::Failed;
            }
            for p in self.procs.iter_mut() {
                p.signal(libc::SIGTERM);
            }
            self.stopping = Some(Instant::now());
        }
        if self.stopping.is_some_and(|t| t.elapsed() > GRACE) {
            let mut killed = Vec::new();
            for p in self.procs.iter_mut() {
                if p.running() {
                    killed.push(format!("{} (pid {})", p.name, p.pid()));
                }
                p.signal(libc::SIGKILL);
            }
            if !killed.is_empty() && !self.killed {
                self.killed = true;
                self.say(&format!(
                    "{} did not stop within {} s of SIGTERM: sent SIGKILL \
                     (a recording left unfinished is mended by `recorder recover`)",
                    killed.join(", "),
                    GRACE.as_secs()
                ));
            }
        }
    }

    fn progress(&self) -> ProgressState {
        ProgressState {
            time: self.tally.sim_time,
            end: self.plan.t_end,
            step: self.tally.step,
            frames: self.tally.frames,
            ftle: Some((self.tally.ftle_backward, self.tally.ftle_forward)),
        }
    }

    /// The status document now.
    pub fn run_status(&self, phase: &str) -> RunStatus {
        let mut processes: Vec<_> = self.procs.iter().map(|p| process_status(p, true)).collect();
        processes.extend(self.optional.iter().map(|p| process_status(p, false)));
        RunStatus {
            run_id: format!("{:x}", self.plan.run_id),
            scene: self.plan.scene_label.clone(),
            output: self.plan.output.display().to_string(),
            phase: phase.into(),
            sim_time: self.tally.sim_time,
            t_end: self.plan.t_end,
            step: self.tally.step,
            steps_per_s: self.rate.per_s(),
            frames: self.tally.frames,
            ftle_backward: self.tally.ftle_backward,
            ftle_forward: self.tally.ftle_forward,
            ftle: self.plan.ftle,
            forward_lag: self.plan.forward_lag,
            wall_s: self.start.elapsed().as_secs_f64(),
            processes,
            failures: self.failures.clone(),
            live_url: self.live_url.clone(),
            stall: self.stalls.current(Instant::now()).cloned(),
        }
    }

    fn write_status(&mut self) {
        if !self.status.as_ref().is_some_and(|f| f.due()) {
            return;
        }
        let phase = if self.stopping.is_some() {
            "stopping"
        } else if self.stalls.current(Instant::now()).is_some() {
            "stalled"
        } else if self.tally.frames == 0 {
            "starting"
        } else {
            "running"
        };
        let v = self.run_status(phase);
        if let Some(f) = self.status.as_mut() {
            f.write(&v);
        }
    }

    /// Follow the run until every essential process ended, then stop the
    /// optional ones.
    pub fn run(&mut self) {
        loop {
            self.take_messages();
            // A Ctrl-C reaches the children too: look at our own signal first
            // so their exit code 130 is not taken for a failure.
            if self.ending != Ending::Interrupted && sph_wire::stop_requested() {
                self.ending = Ending::Interrupted;
                self.stop_all();
            }
            self.check_stall();
            self.watch_optional();
            self.watch_tunnel();
            self.watch_essential();
            self.write_status();
            if self.procs.iter().all(|p| !p.running()) {
                break;
            }
            if self.procs.iter().all(|p| p.companion || !p.running()) {
                // The run is over: stop its companions (the tunnel), SIGKILL
                // after the grace period.
                let t = *self.stopping.get_or_insert_with(Instant::now);
                for p in self.procs.iter_mut().filter(|p| p.companion) {
                    if !p.stop_sent {
                        p.signal(libc::SIGTERM);
                    } else if t.elapsed() > GRACE {
                        p.signal(libc::SIGKILL);
                    }
                }
            }
            if self.plan.records() {
                let st = self.progress();
                self.bar.draw(&st, false);
            } else {
                self.relay_solver_progress();
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        // The last messages the readers still hold.
        let t = Instant::now();
        while t.elapsed() < Duration::from_millis(200) {
            self.take_messages();
            std::thread::sleep(Duration::from_millis(10));
        }
        if self.plan.records() {
            let st = self.progress();
            self.bar.draw(&st, true);
            self.bar.finish();
        }
        if self.status.is_some() {
            let v = self.run_status("done");
            if let Some(f) = self.status.as_mut() {
                f.write(&v);
            }
        }
        for lp in self.optional.iter_mut() {
            lp.signal(libc::SIGTERM);
        }
        let t = Instant::now();
        while self.optional.iter().any(|p| p.running()) {
            for lp in self.optional.iter_mut() {
                lp.poll();
                if t.elapsed() > GRACE {
                    lp.signal(libc::SIGKILL);
                }
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        if let Some(f) = &self.status {
            f.remove();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sph_wire::messages::Recorded;

    fn stall(sub: &str, waited: f64) -> Stall {
        Stall {
            publisher: "solver".into(),
            stream: "sph-lcs/frames".into(),
            subscriber: sub.into(),
            waited_s: waited,
        }
    }

    #[test]
    fn tally_counts_recorded_frames_per_topic() {
        let mut t = Tally::default();
        let rec = |topic: &str, time: f64, step: u64| {
            Message::Recorded(Recorded {
                topic: topic.into(),
                index: 0,
                time,
                step,
            })
        };
        assert!(t.apply(&rec("/particles", 0.1, 10)));
        assert!(!t.apply(&rec("/ftle/backward", 0.1, 10)));
        assert!(t.apply(&rec("/particles", 0.2, 20)));
        assert!(!t.apply(&rec("/ftle/forward", 0.1, 10)));
        assert!(!t.apply(&Message::Stall(stall("recorder", 1.0))));
        assert_eq!(
            (
                t.frames,
                t.ftle_backward,
                t.ftle_forward,
                t.sim_time,
                t.step
            ),
            (2, 1, 1, 0.2, 20)
        );
    }

    #[test]
    fn a_stall_is_told_once_then_repeated_and_stops_at_the_limit() {
        let mut w = StallWatch::default();
        let t0 = Instant::now();
        // Reports once a second, as the publisher sends them: told at 1 s and 6 s.
        let told: Vec<bool> = (0..6)
            .map(|k| {
                let waited = 1.0 + k as f64;
                w.report(stall("ftle-daemon", waited), t0 + Duration::from_secs(k))
            })
            .collect();
        assert_eq!(told, [true, false, false, false, false, true]);
        let now = t0 + Duration::from_secs(5);
        assert_eq!(w.current(now).map(|s| s.waited_s), Some(6.0));
        assert!(w.over_limit(now, 10.0).is_none());
        assert_eq!(
            w.over_limit(now, 5.0).map(|s| s.subscriber.as_str()),
            Some("ftle-daemon")
        );
        assert!(w.over_limit(now, 0.0).is_none(), "limit 0 never stops");
        // No report for a while: the stall is over (the subscriber took a sample).
        let later = now + Duration::from_secs(3);
        assert!(w.current(later).is_none());
        assert!(w.over_limit(later, 5.0).is_none());
        // A new stall after the gap is told again.
        assert!(w.report(stall("ftle-daemon", 1.0), later));
    }

    #[test]
    fn the_culprit_is_the_subscriber_not_itself_held_back() {
        let mut w = StallWatch::default();
        let now = Instant::now();
        // A stopped recorder holds back the daemon (FTLE), which holds back the solver.
        w.report(stall("ftle-daemon", 9.0), now);
        let mut held = stall("recorder", 7.0);
        held.publisher = "ftle-daemon".into();
        w.report(held, now);
        assert_eq!(
            w.culprit(now).map(|s| s.subscriber.as_str()),
            Some("recorder")
        );
        let s = w
            .over_limit(now, 8.0)
            .expect("the longest wait is over the limit");
        assert_eq!(s.subscriber, "recorder");
    }
}
