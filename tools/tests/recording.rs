//! The recording of a run (record.mcap) reads back completely, its CSV export and the figures.

mod support;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;
use std::time::Duration;

use support::{assert_clean, swarm, NO_STOP};
use swarm_analysis::plot::metrics_from_recording;
use swarm_launch::RunOptions;
use swarm_record::{for_each_flat, read_file, Recording, RECORD_FILE};
use swarm_runtime::model::metrics::Summary;
use swarm_runtime::model::scenario::{ControllerKind, Prepared, Scenario};
use swarm_runtime::model::Stepping;

fn opts(mode: Stepping, tag: &str) -> RunOptions {
    RunOptions { stop_grace: Duration::from_secs(5), ..support::opts(mode, tag) }
}

fn stats(run_dir: &Path) -> Vec<serde_json::Value> {
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run_dir.join("stats.json")).unwrap()).unwrap();
    v["processes"].as_array().unwrap().clone()
}

/// Figure `key` of process `name`: a common field, a field of its `node` figures, or a JSON
/// pointer (`/node/truth/lost`).
fn proc_stat(all: &[serde_json::Value], name: &str, key: &str) -> f64 {
    let p = all.iter().find(|p| p["name"] == name).unwrap_or_else(|| panic!("no stats of {name}"));
    let v = if key.starts_with('/') { p.pointer(key) } else { p.get(key).or_else(|| p["node"].get(key)) };
    v.and_then(|v| v.as_f64()).unwrap_or_else(|| panic!("{name} has no {key}"))
}

/// One lockstep run with the original controller, long enough that robots touch the boundary
/// (d_t,all < 0 from about 5.7 s).
struct Fixture {
    prep: Prepared,
    reference: Summary,
    summary: Summary,
    run_dir: PathBuf,
    rec: Recording,
}

fn lockstep() -> &'static Fixture {
    static F: OnceLock<Fixture> = OnceLock::new();
    F.get_or_init(|| {
        let mut sc = Scenario::paper_sim();
        sc.controller.kind = ControllerKind::Original;
        // long enough for the swarm to reach the tube's wall under the noise (d_t,all > 0
        // first at ~11 s with the default filtered feed-forward)
        sc.duration_s = 14.0;
        let prep = sc.prepare().unwrap();
        let (reference, _) = swarm_sim::run(&prep, None, false).unwrap();
        let o = opts(Stepping::Lockstep, "rec-ls");
        let out = swarm_launch::run(&prep, &o, &NO_STOP).unwrap_or_else(|e| panic!("{e}"));
        assert_clean(&o.domain);
        let rec = Recording::read(&out.run_dir.join(RECORD_FILE), |_, _| {}).unwrap();
        Fixture { prep, reference, summary: out.summary, run_dir: out.run_dir, rec }
    })
}

