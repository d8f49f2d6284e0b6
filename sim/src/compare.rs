//! Tick-by-tick comparison of a simulation [`Log`] with the recording of a lockstep run: both
//! hold every message each task published (the world's truth and odometry, the sensor's
//! neighbour sets, the agents' commands), so the first message that differs names the stream,
//! the tick and the field.

use std::fmt;

use swarm_runtime::wire::msg::{Command, Header, Neighbors, Odometry};

use super::Log;
use swarm_record::Recording;

/// The first place where two runs differ.
#[derive(Debug, Clone, PartialEq)]
pub struct Difference {
    /// `world/truth`, `robot/3/odometry`, `robot/3/neighbors`, `robot/3/command`.
    pub stream: String,
    /// Index of the message in its stream.
    pub index: usize,
    /// Sample time of the message (ns), as the simulation has it.
    pub t_ns: Option<u64>,
    /// The field that differs (`count` when one stream has more messages).
    pub field: String,
    pub sim: String,
    pub run: String,
}

impl fmt::Display for Difference {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let at = self.t_ns.map_or(String::new(), |t| format!(" (t = {:.3} s)", t as f64 * 1e-9));
        write!(
            f,
            "{} message #{}{at}: {} differs: simulation {} vs lockstep run {}",
            self.stream, self.index, self.field, self.sim, self.run
        )
    }
}

