//! `--verbose`: the new lines of every child's log (`<run dir>/logs/<name>.log`, the child's
//! stderr), each with the process name.

use std::collections::BTreeMap;
use std::io::{Read, Seek, SeekFrom};
use std::path::PathBuf;

/// Follows the log files of a run directory.
#[derive(Debug)]
pub struct LogTail {
    dir: PathBuf,
    /// Bytes consumed and the unfinished last line, per file name.
    files: BTreeMap<String, (u64, String)>,
}

impl LogTail {
    pub fn new(dir: PathBuf) -> Self {
        LogTail { dir, files: BTreeMap::new() }
    }

    /// The complete lines written since the last call, as (process name, line).
    pub fn fresh(&mut self) -> Vec<(String, String)> {
        let mut out = Vec::new();
        let Ok(rd) = std::fs::read_dir(&self.dir) else { return out };
        let mut names: Vec<String> = rd
            .flatten()
            .filter_map(|e| e.file_name().to_str().and_then(|n| n.strip_suffix(".log")).map(str::to_string))
            .collect();
        names.sort();
        for name in names {
            let path = self.dir.join(format!("{name}.log"));
            let (pos, partial) = self.files.entry(name.clone()).or_default();
            let Ok(mut f) = std::fs::File::open(&path) else { continue };
            let len = f.metadata().map(|m| m.len()).unwrap_or(0);
            if len < *pos {
                // truncated (a new run in the same directory): from the start
                *pos = 0;
                partial.clear();
            }
            let mut buf = String::new();
            if f.seek(SeekFrom::Start(*pos)).is_err() || f.read_to_string(&mut buf).is_err() {
                continue;
            }
            *pos += buf.len() as u64;
            partial.push_str(&buf);
            while let Some(nl) = partial.find('\n') {
                let line: String = partial.drain(..=nl).collect();
                out.push((name.clone(), line.trim_end().to_string()));
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn new_complete_lines_once_with_their_process() {
        let dir = std::env::temp_dir().join(format!("swarm-logtail-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("world.log"), "one\ntw").unwrap();
        let mut t = LogTail::new(dir.clone());
        assert_eq!(t.fresh(), [("world".to_string(), "one".to_string())]);
        use std::io::Write;
        std::fs::OpenOptions::new().append(true).open(dir.join("world.log")).unwrap().write_all(b"o\n").unwrap();
        assert_eq!(t.fresh(), [("world".to_string(), "two".to_string())]);
        assert!(t.fresh().is_empty());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
