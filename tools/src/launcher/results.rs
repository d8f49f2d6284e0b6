//! The end of a run: stopping the children, cleaning the domain, and the results — the
//! children's statistics and events merged (`stats.json`, `events.json`, `latency.json`),
//! `run.json`'s final status, and the summary.

use std::path::Path;
use std::time::{Duration, Instant};

use swarm_runtime::faults::{sort_events, FaultCounters, FaultEvent};
use swarm_runtime::ipc;
use swarm_runtime::launch::{self, ProcessStats};
use swarm_runtime::metrics::Summary;

use super::stop::stop_all;
use super::supervisor::Supervisor;
use super::{external, LaunchError, RunOutcome};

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
        let staying = external::wait_until_domain_empty(domain, leave);
        let removed = if staying.is_empty() {
            ipc::remove_domain_files(domain)
        } else {
            let who: Vec<String> = staying.iter().map(|n| format!("{} (pid {})", n.name, n.pid)).collect();
            Err(std::io::Error::other(format!(
                "outside node(s) {} still in the domain; their files were left",
                who.join(", ")
            )))
        };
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
        let mut events = std::mem::take(&mut self.events);
        for s in &all_stats {
            faults.add(&s.faults);
            events.extend(s.events.iter().cloned());
        }
        sort_events(&mut events);
        write_merged(&dir, wall, &faults, &all_stats, &events);
        // Merge the processes' latency histograms into latency.json.
        let latency = swarm_runtime::latency::write_report(&dir, self.sc.robots);
        let (summary_file, note) = results_note(&dir);
        self.record.summary = summary_file;
        self.record.stop_s = Some(stop_s);
        self.record.wall_s = Some(wall);
        self.record.events = events.len();
        self.finish_record(&result);
        result.map_err(|e| LaunchError::WithResults { error: Box::new(e), note })?;
        latency?;
        let input_report = external::input_report(&all_stats);
        let summary = read_summary(&dir)?;
        Ok(RunOutcome { summary, run_dir: dir, interrupted: self.interrupted, input_report, events, faults })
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
    fn finish_record(&mut self, result: &Result<(), LaunchError>) {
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

/// `stats.json` (wall time, fault counters, every process's statistics) and `events.json`.
fn write_merged(dir: &Path, wall: f64, faults: &FaultCounters, stats: &[ProcessStats], events: &[FaultEvent]) {
    let _ = launch::write_atomic(
        &dir.join("stats.json"),
        serde_json::to_string_pretty(&serde_json::json!({ "wall_s": wall, "faults": faults, "processes": stats }))
            .expect("json")
            .as_bytes(),
    );
    let _ = launch::write_atomic(
        &dir.join("events.json"),
        serde_json::to_string_pretty(&events).expect("events serialise").as_bytes(),
    );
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
