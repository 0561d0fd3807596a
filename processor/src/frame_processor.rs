//! The per-frame orchestration of sections 3.1–3.2: validate the frame, optimise its
//! depth (Alg. 1), fit the collision spheres (Alg. 2), measure the body (Table 1, eq.
//! 6–7), and write everything into a [`FrameMeasurement`] — which may live in a loaned
//! shared-memory sample. Every frame ends measured or rejected with a reason; nothing
//! panics on any input; after the first frame of a size nothing allocates.
//!
//! Any process may publish into the frames service, so a header is not trusted: before
//! anything is computed from it, [`check_frame_header`] holds every field the method
//! uses to the physical range of a depth sensor (`fitroom_shared_types::camera`'s bounds:
//! a side of 1..=4096 px, focal lengths in 1..=100 000 px, the principal point at most half
//! the image outside it, a depth unit in (0, 100] mm, confidences in [0, 1],
//! tracked joints within [`MAX_RANGE_MM`] of the camera), and rejects the frame with a
//! [`RejectReason`] otherwise. What leaves is held to the same range: a sphere centre,
//! radius or body measure that is not finite or lies beyond [`MAX_RANGE_MM`] is marked
//! not measured ([`NoSphereReason::Implausible`], [`NotMeasuredReason::Implausible`]),
//! and a centre beyond it is NaN, whatever the frame's fate.
//!
//! [`MAX_RANGE_MM`]: fitroom_shared_types::measurement::MAX_RANGE_MM

use fitroom_shared_types::frame::{FRAME_FLAG_FLOOR, FRAME_FLAG_GRAVITY};
use fitroom_shared_types::measurement::{point_in_range, value_in_range};
use fitroom_shared_types::{
    CameraIntrinsics, FrameHeader, FrameMeasurement, FrameView, MEASUREMENT_FLAG_END_OF_STREAM,
    Measure, NoSphereReason, NotMeasuredReason, RejectReason, SphereMeasurement, split_frame,
};

use crate::body_dimensions::{
    BodyInput, FloorMethod, RawFrame, TurnLevel, measure_body_and_girths,
};
use crate::config::{ConfigError, ProcessorConfig};
use crate::depth_optimization::{
    DepthInput, FilterSettings, GaussianKernel, OptimizeError, OptimizedDepth,
};
use crate::floor::{FloorEstimator, FloorInput, InstalledCamera};
use crate::girths::Girths;
use crate::proportions::ProportionTable;
use crate::sphere_fitting::fit_spheres;
use crate::turn::{TurnFusion, body_yaw_deg};

/// Checks the intrinsics against a depth sensor's physical range
/// ([`CameraIntrinsics::is_plausible`]: the bounds of `fitroom_shared_types::camera`),
/// otherwise [`RejectReason::InvalidIntrinsics`].
pub fn check_intrinsics(k: &CameraIntrinsics) -> Result<(), RejectReason> {
    if k.is_plausible() {
        Ok(())
    } else {
        Err(RejectReason::InvalidIntrinsics)
    }
}

/// Checks every header field the method computes with, before anything is computed
/// from it, in this order (the first failure is the reason):
///
/// 1. the intrinsics are usable at all ([`CameraIntrinsics::is_valid`]), else
///    [`RejectReason::InvalidIntrinsics`];
/// 2. at most `max_pixels` pixels, else [`RejectReason::FrameTooLarge`];
/// 3. [`check_intrinsics`];
/// 4. `depth_unit_mm` finite, > 0 and ≤ 100 mm, else
///    [`RejectReason::InvalidDepthUnit`].
///
/// The payload's size, the subject and the joints are checked next, by
/// [`check_subject_and_joints`] once the payload is known to fit.
pub fn check_frame_header(header: &FrameHeader, max_pixels: u32) -> Result<(), RejectReason> {
    let k = &header.intrinsics;
    if !k.is_valid() {
        return Err(RejectReason::InvalidIntrinsics);
    }
    if k.pixel_count() > max_pixels as usize {
        return Err(RejectReason::FrameTooLarge);
    }
    check_intrinsics(k)?;
    let unit = header.depth_unit_mm;
    if !fitroom_shared_types::camera::depth_unit_is_plausible(unit) {
        return Err(RejectReason::InvalidDepthUnit);
    }
    Ok(())
}

