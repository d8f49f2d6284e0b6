//! `swarm run --foxglove [ADDR]`: a Foxglove WebSocket server (the Foxglove SDK, subprotocol
//! `foxglove.sdk.v1`) that carries the run's scene and each robot's plot values while it goes.

use std::net::SocketAddr;
use std::sync::Arc;

use anyhow::Context as _;
use foxglove::schemas::SceneUpdate;
use foxglove::{
    Channel, ChannelBuilder, Context, PartialMetadata, RawChannel, Schema, WebSocketServer, WebSocketServerHandle,
};

use swarm_record::view::frame::Frame;
use swarm_record::view::scene::{robot_topic, SceneBase, SCENE_TOPIC, TUBE_TOPIC};
use swarm_record::view::ROBOT_VALUES_SCHEMA;

/// Default address of the live Foxglove server.
pub const DEFAULT_ADDR: &str = "127.0.0.1:8765";

/// The schema of the robot value channels.
pub fn robot_values_schema() -> Schema {
    Schema::new("swarm.RobotLive", "jsonschema", ROBOT_VALUES_SCHEMA.as_bytes().to_vec())
}

/// A running Foxglove server with the run's channels.
pub struct FoxgloveLive {
    server: WebSocketServerHandle,
    scene: Channel<SceneUpdate>,
    tube: Channel<SceneUpdate>,
    /// Log time of the last tube message.
    tube_sent_ns: std::sync::atomic::AtomicU64,
    robots: Vec<Arc<RawChannel>>,
    base: SceneBase,
    /// The SDK context the channels and the server share (channels close when it is dropped).
    _ctx: Arc<Context>,
}

impl FoxgloveLive {
    /// Serves on `addr` (port 0: any free port) the scene and `robots` robot channels.
    pub fn start(addr: SocketAddr, base: SceneBase, robots: usize) -> anyhow::Result<Self> {
        let ctx = Context::new();
        let server = WebSocketServer::new()
            .name("swarm")
            .context(&ctx)
            .bind(addr.ip().to_string(), addr.port())
            .start_blocking()
            .with_context(|| format!("cannot serve Foxglove on {addr}"))?;
        let scene = ChannelBuilder::new(SCENE_TOPIC).context(&ctx).build::<SceneUpdate>();
        let tube = ChannelBuilder::new(TUBE_TOPIC).context(&ctx).build::<SceneUpdate>();
        let robots = (0..robots)
            .map(|i| {
                ChannelBuilder::new(robot_topic(i))
                    .context(&ctx)
                    .message_encoding("json")
                    .schema(robot_values_schema())
                    .build_raw()
                    .context("cannot create a Foxglove channel")
            })
            .collect::<anyhow::Result<_>>()?;
        Ok(FoxgloveLive { server, scene, tube, tube_sent_ns: 0.into(), robots, base, _ctx: ctx })
    }

    /// The port it listens on.
    pub fn port(&self) -> u16 {
        self.server.port()
    }

    /// Sends `frame` to every client, stamped `log_ns` (Unix ns).
    pub fn log(&self, frame: &Frame, log_ns: u64) {
        // the tube twice a second: a client that joins late gets it within half a second
        let last = self.tube_sent_ns.load(std::sync::atomic::Ordering::Relaxed);
        if log_ns >= last + 500_000_000 || last == 0 {
            self.tube.log_with_time(&self.base.tube(log_ns), log_ns);
            self.tube_sent_ns.store(log_ns, std::sync::atomic::Ordering::Relaxed);
        }
        self.scene.log_with_time(&self.base.scene(frame, log_ns), log_ns);
        for (i, ch) in self.robots.iter().enumerate().take(frame.robots.len()) {
            if ch.has_sinks() {
                ch.log_with_meta(&self.base.robot_values(frame, i), PartialMetadata { log_time: Some(log_ns) });
            }
        }
    }

    /// Stops the server and waits for it.
    pub fn stop(self) {
        self.server.stop().wait_blocking();
    }
}
