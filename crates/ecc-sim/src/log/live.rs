//! A live view of a log while it is written: the Foxglove SDK's WebSocket server (subprotocol
//! `foxglove.sdk.v1`, the successor of `foxglove.websocket.v1`; Foxglove's "Open connection →
//! Foxglove WebSocket") serving the log's own channels.
//!
//! [`LiveServer::tee`] is a [`Tee`] for [`McapLogger::set_tee`](super::McapLogger::set_tee): each
//! channel the log adds is advertised with the same topic, JSON Schema and JSON encoding, and each
//! message the log writes is served with the same bytes and log time — decimated to what a viewer
//! needs: a signal at most every [`LiveRates::signal`] of log time, the stick figure (`/walker`,
//! `/tf`) every [`LiveRates::scene`]; events, steps, faults and the outcome all of them. The tee
//! runs on the logger's thread and never blocks on a client: the SDK queues each client's messages
//! and drops the oldest when a client falls behind (its `message_backlog_size`).
//!
//! Every channel is declared before the server accepts its first client
//! ([`LiveServer::start`]'s `channels`, from [`McapLogger::channels`](super::McapLogger::channels)
//! of the run's log): a client then learns them all in the advertisements of its connection,
//! sent before the server reads anything from it. A channel created while a client is connected
//! is advertised to it before the server records that it did (foxglove 0.30's
//! `ConnectedClient::advertise_channels`: the advertisement is queued, then the channel entered
//! in the client's map), so a client that subscribes at once — as Foxglove does — is refused
//! with "Unknown channel ID" when the logger's thread is preempted between the two, and never
//! gets that channel: 3 runs of 64 beside three CPU hogs on two cores lost `/hw_events` so. And
//! such a channel's first message (a log's first heel strike, its one `/loop_report`) went out
//! before any client could have subscribed. A topic the log adds that was not declared is still
//! served, with that risk.
//!
//! Why the log's hand-written JSON schemas rather than the SDK's typed ones
//! (`foxglove::schemas::SceneUpdate`, `FrameTransform`): the typed channels encode protobuf,
//! while every channel of the file is JSON, so that a user's script reads any of them with one
//! `json.loads`; serving the file's own bytes keeps the live view and the file identical, which
//! the tests check message for message.

use std::collections::HashMap;
use std::sync::Arc;
use std::time::{Duration, Instant};

use foxglove::{
    ChannelBuilder, Context, PartialMetadata, RawChannel, Schema, WebSocketServer, WebSocketServerHandle,
};

use super::logger::{ChannelSpec, Tee};

/// Decimation of the live view, in log time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LiveRates {
    /// Least time between two messages of a signal channel (default 10 ms: 100 Hz).
    pub signal: Duration,
    /// Least time between two stick figures (default 33 ms: 30 Hz).
    pub scene: Duration,
}

impl Default for LiveRates {
    fn default() -> Self {
        Self {
            signal: Duration::from_millis(10),
            scene: Duration::from_millis(33),
        }
    }
}

/// Why the live view could not start.
#[derive(Debug, thiserror::Error)]
#[error("cannot serve the live view on {addr}: {message}")]
pub struct LiveError {
    /// The address asked for.
    pub addr: String,
    /// What the server said.
    pub message: String,
}

/// The running WebSocket server (module docs).
pub struct LiveServer {
    ctx: Arc<Context>,
    handle: Option<WebSocketServerHandle>,
    rates: LiveRates,
    /// The host as given (brackets of an IPv6 address kept), for [`Self::url`].
    host: String,
}

/// A JSON channel of `topic` on `ctx`; the same channel when one with that topic and schema is
/// there already (the SDK's rule), so that the log's channels meet the ones declared.
fn json_channel(
    ctx: &Arc<Context>,
    topic: &str,
    schema_name: &str,
    schema: &str,
) -> Result<Arc<RawChannel>, foxglove::FoxgloveError> {
    ChannelBuilder::new(topic)
        .context(ctx)
        .message_encoding("json")
        .schema(Schema::new(schema_name, "jsonschema", schema.as_bytes().to_vec()))
        .build_raw()
}

impl LiveServer {
    /// Serves on `addr` (`host:port`; port 0 picks a free one, [`Self::port`] says which), as
    /// `name` in the viewer's connection list, the `channels` of the log to come declared
    /// before the first client can connect (module docs).
    ///
    /// # Errors
    /// [`LiveError`] for an address that does not parse or cannot be bound, or a channel the
    /// SDK refuses.
    pub fn start(
        addr: &str,
        name: &str,
        rates: LiveRates,
        channels: &[ChannelSpec],
    ) -> Result<Self, LiveError> {
        let err = |message: String| LiveError {
            addr: addr.to_owned(),
            message,
        };
        let (host, port) = addr
            .rsplit_once(':')
            .ok_or_else(|| err("expected HOST:PORT, e.g. 127.0.0.1:8765".into()))?;
        let port: u16 = port
            .parse()
            .map_err(|_| err(format!("`{port}` is not a port number")))?;
        let ctx = Context::new();
        // The context keeps what it is given: the log's own channels meet these.
        for c in channels {
            json_channel(&ctx, &c.topic, &c.schema_name, &c.schema)
                .map_err(|e| err(format!("channel {}: {e}", c.topic)))?;
        }
        let handle = WebSocketServer::new()
            .name(name)
            .bind(host.trim_start_matches('[').trim_end_matches(']'), port)
            .context(&ctx)
            // A second of a fast channel per client; a client slower than that loses the
            // oldest messages, the logger never waits.
            .message_backlog_size(1024)
            .start_blocking()
            .map_err(|e| err(e.to_string()))?;
        Ok(Self {
            ctx,
            handle: Some(handle),
            rates,
            host: host.to_owned(),
        })
    }