/// Checks the subject and the skeleton: a subject is tracked
/// ([`RejectReason::NoTrackedSubject`]) with a label that fits a label byte
/// ([`RejectReason::NoSubjectPixels`]); then, joint by joint in contract-1 order, the
/// confidence is a number in [0, 1] ([`RejectReason::InvalidJointConfidence`]) and a
/// tracked joint (confidence > 0) has finite coordinates
/// ([`RejectReason::NonFiniteJoint`]) within [`MAX_RANGE_MM`] of the camera
/// ([`RejectReason::JointOutOfRange`]). A tracker that reports one joint at 3e38 mm is
/// broken for the whole frame, so the frame is rejected rather than the joint dropped.
/// A lost joint's coordinates are never used and may be anything. Last, a floor or
/// gravity the header says it carries must be usable: a finite, non-zero normal and a
/// finite point within range ([`RejectReason::InvalidFloor`]; ignoring it would measure
/// the frame from another floor than the source's without a word). Returns the subject's
/// label.
///
/// [`MAX_RANGE_MM`]: fitroom_shared_types::measurement::MAX_RANGE_MM
pub fn check_subject_and_joints(header: &FrameHeader) -> Result<u8, RejectReason> {
    if header.subject == 0 {
        return Err(RejectReason::NoTrackedSubject);
    }
    let subject = u8::try_from(header.subject).map_err(|_| RejectReason::NoSubjectPixels)?;
    for joint in &header.joints {
        if !(0.0..=1.0).contains(&joint.confidence) {
            return Err(RejectReason::InvalidJointConfidence);
        }
        if joint.confidence > 0.0 {
            if !joint.position_mm.iter().all(|c| c.is_finite()) {
                return Err(RejectReason::NonFiniteJoint);
            }
            if !point_in_range(joint.position_mm) {
                return Err(RejectReason::JointOutOfRange);
            }
        }
    }
    let floor_ok = header.flags & FRAME_FLAG_FLOOR == 0
        || (header.reported_floor().is_some() && point_in_range(header.floor.point_mm));
    let up_ok = header.flags & FRAME_FLAG_GRAVITY == 0 || header.reported_up().is_some();
    if !(floor_ok && up_ok) {
        return Err(RejectReason::InvalidFloor);
    }
    Ok(subject)
}

/// Holds what leaves the processor to `MAX_RANGE_MM`: a fitted sphere whose centre or
/// radius is not finite or beyond it becomes [`NoSphereReason::Implausible`] (radius
/// NaN), an unfitted sphere's centre beyond it becomes NaN, and a measure that is not
/// finite or beyond it becomes [`NotMeasuredReason::Implausible`].
fn hold_to_range(out: &mut FrameMeasurement) {
    for slot in &mut out.spheres {
        let centre_ok = point_in_range(slot.center_mm);
        if slot.no_sphere == 0 {
            let radius_ok = value_in_range(slot.radius_mm) && slot.radius_mm >= 0.0;
            if !(centre_ok && radius_ok) {
                let centre = if centre_ok {
                    slot.center_mm
                } else {
                    [f32::NAN; 3]
                };
                *slot = SphereMeasurement::missing(centre, NoSphereReason::Implausible);
            }
        } else if !centre_ok {
            slot.center_mm = [f32::NAN; 3];
        }
    }
    for measure in Measure::ALL {
        if let Ok(value) = out.measure(measure)
            && !value_in_range(value)
        {
            out.set_measure(measure, Err(NotMeasuredReason::Implausible));
        }
    }
}

