//! After the first frame of a size, processing a frame allocates nothing: the scratch
//! buffers are reused. Counted with dhat's testing mode (alone in this test binary, so
//! no other test's allocations are counted).

#![allow(clippy::unwrap_used)]

mod support;

use fitroom_processor::{FilterMode, FrameProcessor, ProcessorConfig, SphereMethod};
use fitroom_shared_types::{FrameMeasurement, SensorPreset};

#[global_allocator]
static ALLOCATOR: dhat::Alloc = dhat::Alloc;

#[test]
fn steady_state_frames_allocate_nothing() {
    let frames = [
        support::typical(SensorPreset::KinectV1),
        support::render(
            fitroom_world::anthropometry::Sex::Female,
            10,
            fitroom_world::body::Pose::TPose,
            SensorPreset::KinectV1,
            2500.0,
        ),
    ];
    let configs = [
        ProcessorConfig::default(),
        ProcessorConfig {
            spheres: SphereMethod::Paper,
            filter: fitroom_processor::FilterConfig {
                mode: FilterMode::Paper,
                ..Default::default()
            },
            ..ProcessorConfig::default()
        },
    ];
    for config in configs {
        let mut processor = FrameProcessor::new(config).unwrap();
        let mut out = FrameMeasurement::empty(0, 0, 0);
        // Warm-up: the buffers grow to the largest subject box once.
        for frame in &frames {
            processor.process(frame.view(), &mut out);
        }
        let _profiler = dhat::Profiler::builder().testing().build();
        let before = dhat::HeapStats::get();
        for _ in 0..5 {
            for frame in &frames {
                processor.process(frame.view(), &mut out);
                assert_eq!(out.status(), Ok(()));
            }
        }
        let after = dhat::HeapStats::get();
        dhat::assert_eq!(after.total_blocks - before.total_blocks, 0);
        drop(_profiler);
    }
}
