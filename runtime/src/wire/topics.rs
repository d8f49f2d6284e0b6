//! Service names (docs/MODEL.md §6), their QoS and the domain naming: the numbers every participant of a
//! run must request, as plain constants (no iceoryx2 here; [`crate::ipc::services`] opens the
//! services with them).
//!
//! Creator and openers always request identical QoS whoever comes first (iceoryx2 checks an
//! opener's values as minimums against the creator's, and safe overflow must match exactly). A
//! foreign participant (C, C++, Python) must request the same numbers.

use super::msg::{Command, Neighbors, Odometry, Truth, MAX_ROBOTS};

/// QoS of a publish-subscribe service (what the creator fixes; see the iceoryx2 builder).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PubSubQos {
    /// Publishers at once (1: a second one is refused).
    pub max_publishers: usize,
    /// Subscribers at once.
    pub max_subscribers: usize,
    /// Nodes (≈ processes) that may have the service open at once.
    pub max_nodes: usize,
    /// Samples a late-joining subscriber gets from the publisher (delivered on the publisher's
    /// next send).
    pub history_size: usize,
    /// Largest subscriber queue (samples not yet received).
    pub subscriber_max_buffer_size: usize,
    /// Samples a subscriber may hold at once.
    pub subscriber_max_borrowed_samples: usize,
    /// Samples a publisher may have loaned at once (a port setting, the same for all).
    pub publisher_max_loaned_samples: usize,
    /// Safe overflow: a full subscriber queue drops its oldest sample; the publisher never blocks.
    pub safe_overflow: bool,
}

impl PubSubQos {
    /// Samples preallocated per publisher (iceoryx2 0.10
    /// `required_amount_of_samples_per_data_segment`):
    /// `max_subscribers · (buffer + borrowed) + history + loaned`.
    pub const fn samples_per_publisher(&self) -> usize {
        self.max_subscribers * (self.subscriber_max_buffer_size + self.subscriber_max_borrowed_samples)
            + self.history_size
            + self.publisher_max_loaned_samples
    }
}

/// Samples one publisher may have loaned at once (the bundles loan one at a time).
pub const PUBLISHER_MAX_LOANED_SAMPLES: usize = 2;

/// Nodes of a full run: one agent per robot plus world, relative sensor, launcher, recorder and
/// tools (margin 16).
pub const RUN_MAX_NODES: usize = MAX_ROBOTS + 16;

/// Subscriber queue of the per-step topics (truth, odometry, and neighbours, which a realtime
/// sensor publishes every step): the samples a recorder can fall behind by without losing one. A lockstep world publishes up to this many steps between two
/// recorder reports ([`RECORDER_WINDOW_STEPS`]); a realtime recorder drains every
/// 10 ms, well inside it.
pub const STEP_TOPIC_BUFFER: usize = 64;

/// Steps a lockstep world may publish beyond the recorder's last report before it waits for the
/// next one (one less than the queue, for the final truth sample).
pub const RECORDER_WINDOW_STEPS: u64 = STEP_TOPIC_BUFFER as u64 - 1;

/// QoS of `swarm/world/truth`: one publisher (the world); subscribed by the relative sensor, a
/// recorder, the launcher and inspection tools; any process of a run may open it.
pub const TRUTH_QOS: PubSubQos = PubSubQos {
    max_publishers: 1,
    max_subscribers: 8,
    max_nodes: RUN_MAX_NODES,
    history_size: 1,
    subscriber_max_buffer_size: STEP_TOPIC_BUFFER,
    subscriber_max_borrowed_samples: 2,
    publisher_max_loaned_samples: PUBLISHER_MAX_LOANED_SAMPLES,
    safe_overflow: true,
};

/// QoS of `swarm/robot/{i}/command` (and the base of the other per-robot topics): exactly one
/// publisher; subscribed by the world, a recorder and echo/inspection tools.
pub const ROBOT_TOPIC_QOS: PubSubQos = PubSubQos {
    max_publishers: 1,
    max_subscribers: 8,
    max_nodes: 16,
    history_size: 1,
    subscriber_max_buffer_size: 16,
    subscriber_max_borrowed_samples: 2,
    publisher_max_loaned_samples: PUBLISHER_MAX_LOANED_SAMPLES,
    safe_overflow: true,
};

/// QoS of `swarm/robot/{i}/odometry` (published every physics step): [`ROBOT_TOPIC_QOS`] with
/// the queue of the per-step topics, so that a recorder can fall [`STEP_TOPIC_BUFFER`] steps
/// behind.
pub const ODOMETRY_QOS: PubSubQos = PubSubQos { subscriber_max_buffer_size: STEP_TOPIC_BUFFER, ..ROBOT_TOPIC_QOS };

/// QoS of `swarm/robot/{i}/neighbors` (published every physics step in realtime): the queue of
/// the per-step topics; 4 subscribers (the agent, a recorder, two tools) keep the shared memory of
/// a 100-robot run small.
pub const NEIGHBORS_QOS: PubSubQos =
    PubSubQos { subscriber_max_buffer_size: STEP_TOPIC_BUFFER, max_subscribers: 4, ..ROBOT_TOPIC_QOS };

/// QoS of `swarm/recorder/progress`: one publisher (the recorder); read by the world (lockstep)
/// and tools. Latest value matters only.
pub const RECORDER_PROGRESS_QOS: PubSubQos = PubSubQos {
    max_publishers: 1,
    max_subscribers: 4,
    max_nodes: 16,
    history_size: 1,
    subscriber_max_buffer_size: 4,
    subscriber_max_borrowed_samples: 2,
    publisher_max_loaned_samples: PUBLISHER_MAX_LOANED_SAMPLES,
    safe_overflow: true,
};

