//! A header that claims a 65536×65536 image (or any size no sensor has) with a tiny
//! payload is rejected before anything is sized from it: no allocation, no panic.
//! Counted with dhat's testing mode (alone in this test binary, so no other test's
//! allocations are counted).

#![allow(clippy::unwrap_used)]

use bytemuck::Zeroable;
use fitroom_processor::{FrameProcessor, ProcessorConfig};
use fitroom_shared_types::{
    CameraIntrinsics, FrameHeader, FrameMeasurement, FrameView, JointSample, RejectReason,
};

#[global_allocator]
static ALLOCATOR: dhat::Alloc = dhat::Alloc;

fn header(width: u32, height: u32) -> FrameHeader {
    let mut h = FrameHeader::zeroed();
    h.intrinsics = CameraIntrinsics {
        width,
        height,
        fx: 575.8,
        fy: 575.8,
        cx: (width as f32 - 1.0) / 2.0,
        cy: (height as f32 - 1.0) / 2.0,
    };
    h.depth_unit_mm = 1.0;
    h.subject = 1;
    h.joints[0] = JointSample {
        position_mm: [0.0, 0.0, 3e38],
        confidence: 1.0,
    };
    h
}

#[test]
fn absurd_headers_are_rejected_without_allocating() {
    let lifted = ProcessorConfig {
        max_pixels: u32::MAX,
        ..ProcessorConfig::default()
    };
    let mut processors = [
        FrameProcessor::new(ProcessorConfig::default()).unwrap(),
        FrameProcessor::new(lifted).unwrap(),
    ];
    // Exactly a 4×2 frame's payload: 8 depth values and 8 label bytes.
    let payload = [0u16; 12];
    let mut out = FrameMeasurement::empty(0, 0, 0);
    let mut unit = header(4, 2);
    unit.depth_unit_mm = 1e30;
    let mut focal = header(4, 2);
    focal.intrinsics.fx = 1e-30;
    // (header, reason with the default limit, reason with the limit lifted)
    let cases = [
        // 2³² pixels: more than even `max-pixels = u32::MAX`.
        (
            header(65_536, 65_536),
            RejectReason::FrameTooLarge,
            RejectReason::FrameTooLarge,
        ),
        (
            header(u32::MAX, u32::MAX),
            RejectReason::FrameTooLarge,
            RejectReason::FrameTooLarge,
        ),
        (
            header(60_000, 60_000),
            RejectReason::FrameTooLarge,
            RejectReason::InvalidIntrinsics,
        ),
        (
            header(4097, 1),
            RejectReason::InvalidIntrinsics,
            RejectReason::InvalidIntrinsics,
        ),
        (
            unit,
            RejectReason::InvalidDepthUnit,
            RejectReason::InvalidDepthUnit,
        ),
        (
            focal,
            RejectReason::InvalidIntrinsics,
            RejectReason::InvalidIntrinsics,
        ),
        // A plausible size whose payload does not fit, with a joint at 3e38 mm.
        (
            header(4096, 4096),
            RejectReason::FrameTooLarge,
            RejectReason::PayloadSize,
        ),
        (
            header(4, 2),
            RejectReason::JointOutOfRange,
            RejectReason::JointOutOfRange,
        ),
    ];
    let _profiler = dhat::Profiler::builder().testing().build();
    let before = dhat::HeapStats::get();
    for (h, default_reason, lifted_reason) in &cases {
        for (p, reason) in processors.iter_mut().zip([default_reason, lifted_reason]) {
            p.process_frame(h, &payload, &mut out);
            assert_eq!(out.status(), Err(*reason), "{:?}", h.intrinsics);
            if let Ok(view) = FrameView::new(h, &payload) {
                p.process(view, &mut out);
                assert_eq!(out.status(), Err(*reason), "{:?}", h.intrinsics);
            }
        }
    }
    let after = dhat::HeapStats::get();
    dhat::assert_eq!(after.total_blocks - before.total_blocks, 0);
}
