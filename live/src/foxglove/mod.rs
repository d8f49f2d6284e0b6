//! `swarm run --foxglove [ADDR]`: a Foxglove WebSocket server (the Foxglove SDK, subprotocol
//! `foxglove.sdk.v1`) that carries the run's scene and each robot's plot values while it goes.
//! The SDK serves on a private loopback port behind [`gate`], which bounds the clients and their
//! handshakes; both run on a runtime of this module's own, so that a stop waits at most
//! [`STOP_GRACE`] for clients to close and then drops them.

mod gate;

use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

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

/// How long a stop waits for the clients to close before it drops them.
pub const STOP_GRACE: Duration = Duration::from_millis(500);

/// The schema of the robot value channels.
pub fn robot_values_schema() -> Schema {
    Schema::new("swarm.RobotLive", "jsonschema", ROBOT_VALUES_SCHEMA.as_bytes().to_vec())
}

/// A running Foxglove server with the run's channels.
pub struct FoxgloveLive {
    server: WebSocketServerHandle,
    /// The public address (the gate's).
    addr: SocketAddr,
    /// Turns true to end the gate.
    stop_gate: tokio::sync::watch::Sender<bool>,
    rt: tokio::runtime::Runtime,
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
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .thread_name("swarm-foxglove")
            .enable_all()
            .build()
            .context("cannot start the Foxglove server's runtime")?;
        let listener = rt.block_on(tokio::net::TcpListener::bind(addr)).with_context(|| {
            format!("cannot serve Foxglove on {addr} (is the port taken? --foxglove 127.0.0.1:0 picks a free one)")
        })?;
        let public = listener.local_addr()?;
        let ctx = Context::new();
        let server = WebSocketServer::new()
            .name("swarm")
            .context(&ctx)
            .tokio_runtime(rt.handle())
            .bind("127.0.0.1", 0)
            .start_blocking()
            .context("cannot start the Foxglove server on a loopback port")?;
        let inner = SocketAddr::from(([127, 0, 0, 1], server.port()));
        let (stop_gate, stopped) = tokio::sync::watch::channel(false);
        rt.spawn(gate::serve(listener, inner, stopped));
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
        Ok(FoxgloveLive {
            server,
            addr: public,
            stop_gate,
            rt,
            scene,
            tube,
            tube_sent_ns: 0.into(),
            robots,
            base,
            _ctx: ctx,
        })
    }

    /// The port it listens on.
    pub fn port(&self) -> u16 {
        self.addr.port()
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

    /// Stops the server: closes the gate and every connection through it, gives the clients
    /// [`STOP_GRACE`] to close, then drops them; never waits on a client longer.
    pub fn stop(self) {
        let _ = self.stop_gate.send(true);
        let shutdown = self.server.stop();
        // a handle dropped unfinished aborts the remaining client tasks
        let _ = self.rt.block_on(tokio::time::timeout(STOP_GRACE, shutdown.wait()));
        self.rt.shutdown_timeout(STOP_GRACE);
    }
}
