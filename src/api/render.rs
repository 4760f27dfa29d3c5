//! Response bodies rendered on the blocking pool and streamed as they are written: a
//! bounded channel of 64 KiB chunks between the renderer and the connection, so a result
//! of any length costs a few chunks of memory, and a client that stops reading stops the
//! renderer (its writes fail once the receiver is gone). The render slot taken by the
//! handler ([`super::state::AppState::render_slot`]) is held until the last byte is written.

use std::io::Write;
use std::pin::Pin;
use std::task::{Context, Poll};

use super::state::RenderSlot;
use axum::body::{Body, Bytes};
use http_body::Frame;
use tokio::sync::mpsc;

/// Bytes per chunk sent to the connection.
const CHUNK: usize = 64 << 10;
/// Chunks in flight between the renderer and the socket (256 KiB).
const IN_FLIGHT: usize = 4;

type Chunk = Result<Bytes, std::io::Error>;

/// A `Write` that sends what it is given, in chunks, to a streamed body.
struct ChannelWriter {
    buf: Vec<u8>,
    tx: mpsc::Sender<Chunk>,
}

impl ChannelWriter {
    fn send(&mut self) -> std::io::Result<()> {
        if self.buf.is_empty() {
            return Ok(());
        }
        let chunk = Bytes::from(std::mem::replace(&mut self.buf, Vec::with_capacity(CHUNK)));
        self.tx
            .blocking_send(Ok(chunk))
            .map_err(|_| std::io::Error::new(std::io::ErrorKind::BrokenPipe, "client gone"))
    }
}

impl Write for ChannelWriter {
    fn write(&mut self, data: &[u8]) -> std::io::Result<usize> {
        self.buf.extend_from_slice(data);
        if self.buf.len() >= CHUNK {
            self.send()?;
        }
        Ok(data.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.send()
    }
}

/// The receiving end, as an HTTP body.
struct ChannelBody(mpsc::Receiver<Chunk>);

impl http_body::Body for ChannelBody {
    type Data = Bytes;
    type Error = std::io::Error;

    fn poll_frame(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
    ) -> Poll<Option<Result<Frame<Bytes>, std::io::Error>>> {
        self.0
            .poll_recv(cx)
            .map(|chunk| chunk.map(|c| c.map(Frame::data)))
    }
}

/// A body written by `render` on the blocking pool while the response streams. A render
/// that fails after the first byte cannot change the status any more: the body is cut
/// (the client sees a truncated response, never a complete-looking wrong one) and the
/// cause is logged.
pub(super) fn streamed<E: std::fmt::Display>(
    slot: RenderSlot,
    render: impl FnOnce(&mut (dyn Write + Send)) -> Result<(), E> + Send + 'static,
) -> Body {
    let (tx, rx) = mpsc::channel(IN_FLIGHT);
    let span = tracing::Span::current();
    tokio::task::spawn_blocking(move || {
        let _slot = slot;
        let _entered = span.enter();
        let mut w = ChannelWriter {
            buf: Vec::with_capacity(CHUNK),
            tx: tx.clone(),
        };
        let outcome = render(&mut w)
            .map_err(|e| e.to_string())
            .and_then(|()| w.flush().map_err(|e| e.to_string()));
        if let Err(cause) = outcome {
            if tx.is_closed() {
                tracing::debug!("the client left before the body was complete");
            } else {
                tracing::error!(%cause, "rendering a streamed body failed; the body is cut");
                let _ = tx.blocking_send(Err(std::io::Error::other(cause)));
            }
        }
    });
    Body::new(ChannelBody(rx))
}
