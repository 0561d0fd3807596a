//! Where frames come from: a sensor, the synthetic sensor, or a recording. The
//! producer's IPC loop loans a shared-memory sample and asks its source to fill it in
//! place, so a frame's pixels are written exactly once.
//!
//! This module knows no particular source: a source's own failures travel boxed in
//! [`SourceError::Other`] (the recording reader's errors convert into it), so the sources
//! depend on this module and not the other way round.

use fitroom_shared_types::{CameraIntrinsics, FrameHeader};

/// A source of depth frames.
pub trait FrameSource {
    /// Intrinsics of every frame this source produces (fixed for its lifetime).
    fn intrinsics(&self) -> CameraIntrinsics;

    /// The sensor's frame period in µs (33_333 at 30 fps).
    fn frame_period_us(&self) -> u64;

    /// Writes the next frame in place. `depth` and `labels` hold exactly
    /// `intrinsics().pixel_count()` elements. The source sets the header's
    /// `timestamp_us`, `intrinsics`, `depth_unit_mm`, `subject` and `joints`; the caller
    /// owns `frame_id`, the monotonic timestamps, `source_id` and `flags`.
    ///
    /// Returns `Ok(false)` when the stream has ended (nothing was written).
    fn next_frame(
        &mut self,
        header: &mut FrameHeader,
        depth: &mut [u16],
        labels: &mut [u8],
    ) -> Result<bool, SourceError>;
}

/// A source could not produce its next frame.
#[derive(Debug, thiserror::Error)]
pub enum SourceError {
    /// The source failed for a reason of its own (a recording's frame could not be read,
    /// a sensor went away). The message is the source's error, which names the source
    /// (a recording's errors name the file and line); downcast to get at it.
    #[error(transparent)]
    Other(Box<dyn std::error::Error + Send + Sync + 'static>),
    /// The buffers handed in do not fit the source's frame size.
    #[error(
        "buffers of {depth} depth and {labels} label pixels handed to a {width}×{height} source"
    )]
    BufferSize {
        width: u32,
        height: u32,
        depth: usize,
        labels: usize,
    },
}

impl SourceError {
    /// Wraps a source's own error.
    pub fn other(error: impl std::error::Error + Send + Sync + 'static) -> Self {
        Self::Other(Box::new(error))
    }
}
