//! The handles: a domain (an iceoryx2 node in the run's domain), publishers and subscribers of
//! the swarm's streams, and the waits (the run's start, the next control tick's truth).

use std::ffi::c_char;
use std::rc::Rc;
use std::thread::ThreadId;
use std::time::{Duration, Instant};

use iceoryx2::node::Node;
use iceoryx2::service::ipc::Service as IpcService;
use iceoryx2::service::port_factory::PortFactory as _;
use swarm_runtime::ipc::{self as sipc, TopicPublisher, TopicSubscriber};
use swarm_runtime::wire::msg::{Command, Neighbors, Odometry, RunInfo, Truth, MAX_ROBOTS};

use crate::sample::Checked;
use crate::{c_str, ffi, Error, Result, SwarmStatus};

/// Stream `swarm/world/truth` (subscribe only).
pub const SWARM_STREAM_TRUTH: u32 = 0;
/// Stream `swarm/robot/{i}/odometry`.
pub const SWARM_STREAM_ODOMETRY: u32 = 1;
/// Stream `swarm/robot/{i}/neighbors`.
pub const SWARM_STREAM_NEIGHBORS: u32 = 2;
/// Stream `swarm/robot/{i}/command`.
pub const SWARM_STREAM_COMMAND: u32 = 3;
/// Stream `swarm/run/info` (subscribe only).
pub const SWARM_STREAM_RUN_INFO: u32 = 4;

/// A wait of at most this long is cut into slices (a stop of the caller's is seen in time).
const SLICE: Duration = Duration::from_millis(20);

/// One process's membership of a run's domain: an iceoryx2 node with the domain's prefix and
/// root path. Opaque.
pub struct SwarmDomain {
    node: Rc<Node<IpcService>>,
    domain: String,
    thread: ThreadId,
    /// `swarm/run/info`'s subscriber, made by the first [`swarm_wait_run_info`] (kept: the
    /// sample reaches it whenever it is published).
    run_info: Option<TopicSubscriber<RunInfo>>,
}

/// A publisher of one robot's odometry, neighbours or commands (stamps, checks, notifies).
/// Opaque.
pub struct SwarmPublisher {
    port: Pub,
    thread: ThreadId,
    _node: Rc<Node<IpcService>>,
}

/// A subscriber of a stream with its wake-up listener. Opaque.
pub struct SwarmSubscriber {
    port: Sub,
    thread: ThreadId,
    tick: TickState,
    _node: Rc<Node<IpcService>>,
}

/// What [`swarm_wait_tick`] remembers on a subscriber.
#[derive(Default)]
struct TickState {
    /// The service had a publisher once (the end rule applies from then on).
    seen_publisher: bool,
    /// The newest control tick returned.
    last_tick: Option<u64>,
}

enum Pub {
    Odometry(TopicPublisher<Odometry>),
    Neighbors(TopicPublisher<Neighbors>),
    Command(TopicPublisher<Command>),
}

enum Sub {
    Truth(TopicSubscriber<Truth>),
    Odometry(TopicSubscriber<Odometry>),
    Neighbors(TopicSubscriber<Neighbors>),
    Command(TopicSubscriber<Command>),
    RunInfo(TopicSubscriber<RunInfo>),
}

fn same_thread(t: ThreadId) -> Result<()> {
    if std::thread::current().id() == t {
        Ok(())
    } else {
        Err(Error::new(
            SwarmStatus::WrongThread,
            "handle used on another thread than the one that created it (iceoryx2 ports are not thread-safe)",
        ))
    }
}

fn robot_index(robot: u32) -> Result<usize> {
    if (robot as usize) < MAX_ROBOTS {
        Ok(robot as usize)
    } else {
        Err(Error::invalid(format!("robot {robot} is out of range (0..{MAX_ROBOTS})")))
    }
}

/// `*p` as `&mut T`, or an error naming `what`.
fn handle<'a, T>(p: *mut T, what: &str) -> Result<&'a mut T> {
    // SAFETY: a non-null handle is one libswarm created and the caller has not destroyed.
    unsafe { p.as_mut() }.ok_or_else(|| Error::null(what))
}

fn out_ptr<'a, T>(out: *mut *mut T) -> Result<&'a mut *mut T> {
    // SAFETY: a non-null out pointer is writable by the caller's contract.
    unsafe { out.as_mut() }.ok_or_else(|| Error::null("out"))
}

