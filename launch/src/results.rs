//! The end of a run: stopping the children, cleaning the domain, and the results — the
//! children's statistics and events merged (`stats.json`, `events.json`, `latency.json`),
//! `run.json`'s final status, and the summary.

use std::collections::BTreeMap;
use std::path::Path;
use std::time::{Duration, Instant};

use swarm_runtime::ipc;
use swarm_runtime::model::faults::{FaultCounters, FaultEvent};
use swarm_runtime::model::metrics::Summary;
use swarm_runtime::report;
use swarm_runtime::report::ProcessStats;

use super::stop::stop_all;
use super::supervisor::Supervisor;
use super::time_base::{sort_entries, EventEntry, TimeBase};
use super::{external, LaunchError, RunOutcome};
use swarm_runtime::report::FileError;

impl Supervisor<'_> {
    /// Stop: every child at once (SIGTERM; the world writes its summary), SIGKILL after the
    /// grace. A child still waiting for its `Start` frame sees the end of stdin instead. Returns
    /// the seconds from the stop request to the last child reaped.
    pub(super) fn stop_children(&mut self) -> f64 {
        let began = Instant::now();
        stop_all(&mut self.procs, self.opts.stop_grace);
        began.elapsed().as_secs_f64()
    }

    /// Removes the domain's files once nobody is left in it: outside programs leave once the
    /// world is gone; files under a living node are never removed (a monitor or an echo tool
    /// also leaves after the world).
    pub(super) fn cleanup_domain(&self) {
        let domain = &self.opts.domain;
        let leave = if self.sc.external_streams().is_empty() {
            Duration::from_secs(3)
        } else {
            self.opts.stop_grace.max(Duration::from_secs(5))
        };
        let removed = external::remove_domain_files_when_empty(domain, leave);
        if let Err(e) = removed {
            eprintln!("swarm: warning: could not remove every file of domain `{domain}`: {e}");
        }
    }

    /// Collects what the children wrote, writes the merged files and the final `run.json`, and
    /// returns the outcome — or the run's error with where its results so far are.
    pub(super) fn results(
        mut self,
        result: Result<(), LaunchError>,
        stop_s: f64,
        wall: f64,
    ) -> Result<RunOutcome, LaunchError> {
        let dir = self.opts.out.clone();
        let all_stats = self.collect_stats();
        let mut faults = std::mem::take(&mut self.faults);
        // events.json on one time base, simulated time (time_base.rs): the launcher's events
        // were noted at wall time since `started`
        let base = TimeBase::of(&dir, self.t0, self.opts.mode);
        let started_ns = ipc::monotonic_ns().saturating_sub(self.started.elapsed().as_nanos() as u64);
        let at = |e: &FaultEvent| started_ns.saturating_add((e.t_s.max(0.0) * 1e9) as u64);
        let mut entries: Vec<EventEntry> = std::mem::take(&mut self.events)
            .into_iter()
            .map(|e| {
                let m = at(&e);
                base.launcher_event(e, m)
            })
            .collect();
        for s in &all_stats {
            faults.add(&s.faults);
            entries.extend(s.events.iter().cloned().map(|e| base.process_event(e)));
        }
        sort_entries(&mut entries);
        let events: Vec<FaultEvent> = entries.iter().map(|e| e.event.clone()).collect();
        remove_temporaries(&dir);
        let recording_incomplete = self.finish_recording();
        // the merged files are written whatever the run's result (a failed run keeps what its
        // processes reported); a run whose results cannot be written failed (a full disk:
        // ENOSPC named), unless it had already failed for its own reason
        let written = (|| -> Result<(), LaunchError> {
            write_merged(&dir, wall, &faults, &all_stats, &entries)?;
            // Merge the processes' latency histograms into latency.json.
            swarm_runtime::report::latency::write_report(&dir, self.sc.robots)?;
            Ok(())
        })();
        let result = result.and(written);
        let (summary_file, mut note) = results_note(&dir);
        if disk_full(&dir) {
            note.push_str(&format!(
                "
the disk holding {} is full (no space left on device)",
                dir.display()
            ));
        }
        self.record.summary = summary_file;
        self.record.stop_s = Some(stop_s);
        self.record.wall_s = Some(wall);
        self.record.events = events.len();
        self.finish_record(&result);
        result.map_err(|e| LaunchError::WithResults { error: Box::new(e), note })?;
        let input_report = external::input_report(&all_stats);
        let summary = read_summary(&dir)?;
        Ok(RunOutcome {
            summary,
            run_dir: dir,
            interrupted: self.interrupted,
            input_report,
            events,
            faults,
            recording_incomplete,
        })
    }

    /// A recording the recorder did not finish (it died during the run, or had to be killed at
    /// the stop) is finished from what it had written. Returns what to say about an incomplete
    /// recording (also printed now); `None` when it is complete.
    fn finish_recording(&self) -> Option<String> {
        let path = self.opts.out.join(swarm_record::RECORD_FILE);
        // (a run that never started has nothing recorded)
        let started = self.record.t0_ns.is_some();
        if !self.opts.record || !started || (self.recorder_death.is_none() && !path.exists()) {
            return None;
        }
        let why = self.recorder_death.clone().unwrap_or_else(|| "the recorder did not finish the file".into());
        let note = BTreeMap::from([("ended".to_string(), why.clone())]);
        let msg = match swarm_record::repair::finish_unfinished(&path, &note) {
            Ok(None) if self.recorder_death.is_none() => return None,
            Ok(None) => format!("{why}; {} is complete up to then", path.display()),
            Ok(Some(r)) => {
                let t0 = swarm_runtime::ipc::unix_ns_at(self.t0);
                let until = r.last_log_time.map_or("nothing".into(), |t| format!("t = {:.3} s", ns_s(t, t0)));
                format!(
                    "{why}; {} was finished from what it had written: {} messages, up to {until}",
                    path.display(),
                    r.messages
                )
            }
            Err(e) if !path.exists() => format!("{why}; it left no {}: {e}", path.display()),
            Err(e) => format!("{why}; {} could not be finished: {e}", path.display()),
        };
        eprintln!("swarm: the recording is incomplete: {msg}");
        Some(msg)
    }

    /// The statistics every child wrote to `stats/<name>.json`.
    fn collect_stats(&self) -> Vec<ProcessStats> {
        let mut all_stats = Vec::new();
        let mut names: Vec<String> = self.procs.iter().map(|p| p.name.clone()).collect();
        names.dedup();
        for name in &names {
            let f = self.opts.out.join("stats").join(format!("{name}.json"));
            if let Ok(text) = std::fs::read_to_string(&f) {
                if let Ok(s) = serde_json::from_str::<ProcessStats>(&text) {
                    all_stats.push(s);
                }
            }
        }
        all_stats
    }

    /// `run.json` at the end: the children, how the run ended.
    pub(super) fn finish_record(&mut self, result: &Result<(), LaunchError>) {
        self.record.children = super::child::children_record(&self.procs);
        match result {
            Err(e) => {
                let e = e.to_string();
                self.record.status = format!("failed: {}", e.lines().next().unwrap_or(&e));
                self.record.error = Some(e);
            }
            Ok(()) if self.interrupted => self.record.status = "interrupted".into(),
            Ok(()) => self.record.status = "finished".into(),
        }
        self.write_record();
    }
}