#[test]
fn lockstep_recording_holds_every_sample_and_reproduces_the_summary() {
    let f = lockstep();
    let sc = &f.prep.scenario;
    let n = sc.robots;
    let steps = sc.total_steps();
    let dt = sc.timing.dt_ns();
    // recording does not disturb lockstep
    assert_eq!(f.summary.trajectory_digest, f.reference.trajectory_digest);

    // truth: exactly one per physics step, plus the final state, in order, none missing
    assert_eq!(f.rec.truth.len() as u64, steps + 1);
    for (k, t) in f.rec.truth.iter().enumerate() {
        assert_eq!(t.header.seq, k as u64);
        assert_eq!(t.header.sample_time_ns, k as u64 * dt);
        assert_eq!(t.robots.len(), n);
    }
    // odometry: one per step per robot
    assert_eq!(f.rec.odometry.len(), n);
    for (i, o) in f.rec.odometry.iter().enumerate() {
        assert_eq!(o.len() as u64, steps, "robot {i}");
        assert!(o.iter().enumerate().all(|(k, m)| m.header.seq == k as u64 && m.header.source == i as u32));
    }
    // neighbours and commands: everything their publishers sent, in sequence
    let st = stats(&f.run_dir);
    let sensor_loops = proc_stat(&st, "relative_sensor", "loops") as usize;
    let ticks = steps.div_ceil(sc.timing.control_every()) as usize;
    for i in 0..n {
        let nb = &f.rec.neighbors[i];
        assert_eq!(nb.len(), sensor_loops, "robot {i}: neighbours recorded vs sensed");
        assert!(nb.len() >= ticks);
        assert!(nb.iter().enumerate().all(|(k, m)| m.header.seq == k as u64));
        let cmds = &f.rec.commands[i];
        assert_eq!(cmds.len() as f64, proc_stat(&st, &format!("robot_agent-{i}"), "published"), "robot {i}");
        assert!(cmds.len() >= ticks);
        for (k, c) in cmds.iter().enumerate() {
            assert_eq!(c.header.seq, k as u64);
            // the command names the odometry it used, which is in the recording
            assert_eq!(c.odom_sample_time_ns, c.header.sample_time_ns);
            let o = &f.rec.odometry[i].get(c.odom_seq as usize);
            if let Some(o) = o {
                assert_eq!(o.header.sample_time_ns, c.odom_sample_time_ns);
                assert_eq!(o.header.publish_time_ns, c.odom_publish_time_ns);
            } else {
                assert_eq!(c.odom_seq, steps, "only the final state is not in the odometry");
            }
        }
    }
    assert_eq!(proc_stat(&st, "recorder", "lost"), 0.0);
    assert!(proc_stat(&st, "world", "recorder_waits") >= ticks as f64);

    // the file's own statistics agree with what decoded
    let counts = &f.rec.channel_counts;
    assert_eq!(counts.len(), 1 + 3 * n, "one channel per service");
    assert_eq!(counts["swarm/world/truth"], steps + 1);
    assert_eq!(counts["swarm/robot/0/odometry"], steps);
    assert_eq!(f.rec.metadata["swarm"]["mode"], "lockstep");
    assert_eq!(f.rec.metadata["recorder"]["lost"], "0");
    let attached = Scenario::from_toml_str(f.rec.scenario_toml.as_deref().unwrap(), "attachment").unwrap();
    assert_eq!(&attached, sc);

    // d_t,all from the recorded truth gives the run's figures, bit for bit
    let (again, series) = metrics_from_recording(&f.rec, &f.prep, "lockstep");
    assert!(f.summary.dt_all_integral > 0.0, "the scenario must touch the boundary for this check to mean anything");
    for s in [&f.summary, &f.reference] {
        assert_eq!(again.dt_all_integral, s.dt_all_integral);
        assert_eq!(again.dt_all_min, s.dt_all_min);
        assert_eq!(again.trajectory_digest, s.trajectory_digest);
        assert_eq!(again.collisions, s.collisions);
        assert_eq!(again.boundary_violation_fraction, s.boundary_violation_fraction);
    }
    assert_eq!(series.len() as u64, steps);
}

#[test]
fn every_message_decodes_through_its_ros1msg_schema() {
    let f = lockstep();
    let buf = read_file(&f.run_dir.join(RECORD_FILE)).unwrap();
    let mut per_topic: BTreeMap<String, u64> = BTreeMap::new();
    let mut last_truth_px = Vec::new();
    let mut anchor = None;
    let total = for_each_flat(&buf, |topic, log_time, flat| {
        *per_topic.entry(topic.to_string()).or_default() += 1;
        let get = |k: &str| flat.scalars.iter().find(|(n, _)| n == k).map(|(_, v)| v.to_string()).unwrap();
        // log_time = the run's wall-clock start (Unix ns, one anchor for the file) + sample time
        let sample: u64 = get("header.sample_time_ns").parse().unwrap();
        let a = *anchor.get_or_insert(log_time - sample);
        assert_eq!(log_time, a + sample, "log_time = start + sample time");
        assert!(a > 1_600_000_000_000_000_000, "the anchor is a date: {a}");
        if topic == "swarm/world/truth" {
            last_truth_px = flat.rows.iter().map(|r| r[0].1.to_string()).collect();
        }
        Ok(())
    })
    .unwrap();
    assert_eq!(per_topic, f.rec.channel_counts);
    assert_eq!(total, f.rec.channel_counts.values().sum::<u64>());
    let last = f.rec.truth.last().unwrap();
    assert_eq!(last_truth_px, last.robots.iter().map(|r| r.p[0].to_string()).collect::<Vec<_>>());
}