    /// The address a viewer connects to, `ws://HOST:PORT` (the port bound, also when 0 was
    /// asked for).
    pub fn url(&self) -> String {
        format!("ws://{}:{}", self.host, self.port())
    }

    /// The port served.
    pub fn port(&self) -> u16 {
        self.handle.as_ref().map_or(0, WebSocketServerHandle::port)
    }

    /// Clients connected now.
    pub fn clients(&self) -> usize {
        self.handle
            .as_ref()
            .map_or(0, WebSocketServerHandle::client_count)
    }

    /// A tee for the logger whose channels this server serves. With `pace = Some(speed)` the
    /// tee holds each message back until `(log_time - first log_time) / speed` of wall time has
    /// passed since the first: a simulation played in real time (`speed = 1`), in waits of at
    /// most 20 ms, each after asking `stop` (once it answers true, pacing ends: Ctrl-C is not
    /// held up by a slow replay). The hardware loop is real time already and passes `None`.
    pub fn tee(&self, pace: Option<f64>, stop: fn() -> bool) -> Box<dyn Tee> {
        Box::new(LiveTee {
            ctx: Arc::clone(&self.ctx),
            rates: self.rates,
            chans: HashMap::new(),
            pace: pace.filter(|s| s.is_finite() && *s > 0.0),
            stop,
            t0: None,
        })
    }

    /// Stops serving, after giving connected clients a moment for the last messages (the
    /// outcome, the loop's report); they are then disconnected.
    pub fn stop(mut self) {
        if self.clients() > 0 {
            std::thread::sleep(Duration::from_millis(250));
        }
        self.shut_down();
    }

    /// Stops the server and waits at most a second for its connections to close: a client that
    /// reads nothing holds its connection's task until its socket drains, which may be never,
    /// and must not hold up the program's exit (its task ends with the process).
    fn shut_down(&mut self) {
        if let Some(h) = self.handle.take() {
            let tasks = h.stop();
            let (tx, rx) = std::sync::mpsc::channel();
            let waiter = std::thread::Builder::new()
                .name("ecc-live-stop".into())
                .spawn(move || {
                    tasks.wait_blocking();
                    let _ = tx.send(());
                });
            if waiter.is_ok() {
                let _ = rx.recv_timeout(Duration::from_secs(1));
            }
        }
    }
}

impl Drop for LiveServer {
    fn drop(&mut self) {
        self.shut_down();
    }
}

struct LiveChan {
    chan: Arc<RawChannel>,
    every_ns: u64,
    last_ns: Option<u64>,
}

struct LiveTee {
    ctx: Arc<Context>,
    rates: LiveRates,
    chans: HashMap<u16, LiveChan>,
    pace: Option<f64>,
    stop: fn() -> bool,
    /// The first message's log time and wall time, for pacing.
    t0: Option<(u64, Instant)>,
}

impl LiveTee {
    /// How often `topic` is served (0: every message). The per-sample signals of the compass
    /// log, of the kneed biped's (`/kneed/...`) and of the hardware loop are decimated; what
    /// happens seldom (events, steps, heel strikes, faults, the outcome, the report) is served
    /// whole.
    fn every(&self, topic: &str) -> Duration {
        let own = topic.strip_prefix("/kneed").unwrap_or(topic);
        match own {
            "/walker" | "/tf" => self.rates.scene,
            "/joint_state" | "/torque" | "/energy" | "/contact" | "/loop" | "/reference" | "/motors"
            | "/virtual_robot" => self.rates.signal,
            _ => Duration::ZERO,
        }
    }
}

impl Tee for LiveTee {
    fn channel(&mut self, id: u16, topic: &str, schema_name: &str, schema: &str) {
        let every_ns = u64::try_from(self.every(topic).as_nanos()).unwrap_or(u64::MAX);
        // A topic the SDK refuses is left out of the live view; the file still has it.
        if let Ok(chan) = json_channel(&self.ctx, topic, schema_name, schema) {
            self.chans.insert(
                id,
                LiveChan {
                    chan,
                    every_ns,
                    last_ns: None,
                },
            );
        }
    }

    fn message(&mut self, id: u16, log_time_ns: u64, data: &[u8]) {
        let Some(c) = self.chans.get_mut(&id) else {
            return;
        };
        // Messages of one instant (the two transforms of a figure) go together.
        let due = match c.last_ns {
            None => true,
            Some(last) => log_time_ns == last || log_time_ns >= last.saturating_add(c.every_ns),
        };
        if !due {
            return;
        }
        c.last_ns = Some(log_time_ns);
        if let Some(speed) = self.pace {
            let (ns0, wall0) = *self.t0.get_or_insert((log_time_ns, Instant::now()));
            let ahead = log_time_ns.saturating_sub(ns0) as f64 * 1e-9 / speed;
            let due_at = wall0 + Duration::from_secs_f64(ahead.min(1e9));
            loop {
                if (self.stop)() {
                    self.pace = None;
                    break;
                }
                let now = Instant::now();
                if due_at <= now {
                    break;
                }
                std::thread::sleep((due_at - now).min(Duration::from_millis(20)));
            }
        }
        c.chan.log_with_meta(
            data,
            PartialMetadata {
                log_time: Some(log_time_ns),
            },
        );
    }
}