/// Joins the run's domain `domain` (as `swarm run --domain`, e.g. `"swarm"`) as node `name`
/// (1..128 characters): iceoryx2's built-in configuration with the domain's prefix
/// `swarm_<domain>.` and root `/dev/shm/iox2/swarm_<domain>/`. `*out` is the handle (close it
/// with [`swarm_domain_close`] after every port of it).
#[no_mangle]
pub extern "C" fn swarm_domain_open(
    domain: *const c_char,
    name: *const c_char,
    out: *mut *mut SwarmDomain,
) -> SwarmStatus {
    ffi(|| {
        let out = out_ptr(out)?;
        *out = std::ptr::null_mut();
        let domain = c_str(domain, "domain")?;
        let name = c_str(name, "name")?;
        let cfg = sipc::domain_config(domain)?;
        let node = sipc::create_node(&cfg, name)?;
        let d = SwarmDomain {
            node: Rc::new(node),
            domain: domain.to_string(),
            thread: std::thread::current().id(),
            run_info: None,
        };
        *out = Box::into_raw(Box::new(d));
        Ok(())
    })
}

/// Leaves the domain (NULL: nothing). Ports still open keep the node until they are destroyed.
#[no_mangle]
pub extern "C" fn swarm_domain_close(domain: *mut SwarmDomain) {
    let _ = ffi(|| {
        if !domain.is_null() {
            // SAFETY: created by swarm_domain_open, not closed before (the caller's contract).
            drop(unsafe { Box::from_raw(domain) });
        }
        Ok(())
    });
}

/// Creates the publisher of robot `robot`'s `stream` (`SWARM_STREAM_ODOMETRY`,
/// `SWARM_STREAM_NEIGHBORS` or `SWARM_STREAM_COMMAND`), with the service's QoS and its wake-up
/// notifier. `SWARM_STATUS_TAKEN` if the stream already has its publisher (the simulation's,
/// when the run does not mark the stream external, or another program's). Create the
/// publishers before waiting for the run's start: `swarm run` starts once they exist.
#[no_mangle]
pub extern "C" fn swarm_publisher_create(
    domain: *mut SwarmDomain,
    stream: u32,
    robot: u32,
    out: *mut *mut SwarmPublisher,
) -> SwarmStatus {
    ffi(|| {
        let out = out_ptr(out)?;
        *out = std::ptr::null_mut();
        let d = handle(domain, "domain")?;
        same_thread(d.thread)?;
        let i = robot_index(robot)?;
        let n = &*d.node;
        let taken = |count: usize, service: &str| {
            if count > 0 {
                Err(Error::new(
                    SwarmStatus::Taken,
                    format!("{service} already has its publisher in domain `{}` (one per service; is the stream external in the run?)", d.domain),
                ))
            } else {
                Ok(())
            }
        };
        let port = match stream {
            SWARM_STREAM_ODOMETRY => {
                taken(sipc::open_odometry(n, i)?.dynamic_config().number_of_publishers(), &format!("swarm/robot/{i}/odometry"))?;
                Pub::Odometry(sipc::odometry_publisher(n, i)?)
            }
            SWARM_STREAM_NEIGHBORS => {
                taken(sipc::open_neighbors(n, i)?.dynamic_config().number_of_publishers(), &format!("swarm/robot/{i}/neighbors"))?;
                Pub::Neighbors(sipc::neighbors_publisher(n, i)?)
            }
            SWARM_STREAM_COMMAND => {
                taken(sipc::open_command(n, i)?.dynamic_config().number_of_publishers(), &format!("swarm/robot/{i}/command"))?;
                Pub::Command(sipc::command_publisher(n, i)?)
            }
            other => {
                return Err(Error::invalid(format!(
                    "stream {other} cannot be published by an outside program: SWARM_STREAM_ODOMETRY, _NEIGHBORS or _COMMAND"
                )))
            }
        };
        let p = SwarmPublisher { port, thread: d.thread, _node: d.node.clone() };
        *out = Box::into_raw(Box::new(p));
        Ok(())
    })
}

/// Destroys a publisher (NULL: nothing); the stream is left without a publisher.
#[no_mangle]
pub extern "C" fn swarm_publisher_destroy(publisher: *mut SwarmPublisher) {
    let _ = ffi(|| {
        if !publisher.is_null() {
            // SAFETY: created by swarm_publisher_create, not destroyed before.
            drop(unsafe { Box::from_raw(publisher) });
        }
        Ok(())
    });
}

