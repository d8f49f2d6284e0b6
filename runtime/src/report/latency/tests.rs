use super::*;
use crate::wire::msg::Header;

#[test]
fn figures_are_ordered_and_exact_enough() {
    let mut h = Histogram::new();
    for v in 1..=10_000u64 {
        h.record_ns(v * 1000); // 1 µs … 10 ms
    }
    let f = h.figures();
    assert_eq!(f.count, 10_000);
    assert!(f.p50_us <= f.p90_us && f.p90_us <= f.p99_us && f.p99_us <= f.p999_us && f.p999_us <= f.max_us);
    let close = |a: f64, b: f64| (a - b).abs() <= b * 1e-3 + 1e-3;
    assert!(close(f.p50_us, 5000.0), "{}", f.p50_us);
    assert!(close(f.p99_us, 9900.0), "{}", f.p99_us);
    assert!(close(f.max_us, 10_000.0), "{}", f.max_us);
    // beyond the pre-sized range it grows
    h.record_ns(60_000_000_000);
    assert!(close(h.figures().max_us, 60e6), "{}", h.figures().max_us);
}

#[test]
fn empty_histogram_reports_zeros() {
    let f = Histogram::new().figures();
    assert_eq!((f.count, f.p50_us, f.max_us), (0, 0.0, 0.0));
}

#[test]
fn encode_decode_merge_roundtrip() {
    let (mut a, mut b) = (Histogram::new(), Histogram::new());
    for v in [0, 5, 1_000, 123_456, 20_000_000] {
        a.record_ns(v);
        b.record_ns(v + 7);
    }
    let a2 = Histogram::decode(&a.encode()).unwrap();
    assert_eq!(a2.figures(), a.figures());
    a.merge(&b);
    assert_eq!(a.count(), 10);
    assert!(Histogram::decode("not base64!").is_err());
    assert!(Histogram::decode("AAAA").is_err());
}

fn cmd(odom_sample: u64, nbr_sample: u64, odom_pub: u64, nbr_pub: u64, pub_ns: u64) -> Command {
    Command {
        header: Header { publish_time_ns: pub_ns, sample_time_ns: odom_sample, ..Default::default() },
        odom_sample_time_ns: odom_sample,
        nbr_sample_time_ns: nbr_sample,
        odom_publish_time_ns: odom_pub,
        nbr_publish_time_ns: nbr_pub,
        compute_ns: 7,
        ..Default::default()
    }
}

#[test]
fn command_latencies_follow_the_definitions() {
    let mut clock = StepClock::new(1_000_000);
    clock.note(20, 5_000);
    clock.note(21, 6_000);
    // odometry of step 21, neighbours of step 20: the state is step 20's
    let c = cmd(21_000_000, 20_000_000, 6_010, 5_300, 6_500);
    let wall = clock.state_wall_of(&c);
    assert_eq!(wall, 5_000);
    let l = CommandLatency::of(&c, wall, 7_000);
    assert_eq!(l.sensor_to_command_ns, 6_500 - 6_010);
    assert_eq!(l.command_to_actuation_ns, 500);
    assert_eq!(l.end_to_end_ns, 2_000);
    assert_eq!(l.compute_ns, 7);
    assert!(l.end_to_end_ns >= l.sensor_to_command_ns + l.command_to_actuation_ns);
    // unknown step: falls back to the odometry publish time
    let old = cmd(3_000_000, 3_000_000, 100, 150, 200);
    assert_eq!(clock.state_wall_of(&old), 100);
    // the ring forgets steps a window ago
    clock.note(20 + StepClock::WINDOW as u64, 9_000);
    assert_eq!(clock.wall_of(20_000_000), None);
}

