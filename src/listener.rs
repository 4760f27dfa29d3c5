//! The HTTP/1 listener under the router: the accept loop with a cap on open connections,
//! hyper with its header-read timer, a per-connection idle watchdog, and a graceful close.
//! `axum::serve` runs hyper without a timer (so its header timeout never fires), keeps
//! idle keep-alive connections forever and accepts without limit: a few hundred clients
//! sending one header byte a second took every file descriptor (slowloris). Here:
//!
//! - **Header timeout**: hyper's timer starts as soon as a connection waits for a request
//!   head (a new connection, or a kept-alive one after its last response) and closes it
//!   when the head is not complete in time.
//! - **Idle timeout**: a connection with no request in flight and no byte read or written
//!   for this long is closed (Node.js's `keepAliveTimeout` default, 5 s). It also ends a
//!   response whose client stopped reading. A long poll is a request in flight: never idle.
//! - **Connection cap**: past it the loop stops accepting, so new connections wait in the
//!   kernel's backlog instead of taking descriptors; one WARN when the cap is reached, one
//!   INFO when it clears.
//! - **Close**: on `stop`, idle connections close at once and busy ones after their current
//!   response; whatever is left after the grace is dropped.
//!
//! The body-read timeout and the up-front 413 for a declared length are per route, in the
//! body extractor (`api::JsonBody`), where the route's limit is known.

use std::net::SocketAddr;
use std::pin::Pin;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::task::{Context, Poll};
use std::time::{Duration, Instant};

use axum::Router;
use axum::body::Body;
use hyper::body::Incoming;
use hyper_util::rt::{TokioIo, TokioTimer};
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{Semaphore, watch};
use tower::ServiceExt;

use crate::queue::Shared;

/// Connection-level limits.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ConnectionLimits {
    /// A request head must arrive within this of the connection waiting for one.
    pub header_timeout: Duration,
    /// A connection with nothing in flight and no traffic for this long is closed.
    pub idle_timeout: Duration,
    /// Open connections at most; more wait in the listen backlog.
    pub max_connections: usize,
}

/// What one connection shares with its watchdog: traffic and requests in flight.
struct Activity {
    /// Milliseconds since `epoch` of the last byte read or written.
    last_io_ms: AtomicU64,
    in_flight: AtomicUsize,
    epoch: Instant,
}

impl Activity {
    fn touch(&self) {
        let ms = u64::try_from(self.epoch.elapsed().as_millis()).unwrap_or(u64::MAX);
        self.last_io_ms.store(ms, Ordering::Relaxed);
    }

    fn idle_for(&self) -> Duration {
        let last = Duration::from_millis(self.last_io_ms.load(Ordering::Relaxed));
        self.epoch.elapsed().saturating_sub(last)
    }
}

/// A TCP stream that records when bytes last moved.
struct Tracked {
    stream: TcpStream,
    activity: Arc<Activity>,
}

impl AsyncRead for Tracked {
    fn poll_read(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<std::io::Result<()>> {
        let before = buf.filled().len();
        let r = Pin::new(&mut self.stream).poll_read(cx, buf);
        if buf.filled().len() > before {
            self.activity.touch();
        }
        r
    }
}

impl AsyncWrite for Tracked {
    fn poll_write(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<std::io::Result<usize>> {
        let r = Pin::new(&mut self.stream).poll_write(cx, buf);
        if matches!(r, Poll::Ready(Ok(n)) if n > 0) {
            self.activity.touch();
        }
        r
    }

    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.stream).poll_flush(cx)
    }

    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.stream).poll_shutdown(cx)
    }
}

/// How long connections still open at `stop` get to finish their current response.
const CLOSE_GRACE: Duration = Duration::from_secs(5);

