//! `swarm hz` and `swarm bw` (like `ros2 topic hz`, `bw`): the rate a service's samples are published at,
//! from their publish stamps, once a second over a sliding window. [`measure`] is shared with
//! `swarm bw`.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use swarm_runtime::ipc::{self, Message};
use swarm_runtime::wire::msg::{Command, Neighbors, Odometry, Truth};

use super::echo::{open_sub, ServiceKind};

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

fn measure_loop<T: Message>(
    service: &str,
    domain: &str,
    robot: Option<usize>,
    meter: Meter,
    window: usize,
    count: Option<u64>,
    stop: &AtomicBool,
) -> anyhow::Result<()> {
    let cfg = ipc::domain_config(domain)?;
    let node = ipc::create_node(&cfg, "swarm-hz")?;
    let sub = open_sub::<T>(&node, service, domain, robot)?;
    let mut w = Window::new(window);
    let mut next = Instant::now() + Duration::from_secs(1);
    let mut reports = 0;
    while !stop.load(Ordering::SeqCst) && count.is_none_or(|c| reports < c) {
        sub.wait(Duration::from_millis(50))?;
        sub.drain(|s| w.push(s.header().publish_time_ns))?;
        if Instant::now() >= next {
            next += Duration::from_secs(1);
            println!("{}", report(meter, &w, std::mem::size_of::<T>()));
            reports += 1;
        }
    }
    Ok(())
}

/// Measures `service` in `domain` until `count` reports or the stop flag.
pub fn measure(
    service: &str,
    domain: &str,
    meter: Meter,
    window: usize,
    count: Option<u64>,
    stop: &AtomicBool,
) -> anyhow::Result<()> {
    let kind = ServiceKind::of(service)?;
    match kind {
        ServiceKind::Truth => measure_loop::<Truth>(service, domain, None, meter, window, count, stop),
        ServiceKind::Odometry(i) => measure_loop::<Odometry>(service, domain, Some(i), meter, window, count, stop),
        ServiceKind::Neighbors(i) => measure_loop::<Neighbors>(service, domain, Some(i), meter, window, count, stop),
        ServiceKind::Command(i) => measure_loop::<Command>(service, domain, Some(i), meter, window, count, stop),
    }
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
    }
}
