//! The terminal keys of `swarm play`: space pauses and resumes, `s` (or `.`) steps one control
//! tick while paused, `q` ends the replay. Read on a thread from standard input put into
//! non-canonical mode without echo (restored when the [`Keys`] are dropped); without a terminal
//! there are no keys.

use std::io::Read;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;

/// The keys' state, shared with the reading thread.
#[derive(Default)]
pub struct KeyState {
    pub paused: AtomicBool,
    /// Steps asked for while paused (each: one control tick).
    pub steps: AtomicU64,
    pub quit: AtomicBool,
}

/// The terminal's keys, while they are read.
pub struct Keys {
    pub state: Arc<KeyState>,
    saved: Option<libc::termios>,
}

impl Keys {
    /// Starts reading keys if standard input is a terminal (`None` otherwise); `paused`: start
    /// paused.
    pub fn on_terminal(paused: bool) -> Option<Keys> {
        use std::io::IsTerminal;
        if !std::io::stdin().is_terminal() {
            return None;
        }
        // SAFETY: tcgetattr/tcsetattr on fd 0 (a terminal) with a termios we own.
        let saved = unsafe {
            let mut t: libc::termios = std::mem::zeroed();
            if libc::tcgetattr(0, &mut t) != 0 {
                return None;
            }
            let mut raw = t;
            raw.c_lflag &= !(libc::ICANON | libc::ECHO);
            raw.c_cc[libc::VMIN] = 1;
            raw.c_cc[libc::VTIME] = 0;
            libc::tcsetattr(0, libc::TCSANOW, &raw);
            t
        };
        let state = Arc::new(KeyState { paused: AtomicBool::new(paused), ..Default::default() });
        let s = state.clone();
        std::thread::spawn(move || {
            let mut b = [0u8; 1];
            while std::io::stdin().read(&mut b).is_ok_and(|n| n == 1) {
                match b[0] {
                    b' ' => drop(s.paused.fetch_xor(true, Ordering::SeqCst)),
                    b's' | b'.' => drop(s.steps.fetch_add(1, Ordering::SeqCst)),
                    b'q' => s.quit.store(true, Ordering::SeqCst),
                    _ => {}
                }
            }
        });
        eprintln!("swarm play: space pauses/resumes, s steps one control tick while paused, q ends");
        Some(Keys { state, saved: Some(saved) })
    }

    /// Keys that no terminal drives (`--pause` without a terminal steps nothing: refused by
    /// the caller), for tests.
    pub fn detached(paused: bool) -> Keys {
        Keys { state: Arc::new(KeyState { paused: AtomicBool::new(paused), ..Default::default() }), saved: None }
    }
}

impl Drop for Keys {
    fn drop(&mut self) {
        if let Some(t) = self.saved {
            // SAFETY: restores the terminal settings read at the start.
            unsafe {
                libc::tcsetattr(0, libc::TCSANOW, &t);
            }
        }
    }
}

/// Waits while paused; returns false when the replay is to end (q, or `stop`). A step asked
/// for lets one control tick through (`tick_boundary`: the caller is at one).
pub fn hold(keys: Option<&Keys>, stop: &AtomicBool, tick_boundary: bool) -> bool {
    let Some(k) = keys else { return !stop.load(Ordering::SeqCst) };
    let s = &k.state;
    loop {
        if stop.load(Ordering::SeqCst) || s.quit.load(Ordering::SeqCst) {
            return false;
        }
        if !s.paused.load(Ordering::SeqCst) || !tick_boundary {
            return true;
        }
        if s.steps.load(Ordering::SeqCst) > 0 {
            s.steps.fetch_sub(1, Ordering::SeqCst);
            return true;
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paused_keys_let_one_tick_through_per_step_and_q_ends() {
        let stop = AtomicBool::new(false);
        let k = Keys::detached(true);
        assert!(hold(Some(&k), &stop, false), "between ticks a pause does not hold");
        k.state.steps.store(1, Ordering::SeqCst);
        assert!(hold(Some(&k), &stop, true), "a step lets one tick through");
        assert_eq!(k.state.steps.load(Ordering::SeqCst), 0);
        let s = k.state.clone();
        let t = std::thread::spawn(move || {
            std::thread::sleep(std::time::Duration::from_millis(50));
            s.quit.store(true, Ordering::SeqCst);
        });
        assert!(!hold(Some(&k), &stop, true), "q ends a paused replay");
        t.join().unwrap();
        k.state.paused.store(false, Ordering::SeqCst);
        assert!(hold(None, &stop, true));
    }
}