fn read<T: Copy>(sample: *const std::ffi::c_void, size: usize, what: &str) -> Result<T> {
    if sample.is_null() {
        return Err(Error::null("sample"));
    }
    if size != std::mem::size_of::<T>() {
        return Err(Error::invalid(format!(
            "size is {size}: a {what} sample is {} bytes (sizeof(Swarm{what}); header of another version?)",
            std::mem::size_of::<T>()
        )));
    }
    // SAFETY: `size` readable bytes at `sample` (the caller's contract), any alignment; every
    // bit pattern is a valid value of the plain-data payloads.
    Ok(unsafe { std::ptr::read_unaligned(sample as *const T) })
}

/// Publishes one sample of the publisher's stream: `sample` points to a `SwarmOdometry`,
/// `SwarmNeighbors` or `SwarmCommand` of `size` = its `sizeof`. The caller sets
/// `header.sample_time_ns` (the simulated time the sample describes; a command: the control
/// tick it is for); libswarm checks the numbers, zeroes padding and unused entries, stamps
/// `seq`, `source` (the robot) and `publish_time_ns` (CLOCK_MONOTONIC), sends, then notifies
/// the same-named event service. Never blocks.
#[no_mangle]
pub extern "C" fn swarm_publish(
    publisher: *mut SwarmPublisher,
    sample: *const std::ffi::c_void,
    size: usize,
) -> SwarmStatus {
    ffi(|| {
        let p = handle(publisher, "publisher")?;
        same_thread(p.thread)?;
        match &p.port {
            Pub::Odometry(t) => t.publish(read::<Odometry>(sample, size, "Odometry")?.check()?).map(drop)?,
            Pub::Neighbors(t) => t.publish(read::<Neighbors>(sample, size, "Neighbors")?.check()?).map(drop)?,
            Pub::Command(t) => t.publish(read::<Command>(sample, size, "Command")?.check()?).map(drop)?,
        }
        Ok(())
    })
}

/// Creates a subscriber of `stream` (`SWARM_STREAM_TRUTH`, `_ODOMETRY`, `_NEIGHBORS`,
/// `_COMMAND`, `_RUN_INFO`; `robot` is ignored for truth and run info) with the service's QoS
/// and its wake-up listener. A late subscriber gets the newest sample (history 1).
#[no_mangle]
pub extern "C" fn swarm_subscriber_create(
    domain: *mut SwarmDomain,
    stream: u32,
    robot: u32,
    out: *mut *mut SwarmSubscriber,
) -> SwarmStatus {
    ffi(|| {
        let out = out_ptr(out)?;
        *out = std::ptr::null_mut();
        let d = handle(domain, "domain")?;
        same_thread(d.thread)?;
        let n = &*d.node;
        let port = match stream {
            SWARM_STREAM_TRUTH => Sub::Truth(sipc::truth_subscriber(n)?),
            SWARM_STREAM_RUN_INFO => Sub::RunInfo(sipc::run_info_subscriber(n)?),
            SWARM_STREAM_ODOMETRY => Sub::Odometry(sipc::odometry_subscriber(n, robot_index(robot)?)?),
            SWARM_STREAM_NEIGHBORS => Sub::Neighbors(sipc::neighbors_subscriber(n, robot_index(robot)?)?),
            SWARM_STREAM_COMMAND => Sub::Command(sipc::command_subscriber(n, robot_index(robot)?)?),
            other => return Err(Error::invalid(format!("stream {other} is none of the SWARM_STREAM_* values"))),
        };
        let s = SwarmSubscriber { port, thread: d.thread, tick: TickState::default(), _node: d.node.clone() };
        *out = Box::into_raw(Box::new(s));
        Ok(())
    })
}

/// Destroys a subscriber (NULL: nothing).
#[no_mangle]
pub extern "C" fn swarm_subscriber_destroy(subscriber: *mut SwarmSubscriber) {
    let _ = ffi(|| {
        if !subscriber.is_null() {
            // SAFETY: created by swarm_subscriber_create, not destroyed before.
            drop(unsafe { Box::from_raw(subscriber) });
        }
        Ok(())
    });
}