/// A stage of [`FrameProcessor::process_frame_observed`] that has just finished. The
/// library reads no clock: a caller that times the stages reads its own at each call.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stage {
    /// Alg. 1: the subject's depth optimised (filtered).
    Filtered,
    /// Alg. 2: the collision spheres fitted.
    Fitted,
    /// The floor and Table 1's measures (eq. 6–7) written.
    Measured,
}

/// The paper's per-frame method with its reused scratch buffers.
#[derive(Debug)]
pub struct FrameProcessor {
    config: ProcessorConfig,
    kernel: GaussianKernel,
    settings: FilterSettings,
    proportions: ProportionTable,
    depth: OptimizedDepth,
    floor: FloorEstimator,
    /// The last measured frame's girths and their front features.
    girths: Option<Girths>,
    /// The shopper's widths by height and yaw, for the girths of a turn.
    turn: TurnFusion,
}

impl FrameProcessor {
    /// Validates `config` and takes what it resolves: the kernel and the proportion
    /// table (the file is read once here if `proportions` names a path).
    pub fn new(config: ProcessorConfig) -> Result<Self, ConfigError> {
        config.validate()?;
        let kernel = config.kernel()?;
        let proportions = config.proportion_table()?;
        let settings = config.filter.settings();
        Ok(Self {
            config,
            kernel,
            settings,
            proportions,
            depth: OptimizedDepth::new(),
            floor: FloorEstimator::new(),
            girths: None,
            turn: TurnFusion::new(),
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

    /// The last measured frame's girths and what the front showed at each level (to fit
    /// the back model: `examples/fit_girths.rs`); `None` before the first.
    #[must_use]
    pub fn last_girths(&self) -> Option<&Girths> {
        self.girths.as_ref()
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

    /// Measures one frame as it arrives — its header and raw payload (depth, then the
    /// label bytes, as contract 1 lays them out) — into `out`, which may live in a
    /// loaned shared-memory sample. The processing entry point of the IPC shell, so that
    /// the shell and every in-process caller produce the same bytes.
    ///
    /// Writes every field from the header: `frame_id`, `timestamp_us`, `subject`,
    /// `source_id`, `capture_monotonic_ns`, the end-of-stream flag; then the measures
    /// and spheres, or `rejected` with its reason (a header outside a sensor's range:
    /// see [`check_frame_header`]; a payload that does not fit the header's size:
    /// [`RejectReason::PayloadSize`]; then [`check_subject_and_joints`]). Leaves only
    /// the shell's two clocks, `received_monotonic_ns` and `measured_monotonic_ns`, as
    /// they are. Never panics, and allocates nothing for a rejected frame.
    pub fn process_frame(
        &mut self,
        header: &FrameHeader,
        payload: &[u16],
        out: &mut FrameMeasurement,
    ) {
        self.process_frame_observed(header, payload, out, &mut |_| {});
    }

    /// [`process_frame`](Self::process_frame), calling `on_stage` as each [`Stage`]
    /// finishes (a rejected frame ends before some of them), e.g. for a shell's
    /// per-stage timers. Writes the same bytes.
    pub fn process_frame_observed(
        &mut self,
        header: &FrameHeader,
        payload: &[u16],
        out: &mut FrameMeasurement,
        on_stage: &mut dyn FnMut(Stage),
    ) {
        if Self::begin(header, out) {
            return;
        }
        let result = check_frame_header(header, self.config.max_pixels).and_then(|()| {
            // A payload that disagrees with the header's size is rejected by the same
            // check as through `process`: with empty images it says `PayloadSize`.
            let (depth, labels) =
                split_frame(payload, header.intrinsics.width, header.intrinsics.height)
                    .unwrap_or((&[], &[]));
            self.measure(
                FrameView {
                    header,
                    depth,
                    labels,
                },
                out,
                on_stage,
            )
        });
        Self::finish(result, out);
    }

    /// Measures one already split frame into `out`: exactly
    /// [`process_frame`](Self::process_frame) for a frame whose payload was split by
    /// `FrameView::new`, kept for callers that hold the depth and label images apart.
    pub fn process(&mut self, frame: FrameView<'_>, out: &mut FrameMeasurement) {
        if Self::begin(frame.header, out) {
            return;
        }
        let result = check_frame_header(frame.header, self.config.max_pixels)
            .and_then(|()| self.measure(frame, out, &mut |_| {}));
        Self::finish(result, out);
    }

    /// Writes the header's fields into `out` over whatever it held (a loaned sample is
    /// uninitialised or last frame's), keeping the shell's two clocks. True when the
    /// header ends the stream: such a frame carries no image and no measurement.
    fn begin(header: &FrameHeader, out: &mut FrameMeasurement) -> bool {
        let (received, measured) = (out.received_monotonic_ns, out.measured_monotonic_ns);
        *out = FrameMeasurement::empty(header.frame_id, header.timestamp_us, header.subject);
        out.capture_monotonic_ns = header.capture_monotonic_ns;
        out.received_monotonic_ns = received;
        out.measured_monotonic_ns = measured;
        out.source_id = header.source_id;
        if header.is_end_of_stream() {
            out.flags |= MEASUREMENT_FLAG_END_OF_STREAM;
            return true;
        }
        for (slot, joint) in out.spheres.iter_mut().zip(&header.joints) {
            slot.center_mm = joint.position_mm;
        }
        false
    }

    /// Records the rejection, if any, and holds every value to `MAX_RANGE_MM`.
    fn finish(result: Result<(), RejectReason>, out: &mut FrameMeasurement) {
        if let Err(reason) = result {
            out.reject(reason);
        }
        hold_to_range(out);
    }

    /// The method on a frame whose header passed [`check_frame_header`].
    fn measure(
        &mut self,
        frame: FrameView<'_>,
        out: &mut FrameMeasurement,
        on_stage: &mut dyn FnMut(Stage),
    ) -> Result<(), RejectReason> {
        let header = frame.header;
        let k = &header.intrinsics;
        let pixels = k.pixel_count();
        if frame.depth.len() != pixels || frame.labels.len() != pixels {
            return Err(RejectReason::PayloadSize);
        }
        let subject = check_subject_and_joints(header)?;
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
        on_stage(Stage::Filtered);

        fit_spheres(
            &self.depth,
            k,
            &header.joints,
            self.config.spheres,
            &mut out.spheres,
        );
        on_stage(Stage::Fitted);
        let floor = if self.config.body.floor == FloorMethod::Plane {
            self.floor.update(&FloorInput {
                intrinsics: k,
                depth: frame.depth,
                labels: frame.labels,
                depth_unit_mm: header.depth_unit_mm,
                joints: &header.joints,
                reported: header.reported_floor(),
                reported_up: header.reported_up(),
                installed: self
                    .config
                    .body
                    .installed_camera_height_mm
                    .map(|height_mm| InstalledCamera {
                        height_mm,
                        tilt_deg: self.config.body.installed_camera_tilt_deg,
                    }),
            })
        } else {
            None
        };
        if let Some((plane, source)) = floor {
            out.floor = plane;
            out.floor_source = u32::from(source.code());
        }
        let body = BodyInput {
            depth: &self.depth,
            intrinsics: k,
            joints: &header.joints,
            floor: floor.map(|(plane, _)| plane),
            raw: Some(RawFrame {
                depth: frame.depth,
                labels: frame.labels,
                subject,
                depth_unit_mm: header.depth_unit_mm,
            }),
        };
        let (measures, girths) =
            measure_body_and_girths(&body, &self.config.body, &self.proportions);
        self.girths = Some(girths);
        // Whichever way the shopper faces, the slices' widths join their turn's.
        let yaw_deg = body_yaw_deg(&header.joints, body.floor.as_ref());
        self.turn.follow(header.subject, header.frame_id);
        if let Some(yaw_deg) = yaw_deg {
            self.turn.add(yaw_deg, &girths.sections);
            if self.turn.turned_from_facing_deg(yaw_deg) > self.config.body.turned_away_deg {
                // A rejected frame carries no measured value: not its spheres either.
                for slot in &mut out.spheres {
                    *slot = SphereMeasurement::missing(
                        slot.center_mm,
                        NoSphereReason::NoValidCandidate,
                    );
                }
                return Err(RejectReason::TurnedAway);
            }
        }
        for (measure, value) in Measure::ALL.iter().zip(measures) {
            out.set_measure(*measure, value);
        }
        if let Ok(stature_mm) = measures[Measure::Height.index()] {
            let turn = self.turn.girths(stature_mm);
            let [chest, waist, hip] = turn.girths_mm;
            for (measure, value, level) in [
                (Measure::ChestGirth, chest, TurnLevel::Chest),
                (Measure::WaistGirth, waist, TurnLevel::Waist),
                (Measure::HipGirth, hip, TurnLevel::Hip),
                (Measure::ChestDepth, turn.chest_depth_mm, TurnLevel::Chest),
            ] {
                if let Some(value) = value
                    && self.config.body.turn_fuses.contains(&level)
                {
                    out.set_measure(measure, Ok(value));
                    out.set_from_turn(measure);
                }
            }
        }
        on_stage(Stage::Measured);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use bytemuck::Zeroable;
    use fitroom_shared_types::measurement::MAX_RANGE_MM;
    use fitroom_shared_types::{
        CameraIntrinsics, FRAME_FLAG_END_OF_STREAM, Joint, JointSample, Measure, NoSphereReason,
        NotMeasuredReason, frame_payload_len,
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
        out.measured_monotonic_ns = 7;
        p.process_frame(header, payload, &mut out);
        out
    }

    #[test]
    fn measures_a_frame_and_copies_the_header_but_not_the_shells_clocks() {
        let (mut header, payload) = frame();
        header.capture_monotonic_ns = 4;
        let out = run(&header, &payload);
        assert_eq!(out.status(), Ok(()));
        assert_eq!(
            (out.frame_id, out.timestamp_us, out.subject, out.source_id),
            (41, 1_366_666, 1, 3)
        );
        assert_eq!(
            (
                out.capture_monotonic_ns,
                out.received_monotonic_ns,
                out.measured_monotonic_ns
            ),
            (4, 6, 7)
        );
        assert_eq!(out.flags, 0);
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
    fn process_frame_and_process_write_the_same_bytes_whatever_out_held() {
        let (mut header, payload) = frame();
        header.capture_monotonic_ns = 4;
        let mut p = FrameProcessor::new(ProcessorConfig::default()).unwrap();
        // Last frame's leftovers (a reused loaned sample) must not leak through.
        let mut stale = FrameMeasurement::empty(9, 9, 9);
        stale.flags = MEASUREMENT_FLAG_END_OF_STREAM;
        stale.rejected = 3;
        stale._pad = 0xdead;
        let mut a = stale;
        p.process_frame(&header, &payload, &mut a);
        let mut b = stale;
        p.process(FrameView::new(&header, &payload).unwrap(), &mut b);
        assert_eq!(bytemuck::bytes_of(&a), bytemuck::bytes_of(&b));
        let mut fresh = FrameMeasurement::zeroed();
        p.process_frame(&header, &payload, &mut fresh);
        assert_eq!(bytemuck::bytes_of(&a), bytemuck::bytes_of(&fresh));
    }

    #[test]
    fn observed_processing_reports_the_stages_in_order_and_writes_the_same_bytes() {
        let (header, payload) = frame();
        let mut p = FrameProcessor::new(ProcessorConfig::default()).unwrap();
        let mut plain = FrameMeasurement::zeroed();
        p.process_frame(&header, &payload, &mut plain);
        let mut observed = FrameMeasurement::zeroed();
        let mut seen = Vec::new();
        p.process_frame_observed(&header, &payload, &mut observed, &mut |s| seen.push(s));
        assert_eq!(seen, [Stage::Filtered, Stage::Fitted, Stage::Measured]);
        assert_eq!(bytemuck::bytes_of(&plain), bytemuck::bytes_of(&observed));
        // A rejected frame ends before the filter.
        let mut nobody = header;
        nobody.subject = 0;
        seen.clear();
        p.process_frame_observed(&nobody, &payload, &mut observed, &mut |s| seen.push(s));
        assert_eq!(observed.status(), Err(RejectReason::NoTrackedSubject));
        assert!(seen.is_empty(), "{seen:?}");
    }

    #[test]
    fn short_or_long_payload_is_rejected_as_payload_size_with_the_header_fields_set() {
        let (mut header, payload) = frame();
        header.capture_monotonic_ns = 4;
        for len in [0, 1, payload.len() - 1, payload.len() + 1] {
            let mut long = payload.clone();
            long.resize(len, 0);
            let out = run(&header, &long);
            assert_eq!(out.status(), Err(RejectReason::PayloadSize), "len {len}");
            assert_eq!(
                (
                    out.frame_id,
                    out.timestamp_us,
                    out.subject,
                    out.source_id,
                    out.capture_monotonic_ns,
                    out.received_monotonic_ns,
                    out.flags
                ),
                (41, 1_366_666, 1, 3, 4, 6, 0),
                "len {len}"
            );
            assert_eq!(out.subject_pixels, 0);
            assert_eq!(
                out.measure(Measure::Height),
                Err(NotMeasuredReason::NoEstimate)
            );
        }
    }

    #[test]
    fn end_of_stream_header_with_an_empty_payload_is_flagged_with_its_fields() {
        let (mut header, _) = frame();
        header.flags = FRAME_FLAG_END_OF_STREAM;
        header.capture_monotonic_ns = 4;
        let out = run(&header, &[]);
        assert!(out.is_end_of_stream());
        assert_eq!(out.flags, MEASUREMENT_FLAG_END_OF_STREAM);
        assert_eq!(out.status(), Ok(()));
        assert_eq!(
            (
                out.frame_id,
                out.timestamp_us,
                out.subject,
                out.source_id,
                out.capture_monotonic_ns,
                out.received_monotonic_ns
            ),
            (41, 1_366_666, 1, 3, 4, 6)
        );
        assert_eq!(out.subject_pixels, 0);
        // It carries no measurement: nothing but the header's fields differs from empty.
        let mut expected = FrameMeasurement::empty(41, 1_366_666, 1);
        expected.source_id = 3;
        expected.capture_monotonic_ns = 4;
        expected.received_monotonic_ns = 6;
        expected.measured_monotonic_ns = 7;
        expected.flags = MEASUREMENT_FLAG_END_OF_STREAM;
        assert_eq!(bytemuck::bytes_of(&out), bytemuck::bytes_of(&expected));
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
            // Outside a sensor's physical range.
            (
                edit(|h| h.intrinsics.fx = 1e-30),
                RejectReason::InvalidIntrinsics,
            ),
            (
                edit(|h| h.intrinsics.fy = 0.5),
                RejectReason::InvalidIntrinsics,
            ),
            (
                edit(|h| h.intrinsics.fx = 100_001.0),
                RejectReason::InvalidIntrinsics,
            ),
            (
                edit(|h| h.intrinsics.cx = -20.5),
                RejectReason::InvalidIntrinsics,
            ),
            (
                edit(|h| h.intrinsics.cy = 90.5),
                RejectReason::InvalidIntrinsics,
            ),
            (
                edit(|h| h.intrinsics.cy = f32::INFINITY),
                RejectReason::InvalidIntrinsics,
            ),
            // Before the payload's size is looked at.
            (
                edit(|h| h.intrinsics.width = 4097),
                RejectReason::InvalidIntrinsics,
            ),
            (
                edit(|h| h.depth_unit_mm = 1e30),
                RejectReason::InvalidDepthUnit,
            ),
            (
                edit(|h| h.depth_unit_mm = 100.5),
                RejectReason::InvalidDepthUnit,
            ),
            (
                edit(|h| h.depth_unit_mm = -1.0),
                RejectReason::InvalidDepthUnit,
            ),
            (
                edit(|h| h.joints[3].position_mm[2] = 3e38),
                RejectReason::JointOutOfRange,
            ),
            (
                edit(|h| h.joints[3].position_mm = [15_000.0, 0.0, 15_000.0]),
                RejectReason::JointOutOfRange,
            ),
            (
                edit(|h| h.joints[3].confidence = 1.5),
                RejectReason::InvalidJointConfidence,
            ),
            (
                edit(|h| h.joints[3].confidence = -0.1),
                RejectReason::InvalidJointConfidence,
            ),
            // NaN was "lost" before; now it is a broken tracker.
            (
                edit(|h| h.joints[9].confidence = f32::NAN),
                RejectReason::InvalidJointConfidence,
            ),
            // A floor or gravity the header says it carries, unusable.
            (
                edit(|h| {
                    h.flags |= FRAME_FLAG_FLOOR;
                    h.floor.point_mm = [0.0, -1000.0, 2000.0];
                    h.floor.normal = [0.0, f32::NAN, 0.0];
                }),
                RejectReason::InvalidFloor,
            ),
            (
                edit(|h| {
                    h.flags |= FRAME_FLAG_FLOOR;
                    h.floor.point_mm = [0.0, -1000.0, 2000.0];
                    h.floor.normal = [0.0, f32::INFINITY, 0.0];
                }),
                RejectReason::InvalidFloor,
            ),
            (
                edit(|h| {
                    h.flags |= FRAME_FLAG_FLOOR;
                    h.floor.point_mm = [0.0, -1000.0, 2000.0];
                    h.floor.normal = [0.0; 3];
                }),
                RejectReason::InvalidFloor,
            ),
            (
                edit(|h| {
                    h.flags |= FRAME_FLAG_FLOOR;
                    h.floor.point_mm = [0.0, f32::NAN, 2000.0];
                    h.floor.normal = [0.0, 1.0, 0.0];
                }),
                RejectReason::InvalidFloor,
            ),
            (
                edit(|h| {
                    h.flags |= FRAME_FLAG_FLOOR;
                    h.floor.point_mm = [0.0, -1e30, 2000.0];
                    h.floor.normal = [0.0, 1.0, 0.0];
                }),
                RejectReason::InvalidFloor,
            ),
            (
                edit(|h| {
                    h.flags |= FRAME_FLAG_GRAVITY;
                    h.floor.normal = [f32::NAN; 3];
                }),
                RejectReason::InvalidFloor,
            ),
            (
                edit(|h| {
                    h.flags |= FRAME_FLAG_GRAVITY;
                    h.floor.normal = [0.0; 3];
                }),
                RejectReason::InvalidFloor,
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
            // A rejected frame carries no number beyond the range either.
            for s in &out.spheres {
                assert!(s.center_mm.iter().all(|c| c.is_nan()) || point_in_range(s.center_mm));
            }
        }
        // The bounds themselves are in range.
        let mut header = good;
        header.intrinsics.fx = 1.0;
        header.intrinsics.fy = 100_000.0;
        header.intrinsics.cx = -20.0;
        header.intrinsics.cy = 90.0;
        header.depth_unit_mm = 100.0;
        header.joints[3] = JointSample {
            position_mm: [0.0, 0.0, MAX_RANGE_MM],
            confidence: 1.0,
        };
        header.joints[4].confidence = 0.0;
        assert_eq!(check_frame_header(&header, u32::MAX), Ok(()));
        assert_eq!(check_subject_and_joints(&header), Ok(1));
        // A usable floor and gravity are no reason.
        header.flags |= FRAME_FLAG_FLOOR | FRAME_FLAG_GRAVITY;
        header.floor.point_mm = [0.0, -1000.0, 2000.0];
        header.floor.normal = [0.0, 2.0, 0.0];
        assert_eq!(check_subject_and_joints(&header), Ok(1));
        // A lost joint with NaN or absurd coordinates is not an error: it is just lost,
        // and its absurd centre does not leave as a number.
        let mut header = good;
        header.joints[5] = JointSample {
            position_mm: [f32::NAN; 3],
            confidence: 0.0,
        };
        header.joints[6] = JointSample {
            position_mm: [0.0, 0.0, 3e38],
            confidence: 0.0,
        };
        let out = run(&header, &payload);
        assert_eq!(out.status(), Ok(()));
        assert_eq!(out.sphere(Joint::LeftHand), Err(NoSphereReason::JointLost));
        assert!(out.spheres[6].center_mm.iter().all(|c| c.is_nan()));
    }

    #[test]
    fn out_of_range_outputs_are_marked_implausible_not_sent() {
        let mut out = FrameMeasurement::empty(0, 0, 1);
        out.spheres[0] = SphereMeasurement::fitted(fitroom_shared_types::Sphere {
            center_mm: [0.0, 0.0, 2000.0],
            radius_mm: 1e30,
            bound: fitroom_shared_types::RadiusBound::Depth,
        });
        out.spheres[1] = SphereMeasurement::fitted(fitroom_shared_types::Sphere {
            center_mm: [0.0, 0.0, 3e38],
            radius_mm: 90.0,
            bound: fitroom_shared_types::RadiusBound::Depth,
        });
        out.spheres[2] = SphereMeasurement::fitted(fitroom_shared_types::Sphere {
            center_mm: [0.0, 0.0, 2000.0],
            radius_mm: 90.0,
            bound: fitroom_shared_types::RadiusBound::Depth,
        });
        out.spheres[3] =
            SphereMeasurement::missing([f32::INFINITY, 0.0, 1.0], NoSphereReason::JointOffImage);
        out.set_measure(Measure::Height, Ok(1e30));
        out.set_measure(Measure::HeadWidth, Ok(f32::NAN));
        out.set_measure(Measure::HipWidth, Ok(300.0));
        hold_to_range(&mut out);
        assert_eq!(out.sphere(Joint::Head), Err(NoSphereReason::Implausible));
        assert_eq!(out.spheres[0].center_mm, [0.0, 0.0, 2000.0]);
        assert!(out.spheres[0].radius_mm.is_nan());
        assert_eq!(out.sphere(Joint::Neck), Err(NoSphereReason::Implausible));
        assert!(out.spheres[1].center_mm.iter().all(|c| c.is_nan()));
        assert_eq!(out.sphere(Joint::LeftShoulder).unwrap().radius_mm, 90.0);
        assert_eq!(
            out.sphere(Joint::RightShoulder),
            Err(NoSphereReason::JointOffImage)
        );
        assert!(out.spheres[3].center_mm.iter().all(|c| c.is_nan()));
        assert_eq!(
            out.measure(Measure::Height),
            Err(NotMeasuredReason::Implausible)
        );
        assert_eq!(
            out.measure(Measure::HeadWidth),
            Err(NotMeasuredReason::Implausible)
        );
        assert_eq!(out.measure(Measure::HipWidth), Ok(300.0));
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

        #[test]
        fn never_panics_on_arbitrary_raw_payloads(
            w in 0u32..24,
            h in 0u32..24,
            subject in 0u32..4,
            flags in 0u32..4,
            payload in proptest::collection::vec(any::<u16>(), 0..900),
        ) {
            let (mut header, _) = frame();
            header.intrinsics.width = w;
            header.intrinsics.height = h;
            header.subject = subject;
            header.flags = flags;
            let mut p = FrameProcessor::new(ProcessorConfig::default()).unwrap();
            let mut out = FrameMeasurement::empty(0, 0, 0);
            p.process_frame(&header, &payload, &mut out);
            prop_assert_eq!(out.frame_id, header.frame_id);
            prop_assert_eq!(out.is_end_of_stream(), header.is_end_of_stream());
            let header_ok = check_frame_header(&header, ProcessorConfig::default().max_pixels).is_ok();
            if payload.len() != frame_payload_len(w, h) && header_ok && !header.is_end_of_stream() {
                prop_assert_eq!(out.status(), Err(RejectReason::PayloadSize));
            }
        }
    }
}