/// QoS of `swarm/run/info`: one publisher (the launcher), any process of a run may read it;
/// history 1, so a subscriber that comes late gets the run's one sample (the launcher repeats
/// it to late subscribers, see `TopicPublisher::serve_late_subscribers`).
pub const RUN_INFO_QOS: PubSubQos = PubSubQos {
    max_publishers: 1,
    max_subscribers: 16,
    max_nodes: RUN_MAX_NODES,
    history_size: 1,
    subscriber_max_buffer_size: 2,
    subscriber_max_borrowed_samples: 2,
    publisher_max_loaned_samples: PUBLISHER_MAX_LOANED_SAMPLES,
    safe_overflow: true,
};

/// QoS of an event (wake-up) service.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EventQos {
    /// Notifiers at once.
    pub max_notifiers: usize,
    /// Listeners at once.
    pub max_listeners: usize,
    /// Nodes that may have the service open at once.
    pub max_nodes: usize,
    /// Largest event id.
    pub event_id_max_value: usize,
}

/// QoS of every event service (one beside each topic, same name): the same for all so that
/// [`open_event`] needs only the name.
pub const EVENT_QOS: EventQos =
    EventQos { max_notifiers: 8, max_listeners: 16, max_nodes: RUN_MAX_NODES, event_id_max_value: 255 };

/// Name of the truth topic.
pub const TRUTH_SERVICE: &str = "swarm/world/truth";
/// Name of the run's information topic (start time, step parameters).
pub const RUN_INFO_SERVICE: &str = "swarm/run/info";
/// Name of the recorder's progress topic.
pub const RECORDER_PROGRESS_SERVICE: &str = "swarm/recorder/progress";
/// Name of the event service on which a lockstep world asks the recorder to catch up.
pub const RECORDER_WAKE_SERVICE: &str = "swarm/recorder/wake";

/// Which per-robot topic.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum RobotTopic {
    /// `swarm/robot/{i}/odometry`
    Odometry,
    /// `swarm/robot/{i}/neighbors`
    Neighbors,
    /// `swarm/robot/{i}/command`
    Command,
}

impl RobotTopic {
    /// Last path element of the service name.
    pub const fn suffix(self) -> &'static str {
        match self {
            RobotTopic::Odometry => "odometry",
            RobotTopic::Neighbors => "neighbors",
            RobotTopic::Command => "command",
        }
    }
}

/// `swarm/robot/{robot}/{topic}` as text (no range check).
pub fn robot_service_str(topic: RobotTopic, robot: usize) -> String {
    format!("swarm/robot/{robot}/{}", topic.suffix())
}

/// Bytes one sample of payload `T` takes in a publisher's data segment, as measured with
/// iceoryx2 0.10.0: its 48-byte sample header (node id, publisher id, element count, payload
/// offset) plus the payload, rounded up to 8, plus 4 bytes of pool management.
pub const fn sample_bytes(payload_size: usize) -> usize {
    (48 + payload_size).div_ceil(8) * 8 + 4
}

/// Bytes of one publisher's data segment: `samples_per_publisher · sample_bytes + 150`
/// (matches iceoryx2 0.10.0 byte for byte for the four payloads, see the tests).
pub const fn data_segment_bytes(qos: &PubSubQos, payload_size: usize) -> usize {
    qos.samples_per_publisher() * sample_bytes(payload_size) + 150
}

/// Shared memory of the data segments of a run of `robots` robots: one publisher each on truth
/// and on every robot's odometry, neighbors and command. The data segments dominate; the
/// management objects (per service, port and connection, ≈ 15 % on top for 100 robots) are not
/// included.
pub const fn estimated_shm_bytes(robots: usize) -> usize {
    use core::mem::size_of;
    data_segment_bytes(&TRUTH_QOS, size_of::<Truth>())
        + robots
            * (data_segment_bytes(&ODOMETRY_QOS, size_of::<Odometry>())
                + data_segment_bytes(&NEIGHBORS_QOS, size_of::<Neighbors>())
                + data_segment_bytes(&ROBOT_TOPIC_QOS, size_of::<Command>()))
}

// ---- domains (what `ipc::domain_config` sets; see docs/CONTRACT.md) ----

/// Domain of a run when none is given.
pub const DEFAULT_DOMAIN: &str = "swarm";

/// Longest domain name. The name goes into the iceoryx2 root path, and the event services'
/// Unix-socket paths under it must stay within the kernel's 108-byte limit: measured, 21
/// characters work and 22 fail with `ResourceCreationFailed` on the listener.
pub const MAX_DOMAIN_LEN: usize = 20;

/// Directory under which every domain's iceoryx2 root directory lives: on tmpfs (`/dev/shm`),
/// because iceoryx2 writes and fsyncs a file per node and per service there, which on a disk
/// (`/tmp` on ext4) cost a 128-robot run ~0.7 s of the world's and ~0.3 s of the sensor's
/// start-up CPU and most of its 10 s wall time (docs/PERFORMANCE.md). As long as
/// `/tmp/iceoryx2/`, so [`MAX_DOMAIN_LEN`] still holds.
pub const DOMAIN_ROOT_BASE: &str = "/dev/shm/iox2/";