#[test]
fn actuation_log_counts_and_writes_rows() {
    let dir = std::env::temp_dir().join(format!("swarm-latency-unit-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let csv = dir.join("applied_commands.csv");
    let mut log = ActuationLog::new(2, 1_000_000, Some(&csv)).unwrap();
    // realtime: the states describe their grid instants, published a little after
    log.step_published(0, 1_000, 1_040);
    log.applied(1, &cmd(0, 0, 1_010, 1_050, 1_200), 0, 1_200);
    log.applied(1, &cmd(0, 0, 1_010, 1_050, 1_300), 0, 1_300);
    assert_eq!(log.histograms(1)[3].count(), 0, "no state reflects them yet");
    log.step_published(1, 1_001_000, 1_001_030);
    log.step_published(2, 2_001_000, 2_001_100);
    // a command of step 2, complete at the end of the run (no reflecting state went out)
    log.applied(0, &cmd(1_000_000, 1_000_000, 1_001_100, 1_001_200, 2_050_000), 2, 2_050_000);
    assert_eq!(log.applied_counts(), &[1, 2]);
    assert_eq!(log.histograms(1)[3].count(), 2);
    let mut out = ProcessLatency::new("world", &Histogram::new(), 0);
    log.finish(&mut out, 3_000_000).unwrap();
    out.write(&dir).unwrap();
    let text = std::fs::read_to_string(&csv).unwrap();
    assert_eq!(text.lines().count(), 4);
    assert_eq!(text.lines().next().unwrap(), APPLIED_HEADER);
    let row: Vec<&str> = text.lines().nth(1).unwrap().split(',').collect();
    assert_eq!(row.len(), APPLIED_HEADER.split(',').count());
    // robot 1: state at 1000, acting at 1200 in step 0 (grid 1000); state 1 out at 1_001_030
    assert_eq!(row[..3], ["1", "0", "0"]);
    assert_eq!(row[row.len() - 6..], ["0", "200", "1000", "1001030", "1000030", "1200"]);
    let last: Vec<&str> = text.lines().nth(3).unwrap().split(',').collect();
    assert_eq!(last[last.len() - 6..], ["0", "1049000", "2001000", "3000000", "1999000", "2050000"]);
    let r = build_report(&dir, 2).unwrap();
    assert_eq!(r.end_to_end.count, 3);
    assert_eq!(r.end_to_state.count, 3);
    assert_eq!(r.robots[0].end_to_end.count, 1);
    assert_eq!(r.robots[1].compute.count, 2);
    assert_eq!(r.deadline_misses["world"], 0);
    let v = serde_json::to_value(&r).unwrap();
    let keys: Vec<_> = v.as_object().unwrap().keys().cloned().collect();
    let mut want: Vec<_> = REPORT_KEYS.iter().map(|s| s.to_string()).collect();
    want.sort();
    assert_eq!(keys, want);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn wake_jitter_counts_late_wakes() {
    let mut w = WakeJitter::new(1_000);
    assert_eq!(w.woke(100, 150), 50);
    w.woke(100, 1_200);
    w.woke(500, 400); // clock skew never goes negative
    assert_eq!((w.hist.count(), w.misses), (3, 1));
}

#[test]
fn a_publish_instant_is_bounded_by_causality() {
    let c = |p| cmd(0, 0, 1_010, 1_050, p);
    assert_eq!(causal_publish_ns(&c(1_200), 1_300), 1_200, "inside: unchanged");
    assert_eq!(causal_publish_ns(&c(1_040), 1_300), 1_050, "not before its newest input");
    assert_eq!(causal_publish_ns(&c(1_400), 1_300), 1_300, "not after it acted");
    assert_eq!(causal_publish_ns(&c(0), 1_000), 1_000, "acting before its input: the actuation wins");
}

/// Robot 1's commands come from another host: the bridge converted their publish stamps with its
/// estimate (30 ns off, 40 ns uncertainty) before the world saw them. The world's figures are
/// final (the report recomputes nothing); stamps outside causality are bounded, counted, and
/// those beyond the uncertainty called inconsistent; per command end_to_end ≥ sensor_to_command
/// + command_to_actuation.
#[test]
fn remote_stamps_converted_on_import_are_checked_against_causality() {
    let dir = std::env::temp_dir().join(format!("swarm-latency-clocks-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let csv = dir.join("applied_commands.csv");
    let mut log = ActuationLog::new(2, 1_000_000, Some(&csv)).unwrap();
    log.step_published(0, 1_000, 1_040);
    log.applied(0, &cmd(0, 0, 1_010, 1_050, 1_200), 0, 1_300);
    // published at 1_250 of this host's clock, converted 30 ns early
    log.applied(1, &cmd(0, 0, 1_010, 1_050, 1_220), 0, 1_400);
    // converted 10 ns before its input (within the uncertainty), and 100 ns after it acted
    log.applied(1, &cmd(0, 0, 1_010, 1_050, 1_040), 0, 1_500);
    log.applied(1, &cmd(0, 0, 1_010, 1_050, 1_700), 0, 1_600);
    log.step_published(1, 1_001_000, 1_001_030);
    let mut out = ProcessLatency::new("world", &Histogram::new(), 0);
    log.finish(&mut out, 2_000_000).unwrap();
    out.write(&dir).unwrap();
    let before = build_report(&dir, 2).unwrap();
    assert!(before.clocks.is_empty(), "no clocks.json: a run on one host");
    let clock =
        HostClock { host: "b".into(), robots: vec![1], offset_ns: 1_000_000_030, uncertainty_ns: 40, samples: 3 };
    write_clocks(&dir, std::slice::from_ref(&clock)).unwrap();
    assert_eq!(read_clocks(&dir).unwrap(), vec![clock.clone()]);
    let r = build_report(&dir, 2).unwrap();
    assert_eq!(r.robots, before.robots, "the world's figures are final");
    let ns = |f: &Figures| (f.max_us * 1e3).round() as u64;
    assert_eq!(ns(&r.robots[1].sensor_to_command), 1_600 - 1_050);
    assert_eq!(ns(&r.robots[1].command_to_actuation), 1_500 - 1_050, "the bounded one: from its input on");
    let c = &r.clocks[0];
    assert_eq!((c.host.as_str(), c.uncertainty_ns, c.commands, c.bounded, c.inconsistent), ("b", 40, 3, 2, 1));
    assert_eq!(c.figures, CROSSING_KINDS);
    let text = std::fs::read_to_string(&csv).unwrap();
    let cols: Vec<&str> = APPLIED_HEADER.split(',').collect();
    let at = |name: &str| cols.iter().position(|c| *c == name).unwrap();
    for line in text.lines().skip(1) {
        let v: Vec<u64> = line.split(',').map(|x| x.parse().unwrap()).collect();
        let (s2c, c2a, e2e) = (v[at("sensor_to_command_ns")], v[at("command_to_actuation_ns")], v[at("end_to_end_ns")]);
        assert!(e2e >= s2c + c2a, "{line}");
    }
    std::fs::write(dir.join(CLOCKS_FILE), "{").unwrap();
    assert!(build_report(&dir, 2).unwrap_err().to_string().contains("not a list of host clocks"));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_command_naming_no_input_is_counted_without_figures() {
    let mut log = ActuationLog::new(1, 1_000_000, None).unwrap();
    log.step_published(0, 1_000, 1_040);
    // a hold before the agent's first odometry: no input sample, nothing to measure from
    assert_eq!(log.applied(0, &cmd(0, 0, 0, 0, 60_000_000), 0, 60_000_100), None);
    assert!(log.applied(0, &cmd(0, 0, 1_010, 1_050, 1_200), 0, 1_300).is_some());
    assert_eq!((log.applied_counts(), log.without_inputs()), (&[2][..], 1));
    assert_eq!(log.histograms(0)[2].count(), 1, "only the command with inputs has an end_to_end");
}

/// `applied_commands.csv` read with the csv crate: columns found by name, a last row cut short
/// (no final line break: a killed world) left out, any other bad row refused naming the file,
/// the line and the column.
#[test]
fn applied_commands_rows_are_read_by_name_and_a_bad_row_is_named() {
    let dir = std::env::temp_dir().join(format!("swarm-latency-applied-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let cols: Vec<&str> = APPLIED_HEADER.split(',').collect();
    let row = |robot: u64, stamp: u64, applied: u64| {
        let v: Vec<String> = cols
            .iter()
            .map(|c| match *c {
                "robot" => robot.to_string(),
                "command_stamp_ns" => stamp.to_string(),
                "odom_publish_ns" => "100".into(),
                "nbr_publish_ns" => "150".into(),
                "applied_ns" => applied.to_string(),
                _ => "7".into(),
            })
            .collect();
        v.join(",")
    };
    let read = |text: &str| {
        std::fs::write(dir.join("applied_commands.csv"), text).unwrap();
        super::clocks::read_applied(&dir)
    };
    let want =
        |robot, stamp_ns, applied_ns| super::clocks::AppliedRow { robot, stamp_ns, newest_input_ns: 150, applied_ns };
    let (a, b) = (row(1, 200, 300), row(0, 210, 320));
    let whole = format!("{APPLIED_HEADER}\n{a}\n{b}\n");
    assert_eq!(read(&whole).unwrap(), vec![want(1, 200, 300), want(0, 210, 320)]);
    // cut inside its last row (even inside a number that still parses): that row is left out
    let cut = &whole[..whole.len() - 3];
    assert_eq!(read(cut).unwrap(), vec![want(1, 200, 300)]);
    assert_eq!(read("").unwrap(), vec![], "killed before the header");
    assert_eq!(read(&APPLIED_HEADER[..30]).unwrap(), vec![], "killed inside the header");
    // the columns are found by their names, in any order
    let mut rev: Vec<&str> = cols.clone();
    rev.reverse();
    let a_rev: Vec<String> = a.split(',').rev().map(str::to_string).collect();
    assert_eq!(read(&format!("{}\n{}\n", rev.join(","), a_rev.join(","))).unwrap(), vec![want(1, 200, 300)]);
    let path = dir.join("applied_commands.csv").display().to_string();
    let err = |text: &str| read(text).unwrap_err().to_string();
    let e = err(&format!("{APPLIED_HEADER}\n{a}\n{}\n{b}\n", row(2, 5, 6).replace(",6,", ",x,")));
    assert!(e.starts_with(&format!("{path} line 3: column `applied_ns` is \"x\", not a whole number")), "{e}");
    let e = err(&format!("{APPLIED_HEADER}\n1,2,3\n{b}\n"));
    assert_eq!(e, format!("{path} line 2: 3 columns where the header has {}", cols.len()));
    let e = err(&format!("{}\n{a}\n", APPLIED_HEADER.replace("applied_ns", "acted_ns")));
    assert!(e.starts_with(&format!("{path} line 1: its header has no column `applied_ns`")), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}
