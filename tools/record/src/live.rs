//! The live view: the recording's channels (every service's raw values, the scene, the frames,
//! the plots and the journal) served over the Foxglove WebSocket protocol, so a person opens Foxglove at
//! `ws://127.0.0.1:8765` and watches the workcell.
//!
//! Read-only by construction: the server offers no capability (no client publishing, no
//! services, no parameters), so a client that advertises a channel to publish is refused with
//! an error status and nothing it sends reaches the pipeline. Each client has a bounded queue
//! that drops its oldest messages when the client is slow; logging never waits for a client.

use std::collections::HashMap;
use std::sync::Arc;

use foxglove::{
    Context, PartialMetadata, RawChannel, Schema, WebSocketServer, WebSocketServerHandle,
};

use crate::format::{
    JOURNAL_SCHEMA, JOURNAL_TOPIC, RAW_ENCODING, SCHEMA_ENCODING, Topic, journal_schema_data,
};
use crate::view::{ViewMessage, view_channels};

/// The live view's default port (Foxglove's own default).
pub const DEFAULT_PORT: u16 = 8765;
/// It listens on this host only: the workcell PC itself (an SSH tunnel for anyone else).
pub const HOST: &str = "127.0.0.1";
/// Messages queued per client before its oldest are dropped (a second of the busiest channels).
const CLIENT_BACKLOG: usize = 2048;

/// Why the live view did not start.
#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    /// The port could not be bound (in use, or not allowed).
    #[error("the live view cannot listen on {HOST}:{port}: {why}")]
    Bind { port: u16, why: String },
    /// A channel could not be made.
    #[error("live channel {topic}: {why}")]
    Channel { topic: String, why: String },
}

/// A running live view.
pub struct Live {
    /// Kept for the server's life: the channels and the server hang off it.
    _context: Arc<Context>,
    server: Option<WebSocketServerHandle>,
    services: HashMap<Topic, Arc<RawChannel>>,
    view: HashMap<&'static str, Arc<RawChannel>>,
    journal: Arc<RawChannel>,
}

fn raw_channel(
    ctx: &Arc<Context>,
    topic: &str,
    encoding: &str,
    schema: Schema,
) -> Result<Arc<RawChannel>, LiveError> {
    ctx.channel_builder(topic)
        .message_encoding(encoding)
        .schema(schema)
        .build_raw()
        .map_err(|e| LiveError::Channel {
            topic: topic.to_owned(),
            why: e.to_string(),
        })
}

impl Live {
    /// Starts serving on [`HOST`]:`port` (0: any free port) the channels of the pipeline
    /// `instance`.
    pub fn start(port: u16, instance: &str) -> Result<Self, LiveError> {
        let ctx = Context::new();
        let mut services = HashMap::new();
        for topic in Topic::all() {
            let schema = Schema::new(
                topic.schema_name(),
                SCHEMA_ENCODING,
                topic.schema_data().into_bytes(),
            );
            services.insert(
                topic,
                raw_channel(&ctx, &topic.name(), RAW_ENCODING, schema)?,
            );
        }
        let mut view = HashMap::new();
        for c in view_channels() {
            view.insert(
                c.topic,
                raw_channel(&ctx, c.topic, c.message_encoding, c.schema)?,
            );
        }
        let journal = raw_channel(
            &ctx,
            JOURNAL_TOPIC,
            "json",
            Schema::new(
                JOURNAL_SCHEMA,
                "jsonschema",
                journal_schema_data().into_bytes(),
            ),
        )?;
        let server = WebSocketServer::new()
            .context(&ctx)
            .name(format!("ArUcoGlide {instance} (read-only)"))
            .bind(HOST, port)
            .capabilities([])
            .message_backlog_size(CLIENT_BACKLOG);
        // The server's threads (the foxglove crate's runtime, made when the first server starts)
        // inherit the policy of the thread that starts it. The recorder runs at a real-time
        // priority (start.sh) so it never loses messages; serving clients must not, or it would
        // take the cores from the camera and the detector. So it is started from a thread on the
        // normal scheduler.
        let server = std::thread::scope(|scope| {
            scope
                .spawn(|| {
                    glide_runtime::stage::this_thread_on_normal_scheduler();
                    server.start_blocking()
                })
                .join()
        })
        .map_err(|_| LiveError::Bind {
            port,
            why: "the server's start panicked".into(),
        })?
        .map_err(|e| LiveError::Bind {
            port,
            why: e.to_string(),
        })?;
        Ok(Self {
            _context: ctx,
            server: Some(server),
            services,
            view,
            journal,
        })
    }

    /// The port it listens on.
    pub fn port(&self) -> u16 {
        self.server.as_ref().map_or(0, WebSocketServerHandle::port)
    }

    /// A service's value, to the clients subscribed to it.
    pub fn service(&self, topic: Topic, bytes: &[u8], t_ns: u64) {
        if let Some(channel) = self.services.get(&topic).filter(|c| c.has_sinks()) {
            channel.log_with_meta(
                bytes,
                PartialMetadata {
                    log_time: Some(t_ns),
                },
            );
        }
    }

    /// Whether any client is subscribed to a view channel (the view need not be drawn if not).
    pub fn wants_view(&self) -> bool {
        self.view.values().any(|c| c.has_sinks())
    }

    /// A view message, to the clients subscribed to its channel.
    pub fn view(&self, message: &ViewMessage, t_ns: u64) {
        if let Some(channel) = self.view.get(message.topic()).filter(|c| c.has_sinks()) {
            channel.log_with_meta(
                &message.encode(),
                PartialMetadata {
                    log_time: Some(t_ns),
                },
            );
        }
    }

    /// A journal line (a JSON event with `t_ns`), to the clients subscribed to the journal.
    pub fn journal_line(&self, line: &str) {
        if !self.journal.has_sinks() {
            return;
        }
        let t_ns = serde_json::from_str::<serde_json::Value>(line)
            .ok()
            .and_then(|v| v["t_ns"].as_u64());
        self.journal
            .log_with_meta(line.as_bytes(), PartialMetadata { log_time: t_ns });
    }

    /// Closes every connection and stops the server.
    pub fn stop(mut self) {
        if let Some(server) = self.server.take() {
            server.stop().wait_blocking();
        }
    }
}
