//! A publisher of one small time series per output (the body states, the
//! probe samples): lossless, with the ready handshake like the particle
//! frames, an end marker that says whether the run failed, and the end marker
//! sent on drop.

use crate::records::WireRecord;
use crate::transport::{Stream, StreamPublisher, WireNode};
use crate::{FrameHeader, WireError, HEADER_ABORTED};
use std::time::Duration;

/// Publishes messages of records `R` on one [`Stream`], each with a
/// [`FrameHeader`] of kind `kind`.
#[derive(Debug)]
pub struct SeriesPublisher<R: WireRecord> {
    publisher: StreamPublisher<R>,
    base: FrameHeader,
    last: FrameHeader,
    ended: bool,
    failed: bool,
}

impl<R: WireRecord> SeriesPublisher<R> {
    /// Create the publisher on the solver's node `node_name` and block until
    /// `expected` subscribers are ready; `base` holds the header fields every
    /// message shares (run id, scene hash, dimension, kind, h, Δx).
    pub fn create(
        prefix: &str,
        node_name: &str,
        stream: Stream,
        expected: usize,
        base: FrameHeader,
        timeout: Duration,
    ) -> Result<Self, WireError> {
        let node = WireNode::create(prefix, node_name)?;
        let publisher = StreamPublisher::create(&node, stream, expected, 8, timeout)?;
        Ok(Self {
            publisher,
            base,
            last: base,
            ended: false,
            failed: false,
        })
    }

    /// Publish message `index` (solver step `step`, time `time`) of `len`
    /// records `fill(i)`.
    pub fn publish(
        &mut self,
        (index, step, time): (u64, u64, f64),
        len: usize,
        fill: impl FnMut(usize) -> R,
    ) -> Result<(), WireError> {
        let header = FrameHeader {
            index,
            step,
            time,
            ..self.base
        };
        self.last = header;
        let r = self.publisher.send_with(header, len, fill);
        self.failed |= r.is_err();
        r
    }

    /// Send the end marker (idempotent; [`HEADER_ABORTED`] after a failure or
    /// when `aborted`).
    pub fn end(&mut self, aborted: bool) -> Result<(), WireError> {
        if self.ended {
            return Ok(());
        }
        self.ended = true;
        let mut h = self.last;
        if self.failed || aborted {
            h.flags |= HEADER_ABORTED;
        }
        self.publisher.send_end(h)
    }
}

impl<R: WireRecord> Drop for SeriesPublisher<R> {
    fn drop(&mut self) {
        let _ = self.end(true);
    }
}
