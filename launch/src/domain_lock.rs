//! One run per domain: the launcher takes an exclusive lock ([`File::try_lock`], flock(2) on
//! Linux) on the domain's lock file
//! (`/dev/shm/iox2/swarm_<domain>.lock`, beside the domain's iceoryx2 root) before it creates
//! anything, and holds it to the end. A second `swarm run` in the domain — started at the same
//! instant or later — is refused at once, naming the holder.
//!
//! The file records the holder (pid, run directory). A launcher that ends removes it; one that
//! was killed leaves it behind, and the kernel drops its lock: the next run in the domain takes
//! the lock, finds the record, and marks that run's `run.json` `abandoned` if it still says
//! `starting` or `running`.

use std::fs::File;
use std::io::{Read, Seek, Write};
use std::os::unix::fs::{MetadataExt, OpenOptionsExt};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::{LaunchError, RunRecord};
use swarm_runtime::report::FileError;

/// The status a run whose launcher died gets in `run.json`.
pub const ABANDONED: &str = "abandoned";

/// Who holds a domain (the lock file's content).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Holder {
    pub pid: u32,
    /// The holder's run directory (absolute).
    pub run_dir: PathBuf,
}

/// The lock of one domain, held until dropped (which removes the file).
#[derive(Debug)]
pub struct DomainLock {
    file: File,
    path: PathBuf,
}

/// The lock file of `domain`.
pub fn lock_path(domain: &str) -> PathBuf {
    let root = swarm_runtime::ipc::domain_root(domain);
    let dir = root.parent().map(Path::to_path_buf).unwrap_or_else(std::env::temp_dir);
    dir.join(format!("swarm_{domain}.lock"))
}

impl DomainLock {
    /// Takes `domain`'s lock for the run in `run_dir`, or refuses ([`LaunchError::DomainLocked`])
    /// when another launcher holds it. Returns the lock and the record a dead holder left (if any).
    pub fn take(domain: &str, run_dir: &Path) -> Result<(Self, Option<Holder>), LaunchError> {
        let path = lock_path(domain);
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(FileError::to("cannot create", dir))?;
        }
        loop {
            let file = std::fs::OpenOptions::new()
                .read(true)
                .write(true)
                .create(true)
                .truncate(false)
                .mode(0o600)
                .open(&path)
                .map_err(FileError::to("cannot open", &path))?;
            match file.try_lock() {
                Ok(()) => {}
                Err(std::fs::TryLockError::WouldBlock) => {
                    let holder = wait_for_holder(&file);
                    return Err(LaunchError::DomainLocked { domain: domain.to_string(), lock: path, holder });
                }
                Err(std::fs::TryLockError::Error(e)) => return Err(FileError::to("cannot lock", &path)(e).into()),
            }
            // the holder before us may have removed the file between our open and our lock:
            // then we locked a file nobody else will see; start again on the path's file
            let same = std::fs::metadata(&path).ok().zip(file.metadata().ok()).is_some_and(|(a, b)| a.ino() == b.ino());
            if !same {
                continue;
            }
            let mut lock = DomainLock { file, path };
            let dead = read_holder(&mut &lock.file);
            let me =
                Holder { pid: std::process::id(), run_dir: std::path::absolute(run_dir).unwrap_or(run_dir.into()) };
            lock.write(&me)?;
            return Ok((lock, dead));
        }
    }

    fn write(&mut self, h: &Holder) -> Result<(), LaunchError> {
        let text = serde_json::to_vec(h).expect("holder serialises");
        let f = &mut self.file;
        let r = f.set_len(0).and_then(|()| f.rewind()).and_then(|()| f.write_all(&text));
        r.map_err(FileError::to("cannot write", &self.path))?;
        Ok(())
    }
}

impl Drop for DomainLock {
    /// Removes the file while still holding the lock (a launcher waiting on it then starts over
    /// on a new file), then unlocks by closing it.
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

/// The holder's record of a lock another launcher holds: it writes it just after it took the
/// lock, so an empty (or half-written) file is read again, for at most [`HOLDER_WAIT`].
fn wait_for_holder(file: &std::fs::File) -> Option<Holder> {
    let began = std::time::Instant::now();
    loop {
        let mut f = file;
        let read = f.rewind().ok().and_then(|()| read_holder(f));
        if read.is_some() || began.elapsed() >= HOLDER_WAIT {
            return read;
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
}

/// How long a refused launcher waits for the holder's record to name it.
const HOLDER_WAIT: std::time::Duration = std::time::Duration::from_millis(500);

fn read_holder(mut f: impl Read) -> Option<Holder> {
    let mut text = String::new();
    f.read_to_string(&mut text).ok()?;
    serde_json::from_str(&text).ok()
}

/// The run of `dead` (a launcher that left its lock behind: it was killed): its `run.json`
/// becomes `abandoned` if it still says `starting` or `running`. Returns the run directory when
/// it was marked.
pub fn mark_abandoned(dead: &Holder, domain: &str) -> Option<PathBuf> {
    let mut rec = RunRecord::read(&dead.run_dir).ok()?;
    if !matches!(rec.status.as_str(), "starting" | "running") || rec.launcher_pid != dead.pid {
        return None;
    }
    rec.status = ABANDONED.into();
    rec.error = Some(format!(
        "the launcher (pid {}) ended without finishing the run (killed?); found by the next run in domain `{domain}`",
        dead.pid
    ));
    rec.write(&dead.run_dir);
    Some(dead.run_dir.clone())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_lock_is_refused_naming_the_holder_and_the_file_goes_with_the_lock() {
        let domain = format!("lk{}", std::process::id());
        let dir = std::env::temp_dir().join(format!("swarm-lock-{domain}"));
        let (lock, dead) = DomainLock::take(&domain, &dir).unwrap();
        assert_eq!(dead, None);
        let e = DomainLock::take(&domain, Path::new("/elsewhere")).unwrap_err();
        let msg = e.to_string();
        assert!(msg.contains(&format!("pid {}", std::process::id())) && msg.contains(&domain), "{msg}");
        assert!(msg.contains(&dir.display().to_string()), "{msg}");
        drop(lock);
        assert!(!lock_path(&domain).exists());
        let (_again, dead) = DomainLock::take(&domain, &dir).unwrap();
        assert_eq!(dead, None, "a lock released cleanly leaves no holder behind");
    }

    #[test]
    fn a_dead_holders_running_run_is_marked_abandoned() {
        let domain = format!("lkd{}", std::process::id());
        let dir = std::env::temp_dir().join(format!("swarm-lock-dead-{domain}"));
        std::fs::create_dir_all(&dir).unwrap();
        let rec = RunRecord { status: "running".into(), launcher_pid: 999_999, ..Default::default() };
        rec.write(&dir);
        // a launcher that was killed: its record stays in the file
        let dead = Holder { pid: 999_999, run_dir: dir.clone() };
        // (the lock's directory exists once any launcher ran; on a fresh machine it may not yet)
        std::fs::create_dir_all(lock_path(&domain).parent().unwrap()).unwrap();
        std::fs::write(lock_path(&domain), serde_json::to_vec(&dead).unwrap()).unwrap();
        let (_lock, found) = DomainLock::take(&domain, Path::new("/next")).unwrap();
        assert_eq!(found.as_ref(), Some(&dead));
        assert_eq!(mark_abandoned(&dead, &domain), Some(dir.clone()));
        let after = RunRecord::read(&dir).unwrap();
        assert_eq!(after.status, ABANDONED);
        assert!(after.error.unwrap().contains("pid 999999"));
        assert_eq!(mark_abandoned(&dead, &domain), None, "marked once; a finished run is left alone");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