fn write_out<T: Copy>(
    out: *mut std::ffi::c_void,
    size: usize,
    what: &str,
    v: Option<T>,
    received: *mut u32,
) -> Result<()> {
    if out.is_null() {
        return Err(Error::null("out"));
    }
    if size != std::mem::size_of::<T>() {
        return Err(Error::invalid(format!("size is {size}: a {what} sample is {} bytes", std::mem::size_of::<T>())));
    }
    if let Some(v) = v {
        // SAFETY: `size` writable bytes at `out` (the caller's contract), any alignment.
        unsafe { std::ptr::write_unaligned(out as *mut T, v) };
    }
    if !received.is_null() {
        // SAFETY: a non-null `received` is writable.
        unsafe { *received = u32::from(v.is_some()) };
    }
    Ok(())
}

impl SwarmSubscriber {
    /// The newest sample into `out`; `out` and `size` checked before anything is received.
    fn latest(&self, out: *mut std::ffi::c_void, size: usize, received: *mut u32) -> Result<()> {
        fn take<T: sipc::Message>(
            s: &TopicSubscriber<T>,
            out: *mut std::ffi::c_void,
            size: usize,
            what: &str,
            received: *mut u32,
        ) -> Result<()> {
            write_out::<T>(out, size, what, None, std::ptr::null_mut())?;
            write_out(out, size, what, s.latest()?, received)
        }
        match &self.port {
            Sub::Truth(s) => take(s, out, size, "Truth", received),
            Sub::Odometry(s) => take(s, out, size, "Odometry", received),
            Sub::Neighbors(s) => take(s, out, size, "Neighbors", received),
            Sub::Command(s) => take(s, out, size, "Command", received),
            Sub::RunInfo(s) => take(s, out, size, "RunInfo", received),
        }
    }

    fn wait(&self, timeout: Duration) -> Result<bool> {
        Ok(match &self.port {
            Sub::Truth(s) => s.wait(timeout)?,
            Sub::Odometry(s) => s.wait(timeout)?,
            Sub::Neighbors(s) => s.wait(timeout)?,
            Sub::Command(s) => s.wait(timeout)?,
            Sub::RunInfo(s) => s.wait(timeout)?,
        })
    }

    fn publisher_alive(&self) -> bool {
        match &self.port {
            Sub::Truth(s) => s.publisher_alive(),
            Sub::Odometry(s) => s.publisher_alive(),
            Sub::Neighbors(s) => s.publisher_alive(),
            Sub::Command(s) => s.publisher_alive(),
            Sub::RunInfo(s) => s.publisher_alive(),
        }
    }
}

/// Receives every sample that arrived and copies the newest into `out` (`size` = the
/// stream's payload's `sizeof`); `*received` (may be NULL) = 1 if there was one, else 0 and
/// `out` is untouched. Does not wait.
#[no_mangle]
pub extern "C" fn swarm_receive_latest(
    subscriber: *mut SwarmSubscriber,
    out: *mut std::ffi::c_void,
    size: usize,
    received: *mut u32,
) -> SwarmStatus {
    ffi(|| {
        let s = handle(subscriber, "subscriber")?;
        same_thread(s.thread)?;
        s.latest(out, size, received)
    })
}

/// Waits up to `timeout_ns` for a wake-up of the subscriber's stream (at once if one is
/// pending): `SWARM_STATUS_OK` (then receive) or `SWARM_STATUS_TIMEOUT`.
#[no_mangle]
pub extern "C" fn swarm_wait(subscriber: *mut SwarmSubscriber, timeout_ns: u64) -> SwarmStatus {
    ffi(|| {
        let s = handle(subscriber, "subscriber")?;
        same_thread(s.thread)?;
        match s.wait(Duration::from_nanos(timeout_ns))? {
            true => Ok(()),
            false => Err(Error::new(SwarmStatus::Timeout, "no wake-up within the timeout")),
        }
    })
}

/// Whether the subscriber's stream has a publisher whose process lives: `*alive` = 1 or 0.
#[no_mangle]
pub extern "C" fn swarm_publisher_alive(subscriber: *mut SwarmSubscriber, alive: *mut u32) -> SwarmStatus {
    ffi(|| {
        let s = handle(subscriber, "subscriber")?;
        same_thread(s.thread)?;
        // SAFETY: a non-null `alive` is writable.
        let alive = unsafe { alive.as_mut() }.ok_or_else(|| Error::null("alive"))?;
        *alive = u32::from(s.publisher_alive());
        Ok(())
    })
}

