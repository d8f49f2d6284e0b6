//! The child's end of the launcher's control messages after the start (feature `ipc`: it
//! requests the stop through [`crate::ipc::request_stop`] and watches the parent with libc).

use std::sync::atomic::{AtomicBool, Ordering::SeqCst};
use std::sync::{mpsc, Arc};
use std::time::{Duration, Instant};

use super::control::{read_frame, FrameError, ToChild};

/// The child's end of the launcher's control messages: a thread reads [`ToChild`] frames from
/// stdin after the start. The end of stdin (the launcher stops the run, or it is gone) or a
/// [`ToChild::Stop`] requests a stop ([`crate::ipc::request_stop`]).
pub struct ControlInbox {
    rx: mpsc::Receiver<ToChild>,
    gone: Arc<AtomicBool>,
    announced: Arc<AtomicBool>,
    parent: libc::pid_t,
}

impl ControlInbox {
    /// Starts reading stdin. Call after [`super::ready_and_wait_start`], and only when launched
    /// (not standalone).
    pub fn spawn() -> Self {
        let (tx, rx) = mpsc::channel();
        let gone = Arc::new(AtomicBool::new(false));
        let flag = gone.clone();
        let announced = Arc::new(AtomicBool::new(false));
        let stop_msg = announced.clone();
        let _ = std::thread::Builder::new().name("control".into()).spawn(move || {
            let stdin = std::io::stdin();
            loop {
                match read_frame::<_, ToChild>(&mut stdin.lock()) {
                    Ok(Some(ToChild::Stop)) => {
                        stop_msg.store(true, SeqCst);
                        crate::ipc::request_stop();
                        return;
                    }
                    Ok(Some(c)) => {
                        if tx.send(c).is_err() {
                            return;
                        }
                    }
                    // the body was read whole: the stream is still in step
                    Err(e @ FrameError::Garbage(_)) => eprintln!("warning: {e} from the launcher; ignored"),
                    end => {
                        // the end of stdin without a stop message: the launcher died (a stream cut
                        // inside a frame, or one that carries no frames, is no launcher either)
                        if let Err(e) = end {
                            eprintln!("warning: {e} from the launcher; taking it as gone");
                        }
                        flag.store(true, SeqCst);
                        crate::ipc::request_stop();
                        return;
                    }
                }
            }
        });
        // SAFETY: getppid has no preconditions.
        Self { rx, gone, announced, parent: unsafe { libc::getppid() } }
    }

    /// After a stop request: was it because the launcher died? True once stdin ended without a
    /// [`ToChild::Stop`] or this process was re-parented; false once the stop message came.
    /// Neither may be visible yet when the death signal arrives (`PR_SET_PDEATHSIG` fires when
    /// the launcher's *thread* exits, before its other threads, the pipe and the re-parenting),
    /// so this waits up to `wait` for one of them.
    pub fn launcher_gone(&self, wait: Duration) -> bool {
        let deadline = Instant::now() + wait;
        loop {
            if self.announced.load(SeqCst) {
                return false;
            }
            // SAFETY: as above.
            if self.gone.load(SeqCst) || (unsafe { libc::getppid() }) != self.parent {
                return true;
            }
            if Instant::now() >= deadline {
                return false;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// A control message that is waiting, if any (never blocks).
    pub fn try_recv(&self) -> Option<ToChild> {
        self.rx.try_recv().ok()
    }

    /// The next control message, waiting up to `timeout` for it.
    pub fn recv_timeout(&self, timeout: Duration) -> Option<ToChild> {
        self.rx.recv_timeout(timeout).ok()
    }
}