/// One field compared: its name and the two values, printed.
type Field = (&'static str, String, String);

fn field<T: fmt::Debug + PartialEq>(name: &'static str, a: &T, b: &T) -> Option<Field> {
    (a != b).then(|| (name, format!("{a:?}"), format!("{b:?}")))
}

/// The stamps both runners give alike: sequence number, sample time, source (not the publish
/// time, which is wall clock).
fn header(a: &Header, b: &Header) -> Option<Field> {
    field("header.seq", &a.seq, &b.seq)
        .or_else(|| field("header.sample_time_ns", &a.sample_time_ns, &b.sample_time_ns))
        .or_else(|| field("header.source", &a.source, &b.source))
}

fn odometry(a: &Odometry, b: &Odometry) -> Option<Field> {
    header(&a.header, &b.header)
        .or_else(|| field("p_hat", &a.p_hat, &b.p_hat))
        .or_else(|| field("v_hat", &a.v_hat, &b.v_hat))
        .or_else(|| field("flags", &a.flags, &b.flags))
}

fn neighbors(a: &Neighbors, b: &Neighbors) -> Option<Field> {
    header(&a.header, &b.header)
        .or_else(|| field("count", &a.count, &b.count))
        .or_else(|| field("truncated", &a.truncated, &b.truncated))
        .or_else(|| field("rel", &a.valid(), &b.valid()))
}

/// Everything but the wall-clock stamps (publish times, compute time).
fn command(a: &Command, b: &Command) -> Option<Field> {
    header(&a.header, &b.header)
        .or_else(|| field("a_c", &a.a_c, &b.a_c))
        .or_else(|| field("v_c", &a.v_c, &b.v_c))
        .or_else(|| field("flags", &a.flags, &b.flags))
        .or_else(|| field("odom_seq", &a.odom_seq, &b.odom_seq))
        .or_else(|| field("odom_sample_time_ns", &a.odom_sample_time_ns, &b.odom_sample_time_ns))
        .or_else(|| field("nbr_seq", &a.nbr_seq, &b.nbr_seq))
        .or_else(|| field("nbr_sample_time_ns", &a.nbr_sample_time_ns, &b.nbr_sample_time_ns))
}

fn stream<A, B>(
    name: String,
    sim: &[A],
    run: &[B],
    time: impl Fn(&A) -> u64,
    cmp: impl Fn(&A, &B) -> Option<Field>,
) -> Option<Difference> {
    for (k, (a, b)) in sim.iter().zip(run).enumerate() {
        if let Some((f, x, y)) = cmp(a, b) {
            return Some(Difference { stream: name, index: k, t_ns: Some(time(a)), field: f.into(), sim: x, run: y });
        }
    }
    (sim.len() != run.len()).then(|| Difference {
        stream: name,
        index: sim.len().min(run.len()),
        t_ns: None,
        field: "number of messages".into(),
        sim: sim.len().to_string(),
        run: run.len().to_string(),
    })
}

/// Robot i's stream (empty if it has none).
fn of<T>(streams: &[Vec<T>], i: usize) -> &[T] {
    streams.get(i).map_or(&[], |v| &v[..])
}

/// The first difference between the simulation's messages and a lockstep run's recording, in
/// this order: truth, then per robot odometry, neighbours, commands. `None`: identical.
pub fn first_difference(log: &Log, rec: &Recording) -> Option<Difference> {
    let truth = stream(
        "world/truth".into(),
        &log.truth,
        &rec.truth,
        |a| a.header.sample_time_ns,
        |a, b| {
            field("header.sample_time_ns", &a.header.sample_time_ns, &b.header.sample_time_ns)
                .or_else(|| field("header.seq", &a.header.seq, &b.header.seq))
                .or_else(|| field("robots", &&a.robots[..a.count as usize], &&b.robots[..]))
        },
    );
    if truth.is_some() {
        return truth;
    }
    let n = log.odometry.len().max(rec.odometry.len());
    for i in 0..n {
        let d = stream(
            format!("robot/{i}/odometry"),
            of(&log.odometry, i),
            of(&rec.odometry, i),
            |a: &Odometry| a.header.sample_time_ns,
            odometry,
        )
        .or_else(|| {
            stream(
                format!("robot/{i}/neighbors"),
                of(&log.neighbors, i),
                of(&rec.neighbors, i),
                |a: &Neighbors| a.header.sample_time_ns,
                neighbors,
            )
        })
        .or_else(|| {
            stream(
                format!("robot/{i}/command"),
                of(&log.commands, i),
                of(&rec.commands, i),
                |a: &Command| a.header.sample_time_ns,
                command,
            )
        });
        if d.is_some() {
            return d;
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Sim;
    use swarm_record::TruthSample;
    use swarm_runtime::model::scenario::Scenario;

    /// A recording holding exactly what the simulation passed.
    fn as_recording(log: &Log) -> Recording {
        Recording {
            truth: log
                .truth
                .iter()
                .map(|t| TruthSample { header: t.header, robots: t.robots[..t.count as usize].to_vec() })
                .collect(),
            odometry: log.odometry.clone(),
            neighbors: log.neighbors.clone(),
            commands: log.commands.clone(),
            ..Default::default()
        }
    }

    fn log() -> Log {
        let prep = Scenario { duration_s: 1.0, ..Scenario::paper_sim() }.prepare().unwrap();
        let mut sim = Sim::new(&prep, false).with_log();
        while !sim.done() {
            sim.step(None).unwrap();
        }
        sim.log().unwrap().clone()
    }

    #[test]
    fn identical_runs_have_no_difference_and_a_changed_field_is_named() {
        let log = log();
        // 1 s: 1000 steps and the final state; 50 ticks of neighbours and commands per robot
        assert_eq!(log.truth.len(), 1001);
        assert!(
            log.commands.iter().all(|c| c.len() == 50),
            "{:?}",
            log.commands.iter().map(Vec::len).collect::<Vec<_>>()
        );
        let mut rec = as_recording(&log);
        assert_eq!(first_difference(&log, &rec), None);

        rec.commands[3][17].a_c[1] += 1e-12;
        let d = first_difference(&log, &rec).expect("a difference");
        assert_eq!((d.stream.as_str(), d.index, d.field.as_str()), ("robot/3/command", 17, "a_c"));
        assert_eq!(d.t_ns, Some(17 * 20_000_000));
        assert!(d.to_string().contains("robot/3/command message #17 (t = 0.340 s): a_c differs"), "{d}");

        let mut rec = as_recording(&log);
        rec.neighbors[1].pop();
        let d = first_difference(&log, &rec).expect("a difference");
        assert_eq!((d.stream.as_str(), d.field.as_str()), ("robot/1/neighbors", "number of messages"));

        let mut rec = as_recording(&log);
        rec.truth[500].robots[2].p[0] = 0.0;
        assert_eq!(first_difference(&log, &rec).expect("a difference").field, "robots");
    }
}
