//! The typed control channel between the launcher and a child process.
//!
//! Each message is one *frame*: a `u32` little-endian body length, then the body, the message
//! serialised with bincode (fixed-width little-endian integers, no trailing bytes). The child
//! writes [`FromChild`] frames on its stdout (and nothing else: stdout is the channel); the
//! launcher writes [`ToChild`] frames on the child's stdin. [`write_frame`] and [`read_frame`] are
//! used by both sides.
//!
//! The end of the stream between two frames is not an error ([`read_frame`] returns `Ok(None)`):
//! on a child's stdin it means the launcher is gone (it never closes it without a
//! [`ToChild::Stop`] first). A frame cut short, longer than [`MAX_FRAME`], or whose body is not a
//! message is a [`FrameError`].

use std::io::{self, Read, Write};

use bincode::Options;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

/// Longest frame body accepted (bytes); a longer length prefix is garbage.
pub const MAX_FRAME: u32 = 64 * 1024;

/// A message from a child to the launcher (on the child's stdout).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub enum FromChild {
    /// The child has its node and every port and waits for [`ToChild::Start`] (or first
    /// [`ToChild::Connect`]).
    Ready,
    /// The answer to [`ToChild::Connect`]: every port of the child is connected to its peers'
    /// (the first sample on each goes out and comes in without set-up), it waits for
    /// [`ToChild::Start`] with nothing left to do before its loop.
    Armed,
    /// A fault event the moment it happens (its `Display` line, e.g. an agent's outside stream
    /// lost its publisher), for the launcher to print live. The event itself reaches
    /// `events.json` through the child's statistics at the end.
    Event(String),
    /// A split run's bridge: the other host's news about the run, for its launcher
    /// ([`PeerNews`]).
    Peer(PeerNews),
}

/// What a split run's bridge child hears from the other host's bridge and hands its launcher
/// (in [`FromChild::Peer`]); the launcher's news for the other host goes the other way as
/// [`ToChild::AgentDied`] (the bridge announces it).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub enum PeerNews {
    /// The world host's run started at `t0_ns` (CLOCK_MONOTONIC ns of *this* host, converted
    /// by the bridge's clock estimate). To the agents host's launcher.
    Started { t0_ns: u64 },
    /// The world host's run ended. To the agents host's launcher.
    Ended,
    /// Robot `robot`'s agent on the agents host ended (`how`). To the world host's launcher.
    AgentDied { robot: usize, how: String },
    /// The agents host's launcher is gone or stopped its agents (`how`) before the run's end:
    /// none of its robots' agents runs any more. To the world host's launcher.
    AgentsLeft { how: String },
}

/// A message from the launcher to a child (on the child's stdin).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub enum ToChild {
    /// The common start time (CLOCK_MONOTONIC ns) every loop starts on; the answer to
    /// [`FromChild::Ready`].
    Start { t0_ns: u64 },
    /// Robot `robot`'s agent process ended (`how`: e.g. "killed by signal 9"). Sent to the world.
    AgentDied { robot: usize, how: String },
    /// A new agent process for the robot is running, process id `pid`: the world takes the
    /// robot's commands from it (and no other). Sent to the world.
    AgentRestarted { robot: usize, pid: u32 },
    /// Per robot, the process whose commands the world takes (its agent, the outside
    /// publisher the launcher admitted at the start, or a split run's bridge); `None`: nobody.
    /// Sent to the world once, just before [`ToChild::Start`].
    CommandPublishers { pids: Vec<Option<u32>> },
    /// The processes whose samples an agent takes on its input streams ([`InputPids`]). Sent to
    /// an agent just before its [`ToChild::Start`] (a restarted one too).
    InputPublishers(InputPids),
    /// The launcher ends the run (it closes stdin next). Without it, the end of stdin means the
    /// launcher died.
    Stop,
    /// Every child is ready (every port of the run exists): connect your ports to the others'
    /// now, before the start, and answer [`FromChild::Armed`]. Sent to the world, the relative
    /// sensor and the agents after every `Ready` and before the registrations and the start, so
    /// that the start time is chosen once nothing is left to set up (a child never told to
    /// connect, such as a restarted agent, connects when its start comes).
    Connect,
}

