//! The live view: the log's channels served over the Foxglove WebSocket protocol, by the
//! `foxglove` crate's server.
//!
//! A [`LiveServer`] owns the server and a context of its own (not the crate's global one). The
//! logger's writer thread publishes every message it writes to the file on a channel of the
//! same topic, schema and encoding (see [`Logger::create_live`](super::Logger::create_live)),
//! so the control loop's side is unchanged: records reach the writer through the bounded,
//! lock-free queue, and a full queue drops and counts them. Publishing never waits either: the
//! server hands each message to a bounded queue per client, and a client that does not read
//! loses the oldest messages of its queue ([`LiveServer::CLIENT_BACKLOG`]) instead of slowing
//! the writer.
//!
//! The server runs on a one-thread tokio runtime of its own, so that it takes one core's worth
//! of threads at most (the default runtime starts one worker per core, competing with the
//! control loop).

use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use foxglove::{Context, PartialMetadata, RawChannel, Schema, WebSocketServerHandle};

/// Where `--foxglove` serves without an address: loopback only.
pub const DEFAULT_ADDR: &str = "127.0.0.1:8765";

/// A Foxglove WebSocket server for one run.
pub struct LiveServer {
    ctx: Arc<Context>,
    handle: Option<WebSocketServerHandle>,
    runtime: Option<tokio::runtime::Runtime>,
    addr: SocketAddr,
    published: Arc<AtomicU64>,
}

impl std::fmt::Debug for LiveServer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LiveServer")
            .field("addr", &self.addr)
            .field("published", &self.published())
            .finish_non_exhaustive()
    }
}

impl LiveServer {
    /// Messages each client's queue holds before the oldest are dropped: 2 s of samples at
    /// 1 kHz with their scene.
    pub const CLIENT_BACKLOG: usize = 4096;

    /// How long [`stop`](Self::stop) lets clients take what is queued for them.
    pub const STOP_GRACE: std::time::Duration = std::time::Duration::from_millis(500);

    /// Parses `addr` (`HOST:PORT`, port 0 for a free one) and starts serving on it.
    ///
    /// # Errors
    /// One line naming the address and why it cannot be served (not an address, in use, ...).
    pub fn start(addr: &str, name: &str) -> Result<Self, String> {
        let parsed: SocketAddr = addr.parse().map_err(|e| {
            format!(
                "\"{addr}\" is not an address to serve on (HOST:PORT, e.g. {DEFAULT_ADDR}): {e}"
            )
        })?;
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .thread_name("fourbar-live")
            .enable_all()
            .build()
            .map_err(|e| format!("cannot start the live server's runtime: {e}"))?;
        let ctx = Context::new();
        let handle = ctx
            .websocket_server()
            .name(name)
            .bind(parsed.ip().to_string(), parsed.port())
            .message_backlog_size(Self::CLIENT_BACKLOG)
            .tokio_runtime(runtime.handle())
            .start_blocking()
            .map_err(|e| format!("cannot serve the live view on {addr}: {e}"))?;
        let addr = SocketAddr::new(parsed.ip(), handle.port());
        Ok(Self {
            ctx,
            handle: Some(handle),
            runtime: Some(runtime),
            addr,
            published: Arc::new(AtomicU64::new(0)),
        })
    }

    /// The address served (with the port the system chose for port 0).
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// Clients connected now.
    pub fn client_count(&self) -> usize {
        self.handle
            .as_ref()
            .map_or(0, WebSocketServerHandle::client_count)
    }

    /// Messages handed to the server while at least one client was subscribed to their
    /// channel.
    pub fn published(&self) -> u64 {
        self.published.load(Ordering::Relaxed)
    }

    /// A channel on this server (for the writer thread).
    pub(crate) fn channel(
        &self,
        topic: &str,
        encoding: &str,
        schema: Schema,
    ) -> Result<LiveChannel, String> {
        let raw = self
            .ctx
            .channel_builder(topic)
            .message_encoding(encoding)
            .schema(schema)
            .build_raw()
            .map_err(|e| format!("cannot open the live channel {topic}: {e}"))?;
        Ok(LiveChannel {
            raw,
            published: Arc::clone(&self.published),
        })
    }

    /// Closes the connections and stops the server.
    pub fn stop(mut self) {
        self.shutdown();
    }

    /// Closes the connections, giving clients [`Self::STOP_GRACE`] to take what is queued for
    /// them; a client that does not read is then cut off (its task aborted), so that the run's
    /// end never waits for a stalled viewer.
    fn shutdown(&mut self) {
        if let (Some(h), Some(rt)) = (self.handle.take(), self.runtime.as_ref()) {
            let stopping = h.stop();
            // On timeout the handle is dropped, which aborts the remaining client tasks.
            let _ = rt
                .block_on(async { tokio::time::timeout(Self::STOP_GRACE, stopping.wait()).await });
        }
        if let Some(rt) = self.runtime.take() {
            rt.shutdown_timeout(Self::STOP_GRACE);
        }
    }
}

impl Drop for LiveServer {
    fn drop(&mut self) {
        self.shutdown();
    }
}

/// One topic of the live server, published by the writer thread.
pub(crate) struct LiveChannel {
    raw: Arc<RawChannel>,
    published: Arc<AtomicU64>,
}

impl LiveChannel {
    /// Hands one encoded message to the subscribed clients; `false` (and nothing done) when
    /// none is subscribed.
    pub(crate) fn publish(&self, bytes: &[u8], log_time: u64) -> bool {
        if self.raw.has_sinks() {
            self.raw.log_with_meta(
                bytes,
                PartialMetadata {
                    log_time: Some(log_time),
                },
            );
            self.published.fetch_add(1, Ordering::Relaxed);
            true
        } else {
            false
        }
    }
}
