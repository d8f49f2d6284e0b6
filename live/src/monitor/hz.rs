//! `swarm hz` and `swarm bw` (like `ros2 topic hz`, `bw`): the rate a service's samples are published at,
//! from their publish stamps, once a second over a sliding window; a second without new samples
//! is reported as such, never as the last rate. [`measure`] is shared with `swarm bw`.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use swarm_runtime::ipc::Message;

use super::echo::{join, PayloadVisitor, ServiceKind};

/// What a report shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Meter {
    /// Rate and interval statistics.
    Rate,
    /// Bytes per second.
    Bandwidth,
}

/// Statistics of the window: (publish time ns, bytes) of the newest samples.
#[derive(Debug, Default)]
pub struct Window {
    samples: VecDeque<u64>,
    cap: usize,
}

impl Window {
    pub fn new(cap: usize) -> Self {
        Window { samples: VecDeque::with_capacity(cap.max(2)), cap: cap.max(2) }
    }

    pub fn push(&mut self, publish_ns: u64) {
        if self.samples.len() == self.cap {
            self.samples.pop_front();
        }
        self.samples.push_back(publish_ns);
    }

    /// (rate Hz, min, max, std dev of the intervals in s) — `None` with fewer than 2 samples.
    pub fn stats(&self) -> Option<(f64, f64, f64, f64)> {
        let n = self.samples.len();
        if n < 2 {
            return None;
        }
        let d: Vec<f64> = self
            .samples
            .iter()
            .zip(self.samples.iter().skip(1))
            .map(|(a, b)| b.saturating_sub(*a) as f64 * 1e-9)
            .collect();
        let mean = d.iter().sum::<f64>() / d.len() as f64;
        let var = d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / d.len() as f64;
        let min = d.iter().copied().fold(f64::INFINITY, f64::min);
        let max = d.iter().copied().fold(0.0, f64::max);
        Some((if mean > 0.0 { 1.0 / mean } else { f64::INFINITY }, min, max, var.sqrt()))
    }

    pub fn len(&self) -> usize {
        self.samples.len()
    }

    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }
}

/// One report line.
pub fn report(meter: Meter, w: &Window, bytes: usize) -> String {
    match (meter, w.stats()) {
        (_, None) => "no new samples".to_string(),
        (Meter::Rate, Some((hz, min, max, sd))) => {
            format!("average rate: {hz:.3} Hz\n\tmin: {min:.6}s max: {max:.6}s std dev: {sd:.6}s window: {}", w.len())
        }
        (Meter::Bandwidth, Some((hz, ..))) => {
            let bps = hz * bytes as f64;
            let (v, unit) = if bps >= 1e6 { (bps / 1e6, "MB/s") } else { (bps / 1e3, "KB/s") };
            format!("{v:.2} {unit} from {} messages\n\tmessage size: {bytes} B (shared memory, zero-copy)", w.len())
        }
    }
}

/// A report of a second without new samples (`ros2 topic hz` says "no new messages"): how long
/// since the last one (or since the monitor joined), and whether the publisher is gone.
pub fn silence(for_s: u64, publisher: bool) -> String {
    let gone = if publisher { "" } else { " (no publisher)" };
    format!("no new messages for {for_s} s{gone}")
}

/// Options of `swarm hz` and `swarm bw`.
#[derive(Debug, Clone)]
pub struct MeterOptions {
    pub domain: String,
    pub meter: Meter,
    /// Samples in the sliding window.
    pub window: usize,
    /// Stop after this many reports.
    pub count: Option<u64>,
    /// End (successfully) when the publisher leaves.
    pub until_gone: bool,
    /// Wait at most this long for the service to appear (`None`: until stopped).
    pub timeout: Option<Duration>,
}

struct MeasureVisit<'a> {
    service: &'a str,
    o: &'a MeterOptions,
    stop: &'a AtomicBool,
    out: &'a mut dyn std::io::Write,
}

impl PayloadVisitor for MeasureVisit<'_> {
    type Out = anyhow::Result<u64>;
    fn visit<T: Message>(self, robot: Option<usize>) -> Self::Out {
        let Self { service, o, stop, out } = self;
        let who = if o.meter == Meter::Rate { "swarm hz" } else { "swarm bw" };
        let Some((_node, sub)) = join::<T>(who, &o.domain, service, robot, o.timeout, stop)? else {
            return Ok(0);
        };
        let mut w = Window::new(o.window);
        let mut next = Instant::now() + Duration::from_secs(1);
        let mut last_sample = Instant::now();
        let (mut fresh, mut reports, mut had_publisher) = (0usize, 0u64, false);
        while !stop.load(Ordering::SeqCst) && o.count.is_none_or(|c| reports < c) {
            sub.wait(Duration::from_millis(50))?;
            let n = sub.drain(|s| w.push(s.header().publish_time_ns))?;
            if n > 0 {
                fresh += n;
                last_sample = Instant::now();
            }
            let alive = sub.publisher_alive();
            had_publisher |= alive;
            if o.until_gone && had_publisher && !alive {
                eprintln!("{who}: the publisher of {service} left");
                break;
            }
            if Instant::now() >= next {
                // a second after this report (not a catch-up burst after a stall)
                next = Instant::now() + Duration::from_secs(1);
                let line = if fresh > 0 {
                    report(o.meter, &w, std::mem::size_of::<T>())
                } else {
                    silence(last_sample.elapsed().as_secs(), alive)
                };
                if let Err(e) = writeln!(out, "{line}").and_then(|_| out.flush()) {
                    return if e.kind() == std::io::ErrorKind::BrokenPipe { Ok(reports) } else { Err(e.into()) };
                }
                fresh = 0;
                reports += 1;
            }
        }
        Ok(reports)
    }
}

/// Measures `service` once it exists until `count` reports, the stop flag, or (with
/// `until_gone`) its publisher leaving; one report a second on `out`: the window's figures when
/// samples came in that second, else how long nothing came ([`silence`]). Returns the reports.
pub fn measure(
    service: &str,
    o: &MeterOptions,
    stop: &AtomicBool,
    out: &mut dyn std::io::Write,
) -> anyhow::Result<u64> {
    ServiceKind::of(service)?.visit(MeasureVisit { service, o, stop, out })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rate_and_bandwidth_of_a_window() {
        let mut w = Window::new(3);
        assert_eq!(report(Meter::Rate, &w, 8), "no new samples");
        for t in [0, 5_000_000, 10_000_000, 20_000_000] {
            w.push(t);
        }
        let (hz, min, max, _) = w.stats().unwrap();
        assert_eq!(w.len(), 3);
        assert!((hz - 1.0 / 0.0075).abs() < 1e-9 && (min - 0.005).abs() < 1e-12 && (max - 0.01).abs() < 1e-12);
        assert!(report(Meter::Rate, &w, 8).starts_with("average rate: 133.333 Hz"));
        assert!(report(Meter::Bandwidth, &w, 9000).starts_with("1.20 MB/s from 3 messages"));
        assert_eq!(silence(3, true), "no new messages for 3 s");
        assert_eq!(silence(0, false), "no new messages for 0 s (no publisher)");
    }
}