/// Python's `mcap` + `mcap-ros1-support` (a generic reader, installed into a venv under
/// target/) decodes every channel with the schemas in the file and sees the same values.
#[test]
fn the_python_mcap_reader_decodes_every_channel() {
    let f = lockstep();
    let py = support::python_with_mcap();
    let script = r#"
import json, sys
from mcap.reader import make_reader
from mcap_ros1.decoder import DecoderFactory
counts, last = {}, None
with open(sys.argv[1], "rb") as fh:
    reader = make_reader(fh, decoder_factories=[DecoderFactory()])
    profile = reader.get_header().profile
    encodings = sorted({c.message_encoding for c in reader.get_summary().channels.values()})
    # the contract channels (ros1msg); the Foxglove view channels (/swarm/…, protobuf and JSON) are skipped
    topics = [c.topic for c in reader.get_summary().channels.values() if not c.topic.startswith("/")]
    for schema, channel, message, m in reader.iter_decoded_messages(topics=topics):
        counts[channel.topic] = counts.get(channel.topic, 0) + 1
        if channel.topic == "swarm/world/truth":
            assert m.count == len(m.robots)
            last = [[r.p[0], r.p[1], r.drift[0], r.drift[1], r.active] for r in m.robots]
        elif channel.topic.endswith("/neighbors"):
            assert len(m.rel) == 32 and m.count <= 32
        elif channel.topic.endswith("/command"):
            assert m.header.source == int(channel.topic.split("/")[2])
print(json.dumps({"counts": counts, "last": last, "profile": profile, "encodings": encodings}))
"#;
    let out = Command::new(&py).arg("-c").arg(script).arg(f.run_dir.join(RECORD_FILE)).output().unwrap();
    assert!(out.status.success(), "python reader failed:\n{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    // ros1 contract channels beside protobuf and JSON view channels: no profile (the MCAP `ros1`
    // profile would promise ros1 channels only)
    assert_eq!(v["encodings"], serde_json::json!(["json", "protobuf", "ros1"]), "{v}");
    assert_eq!(v["profile"], "", "{v}");
    let counts: BTreeMap<String, u64> = serde_json::from_value(v["counts"].clone()).unwrap();
    assert_eq!(counts, f.rec.channel_counts);
    let last = f.rec.truth.last().unwrap();
    for (i, r) in last.robots.iter().enumerate() {
        let row = &v["last"][i];
        assert_eq!(row[0].as_f64().unwrap(), r.p[0]);
        assert_eq!(row[1].as_f64().unwrap(), r.p[1]);
        assert_eq!(row[2].as_f64().unwrap(), r.drift[0]);
        assert_eq!(row[4].as_u64().unwrap(), r.active as u64);
    }
}

#[test]
fn csv_export_writes_one_plain_csv_per_channel() {
    let f = lockstep();
    let out = f.run_dir.join("csv-test");
    let r = swarm(&["export", f.run_dir.to_str().unwrap(), "--csv", "--out", out.to_str().unwrap()]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let n = f.prep.scenario.robots;
    let files: Vec<_> =
        std::fs::read_dir(&out).unwrap().map(|e| e.unwrap().file_name().into_string().unwrap()).collect();
    assert_eq!(files.len(), 1 + 3 * n, "{files:?}");

    let truth = std::fs::read_to_string(out.join("world_truth.csv")).unwrap();
    let mut lines = truth.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(
        header,
        [
            "log_time_ns",
            "header.seq",
            "header.sample_time_ns",
            "header.publish_time_ns",
            "header.source",
            "count",
            "robots.index",
            "robots.p_x",
            "robots.p_y",
            "robots.v_x",
            "robots.v_y",
            "robots.a_x",
            "robots.a_y",
            "robots.drift_x",
            "robots.drift_y",
            "robots.active"
        ]
    );
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), f.rec.truth.len() * n, "one row per robot per truth sample");
    // the last row is the last robot of the final state, values exact
    let last = rows.last().unwrap();
    let t = f.rec.truth.last().unwrap();
    let r = t.robots.last().unwrap();
    assert_eq!(last[2].parse::<u64>().unwrap(), t.header.sample_time_ns);
    assert_eq!(last[6], (n - 1).to_string());
    assert_eq!(last[7].parse::<f64>().unwrap(), r.p[0]);
    assert_eq!(last[14].parse::<f64>().unwrap(), r.drift[1]);
    // the log time is the run's wall-clock start + the sample time: the same offset on every row
    let start = |row: &Vec<&str>| row[0].parse::<u64>().unwrap() - row[2].parse::<u64>().unwrap();
    let first_row = &rows[0];
    assert!(start(first_row) > 1_600_000_000_000_000_000, "log time is Unix ns: {first_row:?}");
    assert!(rows.iter().all(|row| start(row) == start(first_row)), "log time - sample time varies");

    let cmd = std::fs::read_to_string(out.join("robot_2_command.csv")).unwrap();
    let header = cmd.lines().next().unwrap();
    assert!(cmd.starts_with("log_time_ns,header.seq,"), "{}", cmd.lines().next().unwrap());
    for col in ["header.seq", "a_c_x", "v_c_y", "odom_seq", "nbr_publish_time_ns", "compute_ns", "flags"] {
        assert!(header.split(',').any(|c| c == col), "command CSV lacks {col}: {header}");
    }
    assert!(!header.contains("pad"));
    assert_eq!(cmd.lines().count() - 1, f.rec.commands[2].len());
    let nb = std::fs::read_to_string(out.join("robot_0_neighbors.csv")).unwrap();
    assert!(nb.lines().next().unwrap().ends_with("truncated,rel.index,rel.p_x,rel.p_y,rel.v_x,rel.v_y"));
    let expect: usize = f.rec.neighbors[0].iter().map(|m| (m.count as usize).max(1)).sum();
    assert_eq!(nb.lines().count() - 1, expect);
}

