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

#[cfg(test)]
mod tests {
    use super::*;
    use bytemuck::Zeroable;
    use fitroom_shared_types::{
        CameraIntrinsics, FRAME_FLAG_END_OF_STREAM, FrameHeader, Joint, JointSample, Measure,
        NoSphereReason, frame_payload_len,
    };
    use proptest::prelude::*;

    /// A 40×60 frame: a 12×40 box of subject 1 at 2 m, one joint inside it.
    fn frame() -> (FrameHeader, Vec<u16>) {
        let (w, h) = (40u32, 60u32);
        let mut header = FrameHeader::zeroed();
        header.intrinsics = CameraIntrinsics {
            width: w,
            height: h,
            fx: 50.0,
            fy: 50.0,
            cx: 19.5,
            cy: 29.5,
        };
        header.depth_unit_mm = 1.0;
        header.subject = 1;
        header.frame_id = 41;
        header.timestamp_us = 1_366_666;
        header.source_id = 3;
        header.joints[0] = JointSample {
            position_mm: header.intrinsics.point_in_camera(20.0, 30.0, 2100.0),
            confidence: 1.0,
        };
        let mut payload = vec![0u16; frame_payload_len(w, h)];
        let n = (w * h) as usize;
        for v in 10..50 {
            for u in 14..26 {
                payload[v * w as usize + u] = 2000;
            }
        }
        let labels: &mut [u8] = bytemuck::cast_slice_mut(&mut payload[n..]);
        for v in 10..50 {
            for u in 14..26 {
                labels[v * w as usize + u] = 1;
            }
        }
        (header, payload)
    }

    fn run(header: &FrameHeader, payload: &[u16]) -> FrameMeasurement {
        let mut p = FrameProcessor::new(ProcessorConfig::default()).unwrap();
        let mut out = FrameMeasurement::empty(0, 0, 0);
        out.capture_monotonic_ns = 5;
        out.received_monotonic_ns = 6;
        let view = FrameView {
            header,
            depth: &payload[..header.intrinsics.pixel_count().min(payload.len())],
            labels: bytemuck::cast_slice(
                &payload[header.intrinsics.pixel_count().min(payload.len())..],
            ),
        };
        let labels = &view.labels[..view.labels.len().min(header.intrinsics.pixel_count())];
        p.process(FrameView { labels, ..view }, &mut out);
        out
    }

    #[test]
    fn measures_a_frame_and_copies_the_header_ids_but_not_the_clocks() {
        let (header, payload) = frame();
        let out = run(&header, &payload);
        assert_eq!(out.status(), Ok(()));
        assert_eq!(
            (out.frame_id, out.timestamp_us, out.subject, out.source_id),
            (41, 1_366_666, 1, 3)
        );
        assert_eq!(
            (out.capture_monotonic_ns, out.received_monotonic_ns),
            (5, 6)
        );
        assert_eq!(out.subject_pixels, 480);
        assert!(out.sphere(Joint::Head).is_ok());
        assert_eq!(out.sphere(Joint::Neck), Err(NoSphereReason::JointLost));
        // Box rows 10..=49, centre row 29.5, 50 px focal length: the top edge 20 px up
        // at the head joint's depth (2.1 m), the bottom edge 20 px down at the surface's
        // (2 m; no background reading, so no floor).
        let height = out.measure(Measure::HeightDirect).unwrap();
        assert!(
            (height - (20.0 * 42.0 + 20.0 * 40.0)).abs() < 1.0,
            "{height}"
        );
    }