/// Serves `app` on `listener` until `stop` turns true, then closes every connection
/// (bounded by a 5 s grace).
pub async fn serve(
    listener: TcpListener,
    app: Router,
    limits: ConnectionLimits,
    shared: Arc<Shared>,
    mut stop: watch::Receiver<bool>,
) {
    let max = limits.max_connections.max(1);
    let permits = Arc::new(Semaphore::new(max));
    let mut at_cap = false;
    let mut accept_failing = false;
    // The cap counts as cleared once a tenth of it is free again: at the cap, connections
    // come and go one by one, and that is one state, not a state change per connection.
    let clear_at = (max / 10).max(1);
    loop {
        if at_cap && permits.available_permits() >= clear_at {
            at_cap = false;
            tracing::info!(
                max_connections = max,
                "connections below the cap again: accepting"
            );
        }
        let permit = match Arc::clone(&permits).try_acquire_owned() {
            Ok(p) => p,
            Err(_) => {
                if !at_cap {
                    at_cap = true;
                    shared.metrics.connection_cap_reached.inc_by(1);
                    tracing::warn!(
                        max_connections = max,
                        "connection cap reached: new connections wait in the listen backlog"
                    );
                }
                tokio::select! {
                    p = Arc::clone(&permits).acquire_owned() => match p {
                        Ok(p) => p,
                        Err(_) => break,
                    },
                    _ = stop.wait_for(|s| *s) => break,
                }
            }
        };
        let accepted = tokio::select! {
            r = listener.accept() => r,
            _ = stop.wait_for(|s| *s) => break,
        };
        let (stream, peer) = match accepted {
            Ok(x) => {
                if accept_failing {
                    accept_failing = false;
                    tracing::info!("accepting connections again");
                }
                x
            }
            Err(e) => {
                // EMFILE/ENFILE or a connection reset before accept: not fatal. Pause so a
                // descriptor shortage does not spin the loop.
                if !accept_failing {
                    accept_failing = true;
                    tracing::warn!(error = %e, "accept failed; retrying every 50 ms");
                }
                tokio::time::sleep(Duration::from_millis(50)).await;
                continue;
            }
        };
        let app = app.clone();
        let shared = Arc::clone(&shared);
        let stop = stop.clone();
        tokio::spawn(async move {
            shared
                .metrics
                .connections_open
                .fetch_add(1, Ordering::Relaxed);
            connection(stream, peer, app, limits, stop).await;
            shared
                .metrics
                .connections_open
                .fetch_sub(1, Ordering::Relaxed);
            drop(permit);
        });
    }
    drop(listener);
    // Every connection holds a permit until it ends: all `max` back means all closed.
    let all = u32::try_from(max).unwrap_or(u32::MAX);
    let _ = tokio::time::timeout(
        CLOSE_GRACE + Duration::from_secs(1),
        permits.acquire_many(all),
    )
    .await;
}

async fn connection(
    stream: TcpStream,
    peer: SocketAddr,
    app: Router,
    limits: ConnectionLimits,
    mut stop: watch::Receiver<bool>,
) {
    let _ = stream.set_nodelay(true);
    let activity = Arc::new(Activity {
        last_io_ms: AtomicU64::new(0),
        in_flight: AtomicUsize::new(0),
        epoch: Instant::now(),
    });
    let io = TokioIo::new(Tracked {
        stream,
        activity: Arc::clone(&activity),
    });
    let service_activity = Arc::clone(&activity);
    let service = hyper::service::service_fn(move |req: hyper::Request<Incoming>| {
        let app = app.clone();
        let activity = Arc::clone(&service_activity);
        activity.in_flight.fetch_add(1, Ordering::SeqCst);
        async move {
            let res = app.oneshot(req.map(Body::new)).await;
            activity.touch();
            activity.in_flight.fetch_sub(1, Ordering::SeqCst);
            res
        }
    });
    let conn = hyper::server::conn::http1::Builder::new()
        .timer(TokioTimer::new())
        .header_read_timeout(limits.header_timeout)
        .serve_connection(io, service);
    tokio::pin!(conn);
    let check_every =
        (limits.idle_timeout / 4).clamp(Duration::from_millis(50), Duration::from_secs(1));
    let mut watchdog = tokio::time::interval(check_every);
    let mut closing: Option<tokio::time::Instant> = None;
    loop {
        tokio::select! {
            r = conn.as_mut() => {
                if let Err(e) = r {
                    tracing::debug!(%peer, error = %e, "connection ended with an error");
                }
                return;
            }
            _ = watchdog.tick() => {
                match closing {
                    Some(deadline) if tokio::time::Instant::now() >= deadline => return,
                    Some(_) => {}
                    None => {
                        if activity.in_flight.load(Ordering::SeqCst) == 0
                            && activity.idle_for() >= limits.idle_timeout
                        {
                            tracing::debug!(%peer, "idle connection closed");
                            return;
                        }
                    }
                }
            }
            _ = stop.wait_for(|s| *s), if closing.is_none() => {
                conn.as_mut().graceful_shutdown();
                closing = Some(tokio::time::Instant::now() + CLOSE_GRACE);
            }
        }
    }
}

/// Raises this process's open-file limit to its hard limit (where the system allows), so
/// the connection cap, not the descriptor limit, is what bounds connections. Returns the
/// limit in force.
pub fn raise_fd_limit() -> Option<u64> {
    let (soft, hard) = rlimit::getrlimit(rlimit::Resource::NOFILE).ok()?;
    if soft >= hard {
        return Some(soft);
    }
    match rlimit::increase_nofile_limit(hard) {
        Ok(n) => Some(n),
        Err(e) => {
            tracing::warn!(error = %e, soft, hard, "could not raise the open-file limit");
            Some(soft)
        }
    }
}