/// Seconds from the Unix ns `t0` to the Unix ns `t` (0 before it).
fn ns_s(t: u64, t0: u64) -> f64 {
    t.saturating_sub(t0) as f64 * 1e-9
}

/// `stats.json` (wall time, fault counters, every process's statistics) and `events.json`
/// (simulated time, wall time beside it: [`TimeBase`]).
fn write_merged(
    dir: &Path,
    wall: f64,
    faults: &FaultCounters,
    stats: &[ProcessStats],
    events: &[EventEntry],
) -> Result<(), FileError> {
    let all = serde_json::json!({ "wall_s": wall, "faults": faults, "processes": stats });
    let (s, e) = (dir.join("stats.json"), dir.join("events.json"));
    report::write_atomic(&s, serde_json::to_string_pretty(&all).expect("json").as_bytes())
        .map_err(FileError::to("cannot write", &s))?;
    report::write_atomic(&e, serde_json::to_string_pretty(&events).expect("events serialise").as_bytes())
        .map_err(FileError::to("cannot write", &e))
}

/// Removes the temporary files (`*.tmp<pid>`) a child killed while writing left in the run
/// directory (every child is reaped by now).
fn remove_temporaries(dir: &Path) {
    for d in [dir.to_path_buf(), dir.join("stats"), dir.join("latency")] {
        for e in std::fs::read_dir(&d).into_iter().flatten().flatten() {
            if e.file_name().to_string_lossy().contains(".tmp") && e.path().is_file() {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
}

/// The file system holding `dir` has less than 64 KiB left for us.
pub(super) fn disk_full(dir: &Path) -> bool {
    use std::os::unix::ffi::OsStrExt;
    let Ok(c) = std::ffi::CString::new(dir.as_os_str().as_bytes()) else { return false };
    // SAFETY: statvfs(3) fills the zeroed struct we own from a NUL-terminated path.
    let mut st: libc::statvfs = unsafe { std::mem::zeroed() };
    if unsafe { libc::statvfs(c.as_ptr(), &mut st) } != 0 {
        return false;
    }
    (st.f_bavail as u64).saturating_mul(st.f_frsize as u64) < 64 << 10
}

/// Where the results so far are, for an error message.
fn results_note(dir: &Path) -> (Option<String>, String) {
    for f in ["summary.json", "summary.partial.json"] {
        let p = dir.join(f);
        if let Ok(text) = std::fs::read_to_string(&p) {
            if let Ok(s) = serde_json::from_str::<Summary>(&text) {
                return (
                    Some(f.to_string()),
                    format!("results so far (t = {:.3} s) are in {}", s.duration_s, p.display()),
                );
            }
        }
    }
    (None, format!("the world left no summary; statistics and logs are in {}", dir.display()))
}

/// The world's `summary.json`.
fn read_summary(dir: &Path) -> Result<Summary, LaunchError> {
    let path = dir.join("summary.json");
    let text = std::fs::read_to_string(&path).map_err(|error| LaunchError::NoSummary { path: path.clone(), error })?;
    serde_json::from_str(&text).map_err(|error| LaunchError::BadJson { verb: "read", path, error })
}