fn non_white_fraction(png_path: &Path) -> (u32, u32, f64) {
    let dec = png::Decoder::new(std::fs::File::open(png_path).unwrap());
    let mut reader = dec.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    let px = info.color_type.samples();
    let data = &buf[..info.buffer_size()];
    let non_white = data.chunks(px).filter(|p| p.iter().take(3).any(|&c| c < 240)).count();
    (info.width, info.height, non_white as f64 / (info.width * info.height) as f64)
}

#[test]
fn plots_are_drawn_from_the_recording() {
    let f = lockstep();
    let out = f.run_dir.join("plots-test");
    let r = swarm(&["plot", f.run_dir.to_str().unwrap(), "--out", out.to_str().unwrap(), "--snapshots", "1,3.5,6.5"]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    for name in ["snapshots", "dt_all", "drift", "latency"] {
        let png = out.join(format!("{name}.png"));
        let (w, h, ink) = non_white_fraction(&png);
        assert!(w >= 800 && h >= 400, "{name}.png is {w}×{h}");
        assert!(ink > 0.01 && ink < 0.9, "{name}.png: {:.1} % non-white pixels", ink * 100.0);
        let svg = std::fs::read_to_string(out.join(format!("{name}.svg"))).unwrap();
        assert!(svg.starts_with("<svg"), "{name}.svg");
        assert!(svg.matches("<polyline").count() + svg.matches("<path").count() >= 2, "{name}.svg draws no lines");
        assert!(svg.contains("<text"), "{name}.svg has no text");
    }
    let snap = std::fs::read_to_string(out.join("snapshots.svg")).unwrap();
    assert!(snap.contains("t = 3.50 s"), "snapshot captions");
    // one safety circle per robot per panel, as a filled polygon
    assert!(snap.matches("<polygon").count() >= 3 * f.prep.scenario.robots);
}

#[test]
fn compare_plot_draws_both_controllers() {
    let dir = support::run_dir("compare-plot");
    let r = swarm(&["compare", "--seeds", "1", "--duration", "7", "--plot", dir.to_str().unwrap()]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let (_, _, ink) = non_white_fraction(&dir.join("compare_dt_all.png"));
    assert!(ink > 0.01);
    let svg = std::fs::read_to_string(dir.join("compare_dt_all.svg")).unwrap();
    assert!(svg.contains("original") && svg.contains("robust"));
}

#[test]
fn realtime_recording_accounts_for_every_sample() {
    let mut sc = Scenario::paper_sim();
    sc.duration_s = 2.0;
    let prep = sc.prepare().unwrap();
    let o = opts(Stepping::Realtime, "rec-rt");
    let out = swarm_launch::run(&prep, &o, &NO_STOP).unwrap_or_else(|e| panic!("{e}"));
    assert_clean(&o.domain);
    let rec = Recording::read(&out.run_dir.join(RECORD_FILE), |_, _| {}).unwrap();
    let st = stats(&out.run_dir);
    let lost = |kind: &str| proc_stat(&st, "recorder", &format!("/node/{kind}/lost"));
    // whatever the load: recorded + counted as lost = published, in order
    let world_published = proc_stat(&st, "world", "published");
    let truth = rec.truth.len() as f64 + lost("truth");
    let odom: f64 = rec.odometry.iter().map(|v| v.len() as f64).sum::<f64>() + lost("odometry");
    assert_eq!(truth + odom, world_published);
    assert_eq!(rec.truth.last().unwrap().header.sample_time_ns, sc.total_steps() * sc.timing.dt_ns());
    assert!(rec.truth.windows(2).all(|w| w[0].header.seq < w[1].header.seq));
    let nbrs: f64 = rec.neighbors.iter().map(|v| v.len() as f64).sum::<f64>() + lost("neighbors");
    assert_eq!(nbrs, proc_stat(&st, "relative_sensor", "published"));
    for i in 0..sc.robots {
        let c = rec.commands[i].len() as f64;
        assert!(c > 0.0);
        assert!(rec.commands[i].windows(2).all(|w| w[0].header.seq < w[1].header.seq));
        let published = proc_stat(&st, &format!("robot_agent-{i}"), "published");
        assert!(c <= published && c + lost("command") >= published, "robot {i}: {c} recorded of {published}");
    }
}

#[test]
fn no_record_leaves_no_recording_and_plot_says_why() {
    let mut sc = Scenario::paper_sim();
    sc.duration_s = 0.5;
    let prep = sc.prepare().unwrap();
    let mut o = opts(Stepping::Lockstep, "norec");
    o.record = false;
    let out = swarm_launch::run(&prep, &o, &NO_STOP).unwrap_or_else(|e| panic!("{e}"));
    assert!(!out.run_dir.join(RECORD_FILE).exists());
    assert_clean(&o.domain);
    let r = swarm(&["plot", out.run_dir.to_str().unwrap()]);
    assert!(!r.status.success());
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(err.contains("record.mcap") && err.contains("--no-record"), "{err}");
    assert!(!err.contains("panicked"));
    let r = swarm(&["export", out.run_dir.to_str().unwrap(), "--csv"]);
    assert!(!r.status.success() && String::from_utf8_lossy(&r.stderr).contains("no recording"));
    let r = swarm(&["export", out.run_dir.to_str().unwrap()]);
    assert!(!r.status.success() && String::from_utf8_lossy(&r.stderr).contains("--csv"));
}
