//! `swarm export RUN_DIR --csv`: one plain CSV per recorded channel, written by the `csv` crate.
//!
//! Every message is decoded through its channel's `ros1msg` definition (the path a foreign reader
//! takes). The first column is `log_time_ns`, the message's MCAP log time (Unix ns: the run's
//! wall-clock start + its sample time, the time Foxglove's timeline shows); then the primitive
//! fields in order, nested fields joined with `.`
//! (`header.seq`), 2-vectors split into `_x`/`_y`, padding (`pad`) left out. A message with an array of
//! nested messages (truth's robots, neighbours' table) gives one row per valid element, with
//! `<array>.index` and the element's fields after the message's own columns (a message whose
//! array is empty gives one row with those cells empty). File names: the topic without `swarm/`,
//! `/` → `_` (`world_truth.csv`, `robot_0_odometry.csv`).

use std::collections::BTreeMap;
use std::fs::File;
use std::path::{Path, PathBuf};

use swarm_runtime::wire::schema::{Flat, Value};

use crate::ExportError;
use crate::{for_each_flat, read_file};
use swarm_runtime::report::FileError;

/// CSV file name of a topic.
pub fn csv_name(topic: &str) -> String {
    format!("{}.csv", topic.trim_start_matches("swarm/").replace('/', "_"))
}

fn io(p: &Path) -> impl Fn(csv::Error) -> FileError + '_ {
    move |e| FileError::each("writing", p)(std::io::Error::other(e))
}

/// The first column: the message's MCAP log time.
pub const LOG_TIME_COLUMN: &str = "log_time_ns";

fn keep(name: &str) -> bool {
    !(name == "pad" || name.ends_with(".pad"))
}

struct Sheet {
    out: csv::Writer<File>,
    path: PathBuf,
    rows: u64,
    columns: usize,
}

fn header(flat: &Flat) -> Vec<String> {
    let mut cols = vec![LOG_TIME_COLUMN.to_string()];
    cols.extend(flat.scalars.iter().map(|(k, _)| k.clone()).filter(|k| keep(k)));
    if let Some(a) = &flat.array {
        cols.push(format!("{a}.index"));
        // element columns come from the definition, so they exist even if this message has none
        let elem = flat.element_columns.iter().filter(|k| keep(k)).map(|k| format!("{a}.{k}"));
        cols.extend(elem);
    }
    cols
}

fn write_row(
    w: &mut csv::Writer<File>,
    log_time: u64,
    scalars: &[&Value],
    index: Option<usize>,
    elem: &[(String, Value)],
    width: usize,
) -> csv::Result<()> {
    let mut cells: Vec<String> =
        std::iter::once(log_time.to_string()).chain(scalars.iter().map(|v| v.to_string())).collect();
    if width > cells.len() {
        cells.push(index.map(|i| i.to_string()).unwrap_or_default());
        cells.extend(elem.iter().filter(|(k, _)| keep(k)).map(|(_, v)| v.to_string()));
        cells.resize(width, String::new());
    }
    w.write_record(&cells)
}

/// Writes one CSV per channel of `RUN_DIR/record.mcap` into `out` (created). Returns the files
/// written with their data rows, in topic order.
pub fn export_csv(
    run_dir: &Path,
    out: &Path,
    mut progress: impl FnMut(u64),
) -> Result<Vec<(PathBuf, u64)>, ExportError> {
    let path = run_dir.join(crate::RECORD_FILE);
    if !path.is_file() {
        return Err(ExportError::NoRecording { run_dir: run_dir.to_path_buf(), path });
    }
    let buf = read_file(&path)?;
    std::fs::create_dir_all(out).map_err(FileError::to("cannot create", out))?;
    let mut sheets: BTreeMap<String, Sheet> = BTreeMap::new();
    let mut n = 0u64;
    for_each_flat(&buf, |topic, log_time, flat| {
        if !sheets.contains_key(topic) {
            let p = out.join(csv_name(topic));
            let f = File::create(&p).map_err(FileError::to("cannot create", &p))?;
            let mut w = csv::Writer::from_writer(f);
            let cols = header(flat);
            w.write_record(&cols).map_err(io(&p))?;
            sheets.insert(topic.to_string(), Sheet { out: w, path: p, rows: 0, columns: cols.len() });
        }
        let sheet = sheets.get_mut(topic).expect("inserted");
        let scalars: Vec<&Value> = flat.scalars.iter().filter(|(k, _)| keep(k)).map(|(_, v)| v).collect();
        let p = sheet.path.clone();
        if flat.array.is_some() && !flat.rows.is_empty() {
            for (i, row) in flat.rows.iter().enumerate() {
                write_row(&mut sheet.out, log_time, &scalars, Some(i), row, sheet.columns).map_err(io(&p))?;
                sheet.rows += 1;
            }
        } else {
            write_row(&mut sheet.out, log_time, &scalars, None, &[], sheet.columns).map_err(io(&p))?;
            sheet.rows += 1;
        }
        n += 1;
        if n.is_multiple_of(10_000) {
            progress(n);
        }
        Ok(())
    })?;
    progress(n);
    let mut done = Vec::new();
    for (_, mut s) in sheets {
        s.out.flush().map_err(FileError::to("writing", &s.path))?;
        done.push((s.path, s.rows));
    }
    Ok(done)
}