    #[test]
    fn every_bad_frame_is_rejected_with_its_reason() {
        let (good, payload) = frame();
        type Edit = fn(&mut FrameHeader);
        let edit = |f: Edit| f;
        let cases: Vec<(Edit, RejectReason)> = vec![
            (edit(|h| h.subject = 0), RejectReason::NoTrackedSubject),
            (edit(|h| h.subject = 2), RejectReason::NoSubjectPixels),
            (edit(|h| h.subject = 300), RejectReason::NoSubjectPixels),
            (
                edit(|h| h.intrinsics.fx = f32::NAN),
                RejectReason::InvalidIntrinsics,
            ),
            (
                edit(|h| h.intrinsics.width = 0),
                RejectReason::InvalidIntrinsics,
            ),
            (edit(|h| h.intrinsics.width = 39), RejectReason::PayloadSize),
            (
                edit(|h| h.intrinsics.width = 100_000),
                RejectReason::FrameTooLarge,
            ),
            (
                edit(|h| h.depth_unit_mm = 0.0),
                RejectReason::InvalidDepthUnit,
            ),
            (
                edit(|h| h.depth_unit_mm = f32::INFINITY),
                RejectReason::InvalidDepthUnit,
            ),
            (
                edit(|h| h.joints[3].position_mm[1] = f32::NAN),
                RejectReason::NonFiniteJoint,
            ),
        ];
        for (i, (edit, reason)) in cases.iter().enumerate() {
            let mut header = good;
            header.joints[3].confidence = 1.0;
            header.joints[3].position_mm = [0.0, 0.0, 2100.0];
            edit(&mut header);
            let mut p = FrameProcessor::new(ProcessorConfig::default()).unwrap();
            let mut out = FrameMeasurement::empty(0, 0, 0);
            let n = (good.intrinsics.width * good.intrinsics.height) as usize;
            let depth = &payload[..n];
            let labels: &[u8] = &bytemuck::cast_slice(&payload[n..])[..n];
            p.process(
                FrameView {
                    header: &header,
                    depth,
                    labels,
                },
                &mut out,
            );
            assert_eq!(out.status(), Err(*reason), "case {i}");
            assert_eq!(out.frame_id, 41);
        }
        // A lost joint with NaN coordinates is not an error: it is just lost.
        let mut header = good;
        header.joints[5] = JointSample {
            position_mm: [f32::NAN; 3],
            confidence: 0.0,
        };
        assert_eq!(run(&header, &payload).status(), Ok(()));
    }

    #[test]
    fn end_of_stream_is_flagged_not_rejected() {
        let (mut header, payload) = frame();
        header.flags = FRAME_FLAG_END_OF_STREAM;
        let out = run(&header, &payload);
        assert!(out.is_end_of_stream());
        assert_eq!(out.status(), Ok(()));
        assert_eq!(out.subject_pixels, 0);
    }

    #[test]
    fn invalid_config_is_refused_naming_the_key() {
        let mut config = ProcessorConfig::default();
        config.filter.kernel_size = 2;
        let err = FrameProcessor::new(config).unwrap_err();
        assert!(err.to_string().contains("filter.kernel-size"), "{err}");
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(300))]
        #[test]
        fn never_panics_on_arbitrary_frames(
            w in 0u32..24,
            h in 0u32..24,
            fx in prop_oneof![Just(f32::NAN), Just(-1.0f32), 0.1f32..1000.0],
            cx in -50.0f32..50.0,
            unit in prop_oneof![Just(0.0f32), Just(f32::NAN), 0.01f32..10.0],
            subject in 0u32..4,
            depth in proptest::collection::vec(any::<u16>(), 0..700),
            labels in proptest::collection::vec(0u8..4, 0..700),
            joint in proptest::array::uniform3(prop_oneof![Just(f32::NAN), Just(f32::INFINITY), -5000.0f32..5000.0]),
            confidence in prop_oneof![Just(f32::NAN), 0.0f32..1.0],
            parallel in any::<bool>(),
        ) {
            let mut header = FrameHeader::zeroed();
            header.intrinsics = CameraIntrinsics { width: w, height: h, fx, fy: fx, cx, cy: cx };
            header.depth_unit_mm = unit;
            header.subject = subject;
            for j in &mut header.joints {
                *j = JointSample { position_mm: joint, confidence };
            }
            let config = ProcessorConfig { parallel, ..ProcessorConfig::default() };
            let mut p = FrameProcessor::new(config).unwrap();
            let mut out = FrameMeasurement::empty(0, 0, 0);
            p.process(FrameView { header: &header, depth: &depth, labels: &labels }, &mut out);
            // Every frame is accounted for: measured or rejected with a known reason.
            prop_assert!(out.rejected == 0 || RejectReason::from_code(out.rejected as u8).is_some());
        }
    }
}