/// Waits up to `timeout_ns` for the run's `swarm/run/info` (published once the run's outside
/// publishers exist, 50 ms before its start; served to late subscribers) and copies it into
/// `out` (`size` = `sizeof(SwarmRunInfo)`). `SWARM_STATUS_TIMEOUT` if it did not come.
#[no_mangle]
pub extern "C" fn swarm_wait_run_info(
    domain: *mut SwarmDomain,
    timeout_ns: u64,
    out: *mut std::ffi::c_void,
    size: usize,
) -> SwarmStatus {
    ffi(|| {
        let d = handle(domain, "domain")?;
        same_thread(d.thread)?;
        write_out::<RunInfo>(out, size, "RunInfo", None, std::ptr::null_mut())?;
        if d.run_info.is_none() {
            d.run_info = Some(sipc::run_info_subscriber(&d.node)?);
        }
        let sub = d.run_info.as_ref().expect("made above");
        let deadline = Instant::now() + Duration::from_nanos(timeout_ns);
        loop {
            if let Some(info) = sub.latest()? {
                return write_out(out, size, "RunInfo", Some(info), std::ptr::null_mut());
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Err(Error::new(SwarmStatus::Timeout, "swarm/run/info did not come within the timeout"));
            }
            sub.wait(left.min(SLICE))?;
        }
    })
}

/// Waits up to `timeout_ns` for the next control tick on `subscriber`, a `SWARM_STREAM_TRUTH`
/// or `SWARM_STREAM_ODOMETRY` one (the world publishes both): the newest sample whose
/// `header.sample_time_ns` is a multiple of `control_period_ns` (from `SwarmRunInfo`) and later
/// than the tick this call returned last on this subscriber; copies it into `out` (`size` =
/// `sizeof(SwarmTruth)` or `sizeof(SwarmOdometry)`). In lock-step the world then waits at that
/// tick for the run's answers (neighbours, commands). `SWARM_STATUS_ENDED` once the service,
/// which had a publisher, has none whose process lives (the run is over: leave),
/// `SWARM_STATUS_TIMEOUT` if no new tick came.
#[no_mangle]
pub extern "C" fn swarm_wait_tick(
    subscriber: *mut SwarmSubscriber,
    control_period_ns: u64,
    timeout_ns: u64,
    out: *mut std::ffi::c_void,
    size: usize,
) -> SwarmStatus {
    ffi(|| {
        let s = handle(subscriber, "subscriber")?;
        same_thread(s.thread)?;
        if control_period_ns == 0 {
            return Err(Error::invalid("control_period_ns is 0 (take it from SwarmRunInfo)"));
        }
        let deadline = Instant::now() + Duration::from_nanos(timeout_ns);
        match &s.port {
            Sub::Truth(sub) => {
                write_out::<Truth>(out, size, "Truth", None, std::ptr::null_mut())?;
                s.tick.next(sub, control_period_ns, deadline, out, size, "Truth")
            }
            Sub::Odometry(sub) => {
                write_out::<Odometry>(out, size, "Odometry", None, std::ptr::null_mut())?;
                s.tick.next(sub, control_period_ns, deadline, out, size, "Odometry")
            }
            _ => Err(Error::invalid("swarm_wait_tick needs a SWARM_STREAM_TRUTH or SWARM_STREAM_ODOMETRY subscriber")),
        }
    })
}

impl TickState {
    fn next<T: sipc::Message>(
        &mut self,
        sub: &TopicSubscriber<T>,
        period_ns: u64,
        deadline: Instant,
        out: *mut std::ffi::c_void,
        size: usize,
        what: &str,
    ) -> Result<()> {
        loop {
            let mut tick = None;
            let last = self.last_tick;
            sub.drain(|t| {
                let at = t.header().sample_time_ns;
                if at.is_multiple_of(period_ns) && last.is_none_or(|l| at > l) {
                    tick = Some(*t);
                }
            })?;
            if let Some(t) = tick {
                self.last_tick = Some(t.header().sample_time_ns);
                return write_out(out, size, what, Some(t), std::ptr::null_mut());
            }
            let alive = sub.publisher_alive();
            self.seen_publisher |= alive;
            if self.seen_publisher && !alive {
                return Err(Error::new(
                    SwarmStatus::Ended,
                    format!("the run is over: {} has no publisher any more", sub.service()),
                ));
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Err(Error::new(SwarmStatus::Timeout, "no sample of a new control tick within the timeout"));
            }
            sub.wait(left.min(SLICE))?;
        }
    }
}
