//! Log lines for the operator's terminal: text that came from outside (a Foxglove client's
//! messages, logged by the SDK through `tracing`) may carry newlines, escape sequences and
//! other control characters, and a client may make the server log as fast as it sends. Each
//! event is written as one line with every control character escaped (`\n`, `\x1b`, …), and at
//! most [`LINES_PER_SECOND`] lines a second reach stderr; the lines held back are counted in one
//! note when the next second starts.

use std::io::Write;
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// Most log lines a second on stderr.
pub const LINES_PER_SECOND: u32 = 20;

/// The rate limiter shared by every writer.
static WINDOW: Mutex<Option<(Instant, u32, u64)>> = Mutex::new(None);

/// `text` on one line: control characters (but a final newline) escaped, non-ASCII kept.
pub fn escape_line(text: &str) -> String {
    let body = text.strip_suffix('\n').unwrap_or(text);
    let mut out = String::with_capacity(body.len());
    for c in body.chars() {
        match c {
            '\n' => out.push_str("\\n"),
            '\r' => out.push_str("\\r"),
            '\t' => out.push_str("\\t"),
            '\\' => out.push_str("\\\\"),
            c if c.is_control() => out.push_str(&format!("\\u{{{:x}}}", c as u32)),
            c => out.push(c),
        }
    }
    out
}

/// Whether one more line may go out now (and the count of lines held back since the last
/// that went out, to be noted first).
fn admit(now: Instant) -> (bool, u64) {
    let mut w = WINDOW.lock().unwrap_or_else(|p| p.into_inner());
    let (start, sent, held) = w.get_or_insert((now, 0, 0));
    if now.duration_since(*start) >= Duration::from_secs(1) {
        let note = *held;
        (*start, *sent, *held) = (now, 1, 0);
        return (true, note);
    }
    if *sent < LINES_PER_SECOND {
        *sent += 1;
        (true, 0)
    } else {
        *held += 1;
        (false, 0)
    }
}

/// A `tracing` writer onto stderr that escapes and rate-limits (one event per `write`: the
/// fmt layer formats an event into one buffer and writes it at once).
#[derive(Default)]
pub struct SafeStderr;

impl Write for SafeStderr {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let (go, held) = admit(Instant::now());
        if go {
            let mut err = std::io::stderr().lock();
            if held > 0 {
                let _ = writeln!(err, "swarm: {held} log line(s) held back (more than {LINES_PER_SECOND} a second)");
            }
            let _ = writeln!(err, "{}", escape_line(&String::from_utf8_lossy(buf)));
        }
        Ok(buf.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        std::io::stderr().flush()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn client_text_stays_on_one_line_without_control_characters() {
        let forged = "Invalid message: hi\nERROR world: forged\r\x1b[2J\x07 end\n";
        let line = escape_line(forged);
        assert_eq!(line, "Invalid message: hi\\nERROR world: forged\\r\\u{1b}[2J\\u{7} end");
        assert!(!line.chars().any(char::is_control), "{line:?}");
        assert_eq!(escape_line("d_t ≥ r_s\n"), "d_t ≥ r_s");
    }

    #[test]
    fn at_most_the_limit_a_second_goes_out_and_the_rest_is_counted() {
        let t0 = Instant::now() + Duration::from_secs(3600); // a window of this test's own
        let admitted = (0..1000).filter(|_| admit(t0).0).count();
        assert_eq!(admitted, LINES_PER_SECOND as usize);
        let (go, held) = admit(t0 + Duration::from_secs(1));
        assert!(go);
        assert_eq!(held, 1000 - LINES_PER_SECOND as u64);
    }
}