/// Per input stream of one agent, the process whose samples it takes: the world (simulated
/// odometry), the relative_sensor (simulated neighbours), the outside publisher the launcher
/// admitted at the start, or a split run's bridge; `None`: nobody.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct InputPids {
    pub odometry: Option<u32>,
    pub neighbors: Option<u32>,
}

/// The launcher's messages under their former name.
pub type Control = ToChild;

/// A control stream that does not carry frames.
///
/// Like every error of the runtime, its message already says what the underlying error said,
/// so it has no `source()`: an `anyhow` chain printed with `{:#}` would repeat it.
#[derive(Debug, thiserror::Error)]
pub enum FrameError {
    /// Reading or writing failed.
    #[error("control channel: {0}")]
    Io(io::Error),
    /// The stream ended inside a frame (`got` of `wanted` bytes of its length or body).
    #[error("control channel: the stream ended inside a frame ({got} of {wanted} bytes)")]
    Truncated { got: usize, wanted: usize },
    /// The length prefix is larger than [`MAX_FRAME`] (not a frame: e.g. text on the channel).
    #[error(
        "control channel: garbled frame (length {0} > {max} bytes; something else writes to the channel?)",
        max = MAX_FRAME
    )]
    TooLong(u32),
    /// The body is not a message of the expected type.
    #[error("control channel: garbled frame ({0})")]
    Garbage(String),
}

impl From<io::Error> for FrameError {
    fn from(e: io::Error) -> Self {
        FrameError::Io(e)
    }
}

/// The start handshake with the launcher failed (see [`ready_and_wait_start`]).
#[derive(Debug, thiserror::Error)]
pub enum StartError {
    /// Writing the `Ready` frame failed.
    #[error("cannot tell the launcher we are ready: {0}")]
    Ready(io::Error),
    /// The launcher sent `Stop` first.
    #[error("the launcher stopped the run before the start")]
    Stopped,
    /// The launcher sent another message first.
    #[error("expected the start time from the launcher, got {0:?}")]
    Unexpected(ToChild),
    /// Stdin ended before the start.
    #[error("the launcher closed stdin before the start (launcher gone?)")]
    Closed,
    /// Stdin does not carry frames.
    #[error("waiting for the start time: {0}")]
    Frame(FrameError),
    /// Connecting the ports before the start failed ([`ToChild::Connect`]).
    #[error("connecting the ports before the start: {0}")]
    Connect(String),
    /// Writing the `Armed` frame failed.
    #[error("cannot tell the launcher we are connected: {0}")]
    Armed(io::Error),
}

fn codec() -> impl Options {
    bincode::DefaultOptions::new()
        .with_fixint_encoding()
        .with_little_endian()
        .with_limit(MAX_FRAME as u64)
        .reject_trailing_bytes()
}

/// Writes `msg` as one frame and flushes.
pub fn write_frame<W: Write + ?Sized, T: Serialize>(w: &mut W, msg: &T) -> io::Result<()> {
    let body = codec().serialize(msg).map_err(|e| io::Error::new(io::ErrorKind::InvalidInput, e.to_string()))?;
    let mut frame = Vec::with_capacity(4 + body.len());
    frame.extend_from_slice(&(body.len() as u32).to_le_bytes());
    frame.extend_from_slice(&body);
    w.write_all(&frame)?;
    w.flush()
}

