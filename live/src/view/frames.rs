//! The frames of `swarm view`: from a recording (25 per simulated second), or followed live
//! from a running swarm's topics.

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use swarm_runtime::model::scenario::Prepared;
use swarm_runtime::wire::msg::{Command, Odometry, Truth, MAX_ROBOTS};

use super::Frames;
use crate::tap::Tap;
use swarm_record::view::channels::SCENE_EVERY_NS;
use swarm_record::view::frame::Frame;
use swarm_record::{Recording, RECORD_FILE};

/// The newest sample of a robot's stream at or before a time, walking forward.
struct Cursor {
    next: usize,
}

impl Cursor {
    fn at<T: Copy>(&mut self, v: &[T], t_ns: u64, time: impl Fn(&T) -> u64) -> Option<T> {
        while self.next < v.len() && time(&v[self.next]) <= t_ns {
            self.next += 1;
        }
        self.next.checked_sub(1).map(|i| v[i])
    }
}

/// The frames of `run_dir/record.mcap`, [`SCENE_EVERY_NS`] apart in simulated time.
pub fn from_recording(run_dir: &Path, prep: &Prepared) -> anyhow::Result<Vec<Frame>> {
    let path = run_dir.join(RECORD_FILE);
    // the cause in the one line: a damaged file says what is wrong with it
    let rec = Recording::read(&path, |_, _| {}).map_err(|e| anyhow::anyhow!("cannot replay the run: {e}"))?;
    let n = rec.robots();
    let mut oc: Vec<Cursor> = (0..n).map(|_| Cursor { next: 0 }).collect();
    let mut cc: Vec<Cursor> = (0..n).map(|_| Cursor { next: 0 }).collect();
    let empty_o: Vec<Odometry> = Vec::new();
    let empty_c: Vec<Command> = Vec::new();
    let mut out = Vec::new();
    let mut next_ns = 0;
    let mut t = Truth::default();
    let last = rec.truth.len().saturating_sub(1);
    for (k, s) in rec.truth.iter().enumerate() {
        if s.header.sample_time_ns < next_ns && k != last {
            continue;
        }
        next_ns = s.header.sample_time_ns.saturating_add(SCENE_EVERY_NS);
        let ts = s.header.sample_time_ns;
        let odom: Vec<_> = (0..n)
            .map(|i| oc[i].at(rec.odometry.get(i).unwrap_or(&empty_o), ts, |o| o.header.sample_time_ns))
            .collect();
        let cmd: Vec<_> = (0..n)
            .map(|i| cc[i].at(rec.commands.get(i).unwrap_or(&empty_c), ts, |c| c.header.sample_time_ns))
            .collect();
        t.header = s.header;
        t.count = s.robots.len().min(MAX_ROBOTS) as u32;
        t.robots[..t.count as usize].copy_from_slice(&s.robots[..t.count as usize]);
        out.push(Frame::build(&t, &odom, &cmd, prep.scenario.controller.r_s));
    }
    Ok(out)
}

/// Follows the run in `domain` on a thread: a frame every 40 ms once its truth publisher is
/// there, until it leaves (then `done`) or `stop`.
pub fn follow(domain: String, prep: &Prepared, data: Arc<Frames>, stop: &'static AtomicBool) {
    let (robots, r_s) = (prep.scenario.robots, prep.scenario.controller.r_s);
    std::thread::spawn(move || {
        let mut tap = None;
        while !stop.load(Ordering::SeqCst) {
            std::thread::sleep(Duration::from_millis(40));
            if tap.is_none() {
                tap = Tap::open(&domain, robots).ok();
                continue;
            }
            let t: &mut Tap = tap.as_mut().expect("opened");
            if let Ok(Some(f)) = t.next(Duration::ZERO, r_s) {
                let mut all = data.frames.lock().expect("not poisoned");
                if all.last().is_none_or(|l| f.t_s > l.t_s) {
                    all.push(f);
                }
            }
            if t.world_left() {
                break;
            }
        }
        drop(tap);
        data.done.store(true, Ordering::SeqCst);
    });
}
