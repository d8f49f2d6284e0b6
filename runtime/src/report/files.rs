//! Atomic file writes, and a background writer for realtime loops.

use serde::Serialize;

/// Writes `bytes` to `path` atomically (a new temporary file in the same directory, `tempfile`'s,
/// then renamed over `path`: [`tempfile::NamedTempFile::persist`]):
/// a reader never sees a half-written file, even if the writer is killed. Creates the parent.
/// On any error (a full disk: `ENOSPC`) the temporary file is removed and `path` is unchanged.
pub fn write_atomic(path: &std::path::Path, bytes: &[u8]) -> std::io::Result<()> {
    use std::io::Write;
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => {
            std::fs::create_dir_all(d)?;
            d
        }
        _ => std::path::Path::new("."),
    };
    let mut b = tempfile::Builder::new();
    // the mode std::fs::write gives (0666 less the umask), not tempfile's private 0600
    #[cfg(unix)]
    b.permissions(std::os::unix::fs::PermissionsExt::from_mode(0o666));
    // tempfile wraps its errors with the path (no raw OS error left, the kind kept); the write
    // goes to the plain file, so a full disk stays `ENOSPC` for the callers that fall back on it
    let mut tmp = b.tempfile_in(dir).map_err(os_error)?;
    tmp.as_file_mut().write_all(bytes)?;
    tmp.persist(path).map(drop).map_err(|e| e.error)
}

/// The OS error inside one of tempfile's path-annotated errors (`ENOSPC` stays `ENOSPC`, with
/// its usual message), else the error as it is.
fn os_error(e: std::io::Error) -> std::io::Error {
    let code = e.get_ref().and_then(|inner| inner.source()).and_then(|s| s.downcast_ref::<std::io::Error>());
    match code.and_then(std::io::Error::raw_os_error) {
        Some(code) => std::io::Error::from_raw_os_error(code),
        None => e,
    }
}

/// Writes files on a background thread, so a realtime loop can save snapshots without blocking
/// on the file system. Each write is atomic ([`write_atomic`]); of several writes to one path
/// queued meanwhile only the newest is written. The caller serialises into a buffer kept per
/// path, and the buffers only change hands between the threads, so in the steady state nothing
/// is allocated on one thread and freed on the other (which makes glibc's per-thread caches
/// grow the resident memory of a long run).
pub struct FileWriter {
    shared: std::sync::Arc<(std::sync::Mutex<WriterSlots>, std::sync::Condvar)>,
    thread: Option<std::thread::JoinHandle<()>>,
}

#[derive(Default)]
struct WriterSlots {
    slots: Vec<(std::path::PathBuf, Vec<u8>, bool)>,
    closed: bool,
}

impl FileWriter {
    /// Starts the writer thread.
    pub fn spawn() -> Self {
        let shared = std::sync::Arc::new((std::sync::Mutex::new(WriterSlots::default()), std::sync::Condvar::new()));
        let theirs = shared.clone();
        let thread = std::thread::Builder::new()
            .name("file-writer".into())
            .spawn(move || {
                let (lock, cv) = &*theirs;
                let mut local: Vec<u8> = Vec::new();
                let mut path = std::path::PathBuf::new();
                loop {
                    {
                        let Ok(mut g) = lock.lock() else { return };
                        loop {
                            if let Some(slot) = g.slots.iter_mut().find(|s| s.2) {
                                std::mem::swap(&mut slot.1, &mut local);
                                slot.2 = false;
                                path.clone_from(&slot.0);
                                break;
                            }
                            if g.closed {
                                return;
                            }
                            g = match cv.wait(g) {
                                Ok(g) => g,
                                Err(_) => return,
                            };
                        }
                    }
                    if let Err(e) = write_atomic(&path, &local) {
                        // stderr may be a log file on the same full disk: never panic on it
                        use std::io::Write;
                        let _ = writeln!(std::io::stderr(), "warning: cannot write {}: {e}", path.display());
                    }
                }
            })
            .ok();
        Self { shared, thread }
    }

    /// Queues `value` as pretty JSON for `path` (serialised now, written in the background).
    pub fn write_json<T: Serialize>(&self, path: &std::path::Path, value: &T) {
        let (lock, cv) = &*self.shared;
        let Ok(mut g) = lock.lock() else { return };
        let k = match g.slots.iter().position(|s| s.0 == path) {
            Some(k) => k,
            None => {
                g.slots.push((path.to_path_buf(), Vec::new(), false));
                g.slots.len() - 1
            }
        };
        let slot = &mut g.slots[k];
        slot.1.clear();
        if serde_json::to_writer_pretty(&mut slot.1, value).is_ok() {
            slot.2 = true;
            cv.notify_one();
        }
    }

    /// Waits until everything queued is written.
    pub fn finish(mut self) {
        {
            let (lock, cv) = &*self.shared;
            if let Ok(mut g) = lock.lock() {
                g.closed = true;
            }
            cv.notify_one();
        }
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn atomic_write_replaces_the_file() {
        let d = std::env::temp_dir().join(format!("swarm-atomic-{}", std::process::id()));
        let f = d.join("sub").join("x.json");
        write_atomic(&f, b"one").unwrap();
        write_atomic(&f, b"two").unwrap();
        assert_eq!(std::fs::read(&f).unwrap(), b"two");
        assert_eq!(std::fs::read_dir(f.parent().unwrap()).unwrap().count(), 1, "no temporary file left");
        let w = FileWriter::spawn();
        for k in 0..100 {
            w.write_json(&f, &k);
        }
        w.finish();
        assert_eq!(std::fs::read(&f).unwrap(), b"99");
        std::fs::remove_dir_all(&d).unwrap();
    }
}