/// Reads up to `buf.len()` bytes; how many it got before the end of the stream.
fn read_full<R: Read + ?Sized>(r: &mut R, buf: &mut [u8]) -> io::Result<usize> {
    let mut got = 0;
    while got < buf.len() {
        match r.read(&mut buf[got..]) {
            Ok(0) => break,
            Ok(n) => got += n,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(got)
}

/// Reads one frame: `Ok(None)` at the end of the stream (between frames).
pub fn read_frame<R: Read + ?Sized, T: DeserializeOwned>(r: &mut R) -> Result<Option<T>, FrameError> {
    let mut len = [0u8; 4];
    match read_full(r, &mut len)? {
        0 => return Ok(None),
        4 => {}
        got => return Err(FrameError::Truncated { got, wanted: 4 }),
    }
    let n = u32::from_le_bytes(len);
    if n > MAX_FRAME {
        return Err(FrameError::TooLong(n));
    }
    let mut body = vec![0u8; n as usize];
    let got = read_full(r, &mut body)?;
    if got < body.len() {
        return Err(FrameError::Truncated { got: 4 + got, wanted: 4 + body.len() });
    }
    codec().deserialize(&body).map(Some).map_err(|e| FrameError::Garbage(e.to_string()))
}

/// Tells the launcher this process is connected and waiting for the start time
/// ([`FromChild::Ready`] on stdout).
pub fn announce_ready() -> io::Result<()> {
    write_frame(&mut io::stdout().lock(), &FromChild::Ready)
}

/// Tells the launcher about a fault event as it happens ([`FromChild::Event`] on stdout).
pub fn announce_event(line: &str) -> io::Result<()> {
    write_frame(&mut io::stdout().lock(), &FromChild::Event(line.to_string()))
}

/// Hands the launcher a split run's news from the other host ([`FromChild::Peer`] on stdout; a
/// bridge child).
pub fn announce_peer(news: PeerNews) -> io::Result<()> {
    write_frame(&mut io::stdout().lock(), &FromChild::Peer(news))
}

/// Blocks until the launcher sends the start time ([`ToChild::Start`], CLOCK_MONOTONIC ns).
pub fn wait_start() -> Result<u64, StartError> {
    start_from(&mut io::stdin().lock())
}

/// The start time from the first message on `r` (see [`wait_start`]).
pub fn start_from<R: Read + ?Sized>(r: &mut R) -> Result<u64, StartError> {
    match read_frame::<_, ToChild>(r) {
        Ok(Some(ToChild::Start { t0_ns })) => Ok(t0_ns),
        Ok(Some(ToChild::Stop)) => Err(StartError::Stopped),
        Ok(Some(other)) => Err(StartError::Unexpected(other)),
        Ok(None) => Err(StartError::Closed),
        Err(e) => Err(StartError::Frame(e)),
    }
}

/// Announces readiness and waits for the common start time, or starts now when standalone.
pub fn ready_and_wait_start(args: &super::ChildArgs, now_ns: impl Fn() -> u64) -> Result<u64, StartError> {
    if args.standalone {
        return Ok(now_ns());
    }
    announce_ready().map_err(StartError::Ready)?;
    wait_start()
}

/// What a child does to connect its ports before the start ([`ToChild::Connect`]): called once,
/// when told to connect, or at the start if it never was (standalone: at once).
pub type Arm<'a> = &'a mut dyn FnMut() -> Result<(), String>;

/// [`ready_and_wait_start`] for a child that connects its ports when told
/// ([`ToChild::Connect`], answered with [`FromChild::Armed`]); `arm` connects them.
pub fn ready_and_wait_start_armed(
    args: &super::ChildArgs,
    now_ns: impl Fn() -> u64,
    arm: Arm<'_>,
) -> Result<u64, StartError> {
    let (t0, _) = ready_then(args, now_ns, arm, |r, w, arm| start_after::<_, _, ()>(r, w, arm, Err))?;
    Ok(t0)
}

/// Per robot, the process whose commands the world takes ([`ToChild::CommandPublishers`]).
pub type CommandPids = Vec<Option<u32>>;

/// The world's start: like [`ready_and_wait_start_armed`], but the launcher also sends
/// [`ToChild::CommandPublishers`] before the start (returned; `None` when standalone: no guard).
pub fn ready_and_wait_world_start(
    args: &super::ChildArgs,
    now_ns: impl Fn() -> u64,
    arm: Arm<'_>,
) -> Result<(u64, Option<CommandPids>), StartError> {
    ready_then(args, now_ns, arm, world_start_armed)
}

/// The command publishers, then the start time, from `r` (see [`ready_and_wait_world_start`];
/// nothing to connect).
pub fn world_start_from<R: Read + ?Sized>(r: &mut R) -> Result<(u64, Option<CommandPids>), StartError> {
    world_start_armed(r, &mut io::sink(), &mut || Ok(()))
}

/// [`world_start_from`], connecting with `arm` when told to (answered on `w`).
pub fn world_start_armed<R: Read + ?Sized, W: Write + ?Sized>(
    r: &mut R,
    w: &mut W,
    arm: Arm<'_>,
) -> Result<(u64, Option<CommandPids>), StartError> {
    start_after(r, w, arm, |c| match c {
        ToChild::CommandPublishers { pids } => Ok(pids),
        other => Err(other),
    })
}

/// An agent's start: like [`ready_and_wait_start_armed`], but the launcher also sends
/// [`ToChild::InputPublishers`] before the start (returned; `None` when standalone or when the
/// start came without it: no guard).
pub fn ready_and_wait_agent_start(
    args: &super::ChildArgs,
    now_ns: impl Fn() -> u64,
    arm: Arm<'_>,
) -> Result<(u64, Option<InputPids>), StartError> {
    ready_then(args, now_ns, arm, agent_start_armed)
}

/// Standalone: `arm`, then now, nothing else; launched: `Ready`, then what `from` reads from
/// stdin (answering on stdout).
fn ready_then<P>(
    args: &super::ChildArgs,
    now_ns: impl Fn() -> u64,
    arm: Arm<'_>,
    from: impl FnOnce(&mut io::StdinLock<'static>, &mut io::Stdout, Arm<'_>) -> Result<(u64, Option<P>), StartError>,
) -> Result<(u64, Option<P>), StartError> {
    if args.standalone {
        arm().map_err(StartError::Connect)?;
        return Ok((now_ns(), None));
    }
    announce_ready().map_err(StartError::Ready)?;
    from(&mut io::stdin().lock(), &mut io::stdout(), arm)
}

/// The input publishers, then the start time, from `r` (see [`ready_and_wait_agent_start`];
/// nothing to connect).
pub fn agent_start_from<R: Read + ?Sized>(r: &mut R) -> Result<(u64, Option<InputPids>), StartError> {
    agent_start_armed(r, &mut io::sink(), &mut || Ok(()))
}

/// [`agent_start_from`], connecting with `arm` when told to (answered on `w`).
pub fn agent_start_armed<R: Read + ?Sized, W: Write + ?Sized>(
    r: &mut R,
    w: &mut W,
    arm: Arm<'_>,
) -> Result<(u64, Option<InputPids>), StartError> {
    start_after(r, w, arm, |c| match c {
        ToChild::InputPublishers(pids) => Ok(pids),
        other => Err(other),
    })
}

/// The start time from `r`, after an optional registration that `preamble` takes (it hands
/// back any other message, which is unexpected) and an optional [`ToChild::Connect`] (in either
/// order): told to connect, the child runs `arm` and answers [`FromChild::Armed`] on `w`; never
/// told, it runs `arm` when the start comes.
fn start_after<R: Read + ?Sized, W: Write + ?Sized, P>(
    r: &mut R,
    w: &mut W,
    arm: Arm<'_>,
    preamble: impl Fn(ToChild) -> Result<P, ToChild>,
) -> Result<(u64, Option<P>), StartError> {
    let (mut registration, mut armed) = (None, false);
    loop {
        match read_frame::<_, ToChild>(r) {
            Ok(Some(ToChild::Start { t0_ns })) => {
                if !armed {
                    arm().map_err(StartError::Connect)?;
                }
                return Ok((t0_ns, registration));
            }
            Ok(Some(ToChild::Connect)) if !armed => {
                arm().map_err(StartError::Connect)?;
                armed = true;
                write_frame(w, &FromChild::Armed).map_err(StartError::Armed)?;
            }
            Ok(Some(ToChild::Stop)) => return Err(StartError::Stopped),
            Ok(Some(other)) if registration.is_none() && !matches!(other, ToChild::Connect) => match preamble(other) {
                Ok(p) => registration = Some(p),
                Err(other) => return Err(StartError::Unexpected(other)),
            },
            Ok(Some(other)) => return Err(StartError::Unexpected(other)),
            Ok(None) => return Err(StartError::Closed),
            Err(e) => return Err(StartError::Frame(e)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frames(msgs: &[ToChild]) -> Vec<u8> {
        let mut v = Vec::new();
        for m in msgs {
            write_frame(&mut v, m).unwrap();
        }
        v
    }

    #[test]
    fn frames_round_trip() {
        let msgs = [
            ToChild::Start { t0_ns: 123_456_789 },
            ToChild::AgentDied { robot: 3, how: "killed by signal 9\nand more".into() },
            ToChild::AgentRestarted { robot: 0, pid: 4321 },
            ToChild::CommandPublishers { pids: vec![Some(7), None] },
            ToChild::InputPublishers(InputPids { odometry: Some(8), neighbors: None }),
            ToChild::Stop,
        ];
        let bytes = frames(&msgs);
        let mut r = &bytes[..];
        for m in &msgs {
            assert_eq!(read_frame::<_, ToChild>(&mut r).unwrap().as_ref(), Some(m));
        }
        assert!(read_frame::<_, ToChild>(&mut r).unwrap().is_none(), "end of stream between frames");
        let mut v = Vec::new();
        write_frame(&mut v, &FromChild::Ready).unwrap();
        assert_eq!(read_frame::<_, FromChild>(&mut &v[..]).unwrap(), Some(FromChild::Ready));
        let mut v = Vec::new();
        let event = FromChild::Event("t = 0.1 s robot 0 stream_lost".into());
        write_frame(&mut v, &event).unwrap();
        assert_eq!(read_frame::<_, FromChild>(&mut &v[..]).unwrap(), Some(event));
        for news in [
            PeerNews::Started { t0_ns: 5 },
            PeerNews::Ended,
            PeerNews::AgentDied { robot: 1, how: "was killed by signal 9".into() },
            PeerNews::AgentsLeft { how: "its launcher is gone".into() },
        ] {
            let mut v = Vec::new();
            write_frame(&mut v, &FromChild::Peer(news.clone())).unwrap();
            assert_eq!(read_frame::<_, FromChild>(&mut &v[..]).unwrap(), Some(FromChild::Peer(news)));
        }
    }

    #[test]
    fn garbage_and_truncation_are_errors() {
        let bytes = frames(&[ToChild::Start { t0_ns: 7 }]);
        for cut in 1..bytes.len() {
            let e = read_frame::<_, ToChild>(&mut &bytes[..cut]).unwrap_err();
            assert!(matches!(e, FrameError::Truncated { .. }), "{cut}: {e}");
            assert!(e.to_string().contains("ended inside a frame"), "{e}");
        }
        // text on the channel: "ready\n" reads as a huge length
        let e = read_frame::<_, FromChild>(&mut &b"ready\n"[..]).unwrap_err();
        assert!(matches!(e, FrameError::TooLong(_)), "{e}");
        assert!(e.to_string().contains("garbled"), "{e}");
        // a well-formed length around a body that is no message (unknown variant, trailing byte)
        for body in [&[9u8, 0, 0, 0][..], &[0, 0, 0, 0, 0][..]] {
            let mut v = (body.len() as u32).to_le_bytes().to_vec();
            v.extend_from_slice(body);
            let e = read_frame::<_, FromChild>(&mut &v[..]).unwrap_err();
            assert!(matches!(e, FrameError::Garbage(_)), "{e}");
        }
    }

    #[test]
    fn the_start_is_the_first_message() {
        assert_eq!(start_from(&mut &frames(&[ToChild::Start { t0_ns: 42 }])[..]).unwrap(), 42);
        assert!(start_from(&mut &[][..]).unwrap_err().to_string().contains("launcher gone"));
        assert!(start_from(&mut &frames(&[ToChild::Stop])[..]).unwrap_err().to_string().contains("stopped the run"));
        assert!(start_from(&mut &frames(&[ToChild::AgentRestarted { robot: 1, pid: 2 }])[..])
            .unwrap_err()
            .to_string()
            .contains("expected the start"));
        assert!(start_from(&mut &b"start 5\n"[..]).unwrap_err().to_string().contains("garbled"));
    }

    #[test]
    fn the_world_gets_the_command_publishers_before_the_start() {
        let pubs = ToChild::CommandPublishers { pids: vec![Some(11), None, Some(12)] };
        let got = world_start_from(&mut &frames(&[pubs, ToChild::Start { t0_ns: 9 }])[..]).unwrap();
        assert_eq!(got, (9, Some(vec![Some(11), None, Some(12)])));
        assert_eq!(world_start_from(&mut &frames(&[ToChild::Start { t0_ns: 3 }])[..]).unwrap(), (3, None));
        let twice = frames(&[ToChild::CommandPublishers { pids: vec![] }, ToChild::CommandPublishers { pids: vec![] }]);
        assert!(world_start_from(&mut &twice[..]).unwrap_err().to_string().contains("expected the start"));
        let agents = ToChild::InputPublishers(InputPids { odometry: Some(5), neighbors: Some(6) });
        assert!(world_start_from(&mut &frames(&[agents, ToChild::Start { t0_ns: 1 }])[..]).is_err(), "not the world's");
    }

    #[test]
    fn an_agent_gets_its_input_publishers_before_the_start() {
        let pids = InputPids { odometry: Some(5), neighbors: Some(6) };
        let got = agent_start_from(&mut &frames(&[ToChild::InputPublishers(pids), ToChild::Start { t0_ns: 9 }])[..]);
        assert_eq!(got.unwrap(), (9, Some(pids)));
        // a start without them (a split run's agents host before it sent them): no guard
        assert_eq!(agent_start_from(&mut &frames(&[ToChild::Start { t0_ns: 3 }])[..]).unwrap(), (3, None));
        let cmd = ToChild::CommandPublishers { pids: vec![Some(1)] };
        let e = agent_start_from(&mut &frames(&[cmd, ToChild::Start { t0_ns: 1 }])[..]).unwrap_err();
        assert!(e.to_string().contains("expected the start"), "{e}");
        assert!(matches!(agent_start_from(&mut &frames(&[ToChild::Stop])[..]), Err(StartError::Stopped)));
    }

    #[test]
    fn told_to_connect_a_child_connects_answers_armed_and_then_starts() {
        let pids = InputPids { odometry: Some(5), neighbors: Some(6) };
        for msgs in [
            vec![ToChild::Connect, ToChild::InputPublishers(pids), ToChild::Start { t0_ns: 9 }],
            vec![ToChild::InputPublishers(pids), ToChild::Connect, ToChild::Start { t0_ns: 9 }],
        ] {
            let (mut out, mut armed) = (Vec::new(), 0);
            let got = agent_start_armed(&mut &frames(&msgs)[..], &mut out, &mut || {
                armed += 1;
                Ok(())
            });
            assert_eq!(got.unwrap(), (9, Some(pids)));
            assert_eq!(armed, 1, "connected once, before the start");
            assert_eq!(read_frame::<_, FromChild>(&mut &out[..]).unwrap(), Some(FromChild::Armed));
        }
        // never told (a restarted agent): connects at the start, answers nothing
        let (mut out, mut armed) = (Vec::new(), 0);
        let got = world_start_armed(&mut &frames(&[ToChild::Start { t0_ns: 4 }])[..], &mut out, &mut || {
            armed += 1;
            Ok(())
        });
        assert_eq!((got.unwrap(), armed, out.len()), ((4, None), 1, 0));
        // a failed connect is the start's error; a second Connect is unexpected
        let e = world_start_armed(&mut &frames(&[ToChild::Connect])[..], &mut Vec::new(), &mut || Err("no".into()))
            .unwrap_err();
        assert!(e.to_string().contains("connecting the ports before the start: no"), "{e}");
        let twice = frames(&[ToChild::Connect, ToChild::Connect]);
        let e = world_start_armed(&mut &twice[..], &mut Vec::new(), &mut || Ok(())).unwrap_err();
        assert!(matches!(e, StartError::Unexpected(ToChild::Connect)), "{e}");
        write_frame(&mut out, &FromChild::Armed).unwrap();
        assert_eq!(read_frame::<_, FromChild>(&mut &out[..]).unwrap(), Some(FromChild::Armed));
    }
}
