//! The per-frame orchestration of sections 3.1–3.2: validate the frame, optimise its
//! depth (Alg. 1), fit the collision spheres (Alg. 2), measure the body (Table 1, eq.
//! 6–7), and write everything into a [`FrameMeasurement`] — which may live in a loaned
//! shared-memory sample. Every frame ends measured or rejected with a reason; nothing
//! panics on any input; after the first frame of a size nothing allocates.

use fitroom_shared_types::{
    FrameMeasurement, FrameView, MEASUREMENT_FLAG_END_OF_STREAM, RejectReason,
};

use crate::body_dimensions::{BodyInput, RawFrame, measure_body};
use crate::config::{ConfigError, ProcessorConfig};
use crate::depth_optimization::{
    DepthInput, FilterSettings, GaussianKernel, OptimizeError, OptimizedDepth,
};
use crate::proportions::ProportionTable;
use crate::sphere_fitting::fit_spheres;

/// The paper's per-frame method with its reused scratch buffers.
#[derive(Debug)]
pub struct FrameProcessor {
    config: ProcessorConfig,
    kernel: GaussianKernel,
    settings: FilterSettings,
    proportions: ProportionTable,
    depth: OptimizedDepth,
}

impl FrameProcessor {
    /// Validates `config`, resolves its proportion table (reading the file once if it
    /// names a path) and builds the kernel.
    pub fn new(config: ProcessorConfig) -> Result<Self, ConfigError> {
        config.validate()?;
        let kernel = config.kernel()?;
        let proportions = config.proportion_table()?;
        let settings = FilterSettings {
            mode: config.filter.mode,
            fill_holes: config.filter.fill_holes,
            hole_min_weight: config.filter.hole_min_weight,
        };
        Ok(Self {
            config,
            kernel,
            settings,
            proportions,
            depth: OptimizedDepth::new(),
        })
    }

    #[must_use]
    pub fn config(&self) -> &ProcessorConfig {
        &self.config
    }

    #[must_use]
    pub fn proportions(&self) -> &ProportionTable {
        &self.proportions
    }

    /// The last frame's optimised depth (Alg. 1's output), e.g. for a preview.
    #[must_use]
    pub fn optimized_depth(&self) -> &OptimizedDepth {
        &self.depth
    }

    /// Reserves the scratch buffers for frames of up to `width × height`, so that even
    /// the first frame allocates nothing.
    pub fn reserve(&mut self, width: u32, height: u32) {
        self.depth.reserve(
            width as usize,
            width as usize * height as usize,
            self.config.filter.kernel_size,
        );
    }

    /// Measures one frame into `out` (which lives in a loaned shared-memory sample);
    /// never panics; sets `out.rejected` or the measures and spheres with reasons.
    ///
    /// Copies `frame_id`, `timestamp_us`, `subject` and `source_id` from the header; the
    /// three `*_monotonic_ns` fields are the IPC loop's and are left as they are.
    pub fn process(&mut self, frame: FrameView<'_>, out: &mut FrameMeasurement) {
        let header = frame.header;
        let (capture, received, measured) = (
            out.capture_monotonic_ns,
            out.received_monotonic_ns,
            out.measured_monotonic_ns,
        );
        *out = FrameMeasurement::empty(header.frame_id, header.timestamp_us, header.subject);
        out.capture_monotonic_ns = capture;
        out.received_monotonic_ns = received;
        out.measured_monotonic_ns = measured;
        out.source_id = header.source_id;
        for (slot, joint) in out.spheres.iter_mut().zip(&header.joints) {
            slot.center_mm = joint.position_mm;
        }
        if header.is_end_of_stream() {
            out.flags |= MEASUREMENT_FLAG_END_OF_STREAM;
            return;
        }
        if let Err(reason) = self.measure(frame, out) {
            out.reject(reason);
        }
    }

    fn measure(
        &mut self,
        frame: FrameView<'_>,
        out: &mut FrameMeasurement,
    ) -> Result<(), RejectReason> {
        let header = frame.header;
        let k = &header.intrinsics;
        if !k.is_valid() {
            return Err(RejectReason::InvalidIntrinsics);
        }
        let pixels = k.pixel_count();
        if pixels > self.config.max_pixels as usize {
            return Err(RejectReason::FrameTooLarge);
        }
        if frame.depth.len() != pixels || frame.labels.len() != pixels {
            return Err(RejectReason::PayloadSize);
        }
        if !(header.depth_unit_mm.is_finite() && header.depth_unit_mm > 0.0) {
            return Err(RejectReason::InvalidDepthUnit);
        }
        if header.subject == 0 {
            return Err(RejectReason::NoTrackedSubject);
        }
        let subject = u8::try_from(header.subject).map_err(|_| RejectReason::NoSubjectPixels)?;
        if header
            .joints
            .iter()
            .any(|j| j.confidence > 0.0 && !j.position_mm.iter().all(|c| c.is_finite()))
        {
            return Err(RejectReason::NonFiniteJoint);
        }
        let input = DepthInput {
            width: k.width as usize,
            height: k.height as usize,
            depth: frame.depth,
            labels: frame.labels,
            subject,
            depth_unit_mm: header.depth_unit_mm,
        };
        let result = if self.config.parallel {
            self.depth
                .optimize_parallel(&input, &self.kernel, &self.settings)
        } else {
            self.depth.optimize(&input, &self.kernel, &self.settings)
        };
        match result {
            Ok(()) => {}
            Err(OptimizeError::NoSubjectPixels) => return Err(RejectReason::NoSubjectPixels),
            Err(OptimizeError::Size { .. }) => return Err(RejectReason::PayloadSize),
        }
        out.subject_pixels = self.depth.subject_pixels();

        fit_spheres(
            &self.depth,
            k,
            &header.joints,
            self.config.spheres,
            &mut out.spheres,
        );
        let body = BodyInput {
            depth: &self.depth,
            intrinsics: k,
            joints: &header.joints,
            raw: Some(RawFrame {
                depth: frame.depth,
                labels: frame.labels,
                subject,
                depth_unit_mm: header.depth_unit_mm,
            }),
        };
        let measures = measure_body(&body, &self.config.body, &self.proportions);
        for (measure, value) in fitroom_shared_types::Measure::ALL.iter().zip(measures) {
            out.set_measure(*measure, value);
        }
        Ok(())
    }
}
