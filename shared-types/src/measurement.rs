//! The processor's per-frame result, as it travels to the consumer: body measures
//! (Table 1 of the paper, in real-world mm), one collision sphere per joint, and the
//! reason for everything that could not be measured this frame.

use bytemuck::{Pod, Zeroable};
#[cfg(feature = "iceoryx2")]
use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};

use crate::frame::FloorPlane;
use crate::joints::{JOINT_COUNT, Joint};

/// Number of body measures the processor reports per frame.
pub const MEASURE_COUNT: usize = 15;

/// Number of measures in layout 1 of the contract-3 sample (`body_mm`, frozen at the first
/// 11 of [`Measure::ALL`]); the rest travel in layout 2
/// ([`crate::SimulationParametersV2::body2_mm`]).
pub const LAYOUT1_MEASURE_COUNT: usize = 11;

/// A body measure, in real-world millimetres. The discriminant is the index into
/// [`FrameMeasurement::measures_mm`] and the parameters' `body_mm`.
#[repr(u8)]
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Measure {
    /// Optimised body height (eq. 6–7): mean of the direct and proportion estimates.
    Height = 0,
    /// Optimised shoulder width (eq. 6–7): mean of the direct and proportion estimates.
    ShoulderWidth,
    /// Head height, vertex to chin: the paper's unit height.
    HeadHeight,
    /// Head width: the paper's unit width.
    HeadWidth,
    /// Direct body height: top of the head to the lowest subject pixel.
    HeightDirect,
    /// Hip height (floor to hip joint).
    HipHeight,
    /// Elbow to fingertip.
    ElbowFingertip,
    /// Wrist to fingertip.
    WristFingertip,
    /// Direct shoulder width, from the depth map and the shoulder joints.
    ShoulderWidthDirect,
    /// Hip width, from the depth map.
    HipWidth,
    /// Torso height, from the joints.
    TorsoHeight,
    /// Chest (men) or bust (women) girth, as a tape measures it around the torso at the
    /// chest's level: the perimeter of the convex hull of the horizontal cross-section.
    ChestGirth,
    /// Waist girth at the natural waist (the narrowest torso girth between the ribs and
    /// the hips).
    WaistGirth,
    /// Hip girth at the level of the fullest hips.
    HipGirth,
    /// Chest depth: front to back of the torso at the chest girth's level.
    ChestDepth,
}

impl Measure {
    /// Every measure, in index order.
    pub const ALL: [Measure; MEASURE_COUNT] = [
        Measure::Height,
        Measure::ShoulderWidth,
        Measure::HeadHeight,
        Measure::HeadWidth,
        Measure::HeightDirect,
        Measure::HipHeight,
        Measure::ElbowFingertip,
        Measure::WristFingertip,
        Measure::ShoulderWidthDirect,
        Measure::HipWidth,
        Measure::TorsoHeight,
        Measure::ChestGirth,
        Measure::WaistGirth,
        Measure::HipGirth,
        Measure::ChestDepth,
    ];

    /// The measures a turn fuses, the girths and the chest depth: their index among them
    /// (0 chest, 1 waist, 2 hip girth, 3 chest depth), which is also their place after
    /// layout 1's measures.
    #[must_use]
    pub const fn turn_index(self) -> Option<usize> {
        match self {
            Measure::ChestGirth => Some(0),
            Measure::WaistGirth => Some(1),
            Measure::HipGirth => Some(2),
            Measure::ChestDepth => Some(3),
            _ => None,
        }
    }

    /// The measure's bit of [`MEASUREMENT_FLAGS_FROM_TURN`].
    #[must_use]
    pub const fn turn_flag(self) -> Option<u32> {
        match self.turn_index() {
            Some(i) => Some(1 << (1 + i)),
            None => None,
        }
    }

    #[must_use]
    pub const fn index(self) -> usize {
        self as usize
    }

    /// The key of this measure in contract 3's `body` and `stddev` objects.
    #[must_use]
    pub const fn key(self) -> &'static str {
        match self {
            Measure::Height => "height_mm",
            Measure::ShoulderWidth => "shoulder_width_mm",
            Measure::HeadHeight => "head_height_mm",
            Measure::HeadWidth => "head_width_mm",
            Measure::HeightDirect => "height_direct_mm",
            Measure::HipHeight => "hip_height_mm",
            Measure::ElbowFingertip => "elbow_fingertip_mm",
            Measure::WristFingertip => "wrist_fingertip_mm",
            Measure::ShoulderWidthDirect => "shoulder_width_direct_mm",
            Measure::HipWidth => "hip_width_mm",
            Measure::TorsoHeight => "torso_height_mm",
            Measure::ChestGirth => "chest_girth_mm",
            Measure::WaistGirth => "waist_girth_mm",
            Measure::HipGirth => "hip_girth_mm",
            Measure::ChestDepth => "chest_depth_mm",
        }
    }

    /// Parses a contract-3 key.
    #[must_use]
    pub fn from_key(key: &str) -> Option<Measure> {
        Self::ALL.into_iter().find(|m| m.key() == key)
    }
}

impl std::fmt::Display for Measure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.key())
    }
}

/// The farthest anything fitroom measures may lie from the camera, and the largest
/// radius or body measure it reports: 20 m, beyond the range of every depth sensor. A
/// tracked joint beyond it rejects the frame ([`RejectReason::JointOutOfRange`]); no
/// sphere centre, radius or measure beyond it leaves the processor as a valid value, and
/// the consumer refuses a measurement that carries one.
pub const MAX_RANGE_MM: f32 = 20_000.0;

/// True when `value_mm` is finite and at most [`MAX_RANGE_MM`] in magnitude.
#[must_use]
pub fn value_in_range(value_mm: f32) -> bool {
    value_mm.is_finite() && value_mm.abs() <= MAX_RANGE_MM
}

/// True when every coordinate of `point_mm` is finite and the point lies within
/// [`MAX_RANGE_MM`] of the camera (computed in `f64`, so that no square overflows).
#[must_use]
pub fn point_in_range(point_mm: [f32; 3]) -> bool {
    point_mm.iter().all(|c| c.is_finite())
        && point_mm
            .iter()
            .map(|&c| f64::from(c) * f64::from(c))
            .sum::<f64>()
            <= f64::from(MAX_RANGE_MM) * f64::from(MAX_RANGE_MM)
}

/// Declares a `#[repr(u8)]`-coded reason enum with a stable code, a short
/// machine-readable name and a human sentence.
macro_rules! reason_enum {
    ($(#[$meta:meta])* $name:ident { $($(#[$vmeta:meta])* $variant:ident = $code:literal, $label:literal, $text:literal;)* }) => {
        $(#[$meta])*
        #[repr(u8)]
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
        pub enum $name {
            $($(#[$vmeta])* $variant = $code,)*
        }

        impl $name {
            /// Every reason, in code order.
            pub const ALL: &'static [$name] = &[$($name::$variant,)*];

            /// The stable wire code (never 0: 0 means "no problem").
            #[must_use]
            pub const fn code(self) -> u8 {
                self as u8
            }

            /// The reason with wire code `code`, if any.
            #[must_use]
            pub fn from_code(code: u8) -> Option<Self> {
                Self::ALL.iter().copied().find(|r| r.code() == code)
            }

            /// A short snake_case label, for counters and JSON.
            #[must_use]
            pub const fn label(self) -> &'static str {
                match self {
                    $($name::$variant => $label,)*
                }
            }
        }

        impl std::fmt::Display for $name {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str(match self {
                    $($name::$variant => $text,)*
                })
            }
        }
    };
}

reason_enum! {
    /// Why a whole frame was not measured.
    RejectReason {
        /// The header names no tracked subject (label 0).
        NoTrackedSubject = 1, "no_tracked_subject", "no subject is tracked";
        /// No pixel carries the subject's label with a depth reading.
        NoSubjectPixels = 2, "no_subject_pixels", "the subject has no pixels with a depth reading";
        /// The payload does not hold a frame of the header's size.
        PayloadSize = 3, "payload_size", "the payload size disagrees with the frame size";
        /// Outside any depth sensor's range: a side of 0 or more than 4096 px, a focal
        /// length that is not finite or outside 1..=100 000 px, a principal point that is
        /// not finite or more than half the image outside it.
        InvalidIntrinsics = 4, "invalid_intrinsics", "the camera intrinsics are unusable";
        /// A tracked joint has a NaN or infinite coordinate.
        NonFiniteJoint = 5, "non_finite_joint", "a tracked joint has a non-finite coordinate";
        /// `depth_unit_mm` is not finite, positive and at most 100 mm.
        InvalidDepthUnit = 6, "invalid_depth_unit", "the depth unit is not finite, positive and at most 100 mm";
        /// The frame is larger than the processor was configured for.
        FrameTooLarge = 7, "frame_too_large", "the frame is larger than the configured maximum";
        /// A tracked joint lies farther than [`MAX_RANGE_MM`] (20 m) from the camera.
        JointOutOfRange = 8, "joint_out_of_range", "a tracked joint lies farther than 20 m from the camera";
        /// A joint's confidence is not a number in [0, 1].
        InvalidJointConfidence = 9, "invalid_joint_confidence", "a joint's confidence is not in [0, 1]";
        /// The header says it carries a floor (`FRAME_FLAG_FLOOR`) or gravity
        /// (`FRAME_FLAG_GRAVITY`), but its normal is not finite or (nearly) zero, or the
        /// floor's point is not finite or beyond [`MAX_RANGE_MM`].
        InvalidFloor = 10, "invalid_floor", "the reported floor or gravity is unusable";
        /// The shopper is turned away from the camera (by the tracked shoulders and
        /// hips, more than the processor's `turned-away-deg`): no frontal measure can be
        /// made. The frame still feeds a turn's girths.
        TurnedAway = 11, "turned_away", "the shopper is turned away from the camera";
    }
}

reason_enum! {
    /// Why a joint got no collision sphere this frame.
    NoSphereReason {
        /// The middleware lost the joint (confidence 0).
        JointLost = 1, "joint_lost", "the middleware lost the joint";
        /// The joint projects outside the image.
        JointOffImage = 2, "joint_off_image", "the joint projects outside the image";
        /// The joint's pixel is not a subject pixel.
        JointOffSubject = 3, "joint_off_subject", "the joint's pixel is not on the subject";
        /// The joint lies in front of the visible surface (r_z ≤ 0).
        JointInFrontOfSurface = 4, "joint_in_front_of_surface", "the joint lies in front of the visible surface";
        /// Every scan reached the image border.
        NoValidCandidate = 5, "no_valid_candidate", "every scan reached the image border";
        /// The fitted centre or radius is not finite or lies beyond [`MAX_RANGE_MM`].
        Implausible = 6, "implausible", "the fitted sphere is not finite or beyond 20 m";
    }
}

reason_enum! {
    /// Why a body measure could not be made this frame.
    NotMeasuredReason {
        /// A joint the measure needs is lost.
        JointLost = 1, "joint_lost", "a joint the measure needs is lost";
        /// The head touches the top of the image.
        HeadCutOff = 2, "head_cut_off", "the head touches the top of the image";
        /// The feet touch the bottom of the image.
        FeetCutOff = 3, "feet_cut_off", "the feet touch the bottom of the image";
        /// A limb lies over the body, so its extent cannot be seen.
        LimbOverBody = 4, "limb_over_body", "a limb lies over the body";
        /// The silhouette gives no usable pixels where the measure is taken.
        NoSilhouette = 5, "no_silhouette", "no usable silhouette where the measure is taken";
        /// Every input of a combined estimate is missing.
        NoEstimate = 6, "no_estimate", "no estimate of this measure could be made";
        /// The value is outside the plausible range for a person.
        Implausible = 7, "implausible", "the value is implausible for a person";
        /// The part of the torso the measure is taken at lies outside the image.
        TorsoCutOff = 8, "torso_cut_off", "the torso is cut off by the image border";
    }
}

/// Which candidate of Alg. 2 bounded a sphere's radius.
#[repr(u8)]
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum RadiusBound {
    /// r_z: the joint's depth behind the visible surface.
    Depth = 0,
    /// The scan towards −u.
    MinusU = 1,
    /// The scan towards +u.
    PlusU = 2,
    /// The scan towards −v (up in the image).
    MinusV = 3,
    /// The scan towards +v (down in the image).
    PlusV = 4,
    /// The diagonal scan towards −u, −v (surface-distance sphere fitting).
    MinusUMinusV = 5,
    /// The diagonal scan towards +u, −v.
    PlusUMinusV = 6,
    /// The diagonal scan towards −u, +v.
    MinusUPlusV = 7,
    /// The diagonal scan towards +u, +v.
    PlusUPlusV = 8,
}

impl RadiusBound {
    pub const ALL: [RadiusBound; 9] = [
        RadiusBound::Depth,
        RadiusBound::MinusU,
        RadiusBound::PlusU,
        RadiusBound::MinusV,
        RadiusBound::PlusV,
        RadiusBound::MinusUMinusV,
        RadiusBound::PlusUMinusV,
        RadiusBound::MinusUPlusV,
        RadiusBound::PlusUPlusV,
    ];

    #[must_use]
    pub fn from_code(code: u8) -> Option<Self> {
        Self::ALL.into_iter().find(|b| *b as u8 == code)
    }
}

/// A collision sphere, as it travels in a [`FrameMeasurement`].
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(ZeroCopySend),
    type_name("fitroom::SphereMeasurement::v1")
)]
pub struct SphereMeasurement {
    /// The joint position in camera coordinates, mm.
    pub center_mm: [f32; 3],
    /// The radius, mm; meaningful only when `no_sphere` is 0.
    pub radius_mm: f32,
    /// 0 when the sphere was fitted, else a [`NoSphereReason`] code.
    pub no_sphere: u8,
    /// The [`RadiusBound`] that set the radius.
    pub bound: u8,
    pub _pad: [u8; 2],
}

/// A fitted sphere.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sphere {
    pub center_mm: [f32; 3],
    pub radius_mm: f32,
    pub bound: RadiusBound,
}

impl SphereMeasurement {
    /// A fitted sphere.
    #[must_use]
    pub fn fitted(sphere: Sphere) -> Self {
        Self {
            center_mm: sphere.center_mm,
            radius_mm: sphere.radius_mm,
            no_sphere: 0,
            bound: sphere.bound as u8,
            _pad: [0; 2],
        }
    }

    /// No sphere this frame, for `reason`.
    #[must_use]
    pub fn missing(center_mm: [f32; 3], reason: NoSphereReason) -> Self {
        Self {
            center_mm,
            radius_mm: f32::NAN,
            no_sphere: reason.code(),
            bound: 0,
            _pad: [0; 2],
        }
    }

    /// The sphere, or why there is none. An unknown code reads as
    /// [`NoSphereReason::NoValidCandidate`].
    pub fn get(&self) -> Result<Sphere, NoSphereReason> {
        if self.no_sphere != 0 {
            return Err(NoSphereReason::from_code(self.no_sphere)
                .unwrap_or(NoSphereReason::NoValidCandidate));
        }
        Ok(Sphere {
            center_mm: self.center_mm,
            radius_mm: self.radius_mm,
            bound: RadiusBound::from_code(self.bound).unwrap_or(RadiusBound::Depth),
        })
    }
}

/// Where the floor plane a frame was measured against came from. Codes are stable
/// (contract 3 reports them by label).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[repr(u8)]
pub enum FloorSource {
    /// The source reported the plane with the frame (a recording's `floor`: NiTE2).
    Recording = 1,
    /// The source reported gravity (a recording's `gravity`: an IMU); the plane's
    /// height was fitted to the background's depth along it.
    RecordingGravity = 2,
    /// Fitted to the background's depth (robust plane fit, refined over the frames).
    Estimated = 3,
    /// No floor in view: the plane the installation's configuration gives (the camera's
    /// measured height above the floor, the normal from the source's gravity or the
    /// configured tilt).
    Installed = 4,
}

impl FloorSource {
    pub const ALL: [FloorSource; 4] = [
        FloorSource::Recording,
        FloorSource::RecordingGravity,
        FloorSource::Estimated,
        FloorSource::Installed,
    ];

    #[must_use]
    pub const fn code(self) -> u8 {
        self as u8
    }

    #[must_use]
    pub fn from_code(code: u32) -> Option<Self> {
        Self::ALL.into_iter().find(|s| u32::from(s.code()) == code)
    }

    /// The snake_case label (contract 3's `floor.source`).
    #[must_use]
    pub const fn label(self) -> &'static str {
        match self {
            FloorSource::Recording => "recording",
            FloorSource::RecordingGravity => "recording_gravity",
            FloorSource::Estimated => "estimated",
            FloorSource::Installed => "installed",
        }
    }
}

/// Flag of a [`FrameMeasurement`]: the source ended (replay finished); it carries no
/// measurement.
pub const MEASUREMENT_FLAG_END_OF_STREAM: u32 = 1;
/// Flags of a [`FrameMeasurement`], one per girth measure (chest, waist, hip girth, chest
/// depth: bits 1 to 4): that measure was fused from the shopper's turn (the back seen, not
/// modelled), not estimated from this frame's front alone
/// ([`FrameMeasurement::from_turn`]).
pub const MEASUREMENT_FLAGS_FROM_TURN: u32 = 0b1_1110;

/// The processor's result for one frame: measured, or rejected with a reason.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(ZeroCopySend),
    type_name("fitroom::FrameMeasurement::v3")
)]
pub struct FrameMeasurement {
    pub frame_id: u64,
    /// Sensor time of the frame's capture.
    pub timestamp_us: u64,
    /// `CLOCK_MONOTONIC` ns at capture (from the frame header).
    pub capture_monotonic_ns: u64,
    /// `CLOCK_MONOTONIC` ns when the processor received the frame.
    pub received_monotonic_ns: u64,
    /// `CLOCK_MONOTONIC` ns when the measurement was complete.
    pub measured_monotonic_ns: u64,
    pub subject: u32,
    pub source_id: u32,
    /// 0 when measured, else a [`RejectReason`] code.
    pub rejected: u32,
    /// `MEASUREMENT_FLAG_*` bits.
    pub flags: u32,
    /// Number of subject pixels with a depth reading.
    pub subject_pixels: u32,
    pub _pad: u32,
    /// Indexed by [`Measure`]; NaN where not measured.
    pub measures_mm: [f32; MEASURE_COUNT],
    /// Indexed by [`Measure`]: 0 when measured, else a [`NotMeasuredReason`] code.
    pub not_measured: [u8; MEASURE_COUNT],
    pub _pad2: u8,
    /// Indexed by [`Joint`].
    pub spheres: [SphereMeasurement; JOINT_COUNT],
    /// Where `floor` came from: a [`FloorSource`] code (0: no floor plane).
    pub floor_source: u32,
    /// The floor plane the heights were measured from (zero when `floor_source` is 0).
    pub floor: FloorPlane,
    pub _pad3: u32,
}

impl FrameMeasurement {
    /// A measurement with nothing measured yet: every measure and sphere marked missing.
    #[must_use]
    pub fn empty(frame_id: u64, timestamp_us: u64, subject: u32) -> Self {
        let mut m = Self::zeroed();
        m.frame_id = frame_id;
        m.timestamp_us = timestamp_us;
        m.subject = subject;
        m.measures_mm = [f32::NAN; MEASURE_COUNT];
        m.not_measured = [NotMeasuredReason::NoEstimate.code(); MEASURE_COUNT];
        m.spheres = [SphereMeasurement::missing([f32::NAN; 3], NoSphereReason::NoValidCandidate);
            JOINT_COUNT];
        m
    }

    /// `Ok` when measured, else the frame's rejection reason. An unknown code reads as
    /// [`RejectReason::PayloadSize`].
    pub fn status(&self) -> Result<(), RejectReason> {
        if self.rejected == 0 {
            Ok(())
        } else {
            Err(u8::try_from(self.rejected)
                .ok()
                .and_then(RejectReason::from_code)
                .unwrap_or(RejectReason::PayloadSize))
        }
    }

    /// Marks the whole frame rejected.
    pub fn reject(&mut self, reason: RejectReason) {
        self.rejected = u32::from(reason.code());
    }

    /// The value of `measure`, or why it was not measured.
    pub fn measure(&self, measure: Measure) -> Result<f32, NotMeasuredReason> {
        let code = self.not_measured[measure.index()];
        if code == 0 {
            Ok(self.measures_mm[measure.index()])
        } else {
            Err(NotMeasuredReason::from_code(code).unwrap_or(NotMeasuredReason::NoEstimate))
        }
    }

    /// Records `measure`.
    pub fn set_measure(&mut self, measure: Measure, value: Result<f32, NotMeasuredReason>) {
        let i = measure.index();
        match value {
            Ok(v) => {
                self.measures_mm[i] = v;
                self.not_measured[i] = 0;
            }
            Err(reason) => {
                self.measures_mm[i] = f32::NAN;
                self.not_measured[i] = reason.code();
            }
        }
    }

    /// The sphere of `joint`, or why there is none.
    pub fn sphere(&self, joint: Joint) -> Result<Sphere, NoSphereReason> {
        self.spheres[joint.index()].get()
    }

    /// True when `measure` (a girth or the chest depth) was fused from the shopper's turn.
    #[must_use]
    pub fn from_turn(&self, measure: Measure) -> bool {
        measure
            .turn_flag()
            .is_some_and(|flag| self.flags & flag != 0)
    }

    /// Marks `measure` (a girth or the chest depth) as fused from the shopper's turn.
    pub fn set_from_turn(&mut self, measure: Measure) {
        if let Some(flag) = measure.turn_flag() {
            self.flags |= flag;
        }
    }

    /// True when this marks the end of a stream.
    #[must_use]
    pub fn is_end_of_stream(&self) -> bool {
        self.flags & MEASUREMENT_FLAG_END_OF_STREAM != 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn measure_keys_are_unique_and_parse_back() {
        for (i, m) in Measure::ALL.iter().enumerate() {
            assert_eq!(m.index(), i);
            assert_eq!(Measure::from_key(m.key()), Some(*m));
            assert!(m.key().ends_with("_mm"));
        }
    }

    #[test]
    fn reason_codes_round_trip_and_never_use_zero() {
        for r in RejectReason::ALL {
            assert_ne!(r.code(), 0);
            assert_eq!(RejectReason::from_code(r.code()), Some(*r));
        }
        for r in NoSphereReason::ALL {
            assert_ne!(r.code(), 0);
            assert_eq!(NoSphereReason::from_code(r.code()), Some(*r));
        }
        for r in NotMeasuredReason::ALL {
            assert_ne!(r.code(), 0);
            assert_eq!(NotMeasuredReason::from_code(r.code()), Some(*r));
        }
        assert_eq!(RejectReason::from_code(0), None);
    }

    #[test]
    fn existing_reason_codes_and_labels_never_change() {
        // Readers of FrameMeasurement key on these codes: new reasons only append.
        let reject = [
            (RejectReason::NoTrackedSubject, 1, "no_tracked_subject"),
            (RejectReason::NoSubjectPixels, 2, "no_subject_pixels"),
            (RejectReason::PayloadSize, 3, "payload_size"),
            (RejectReason::InvalidIntrinsics, 4, "invalid_intrinsics"),
            (RejectReason::NonFiniteJoint, 5, "non_finite_joint"),
            (RejectReason::InvalidDepthUnit, 6, "invalid_depth_unit"),
            (RejectReason::FrameTooLarge, 7, "frame_too_large"),
            (RejectReason::JointOutOfRange, 8, "joint_out_of_range"),
            (
                RejectReason::InvalidJointConfidence,
                9,
                "invalid_joint_confidence",
            ),
            (RejectReason::InvalidFloor, 10, "invalid_floor"),
            (RejectReason::TurnedAway, 11, "turned_away"),
        ];
        assert_eq!(RejectReason::ALL.len(), reject.len());
        for (r, code, label) in reject {
            assert_eq!((r.code(), r.label()), (code, label));
        }
        let sphere = [
            (NoSphereReason::JointLost, 1, "joint_lost"),
            (NoSphereReason::JointOffImage, 2, "joint_off_image"),
            (NoSphereReason::JointOffSubject, 3, "joint_off_subject"),
            (
                NoSphereReason::JointInFrontOfSurface,
                4,
                "joint_in_front_of_surface",
            ),
            (NoSphereReason::NoValidCandidate, 5, "no_valid_candidate"),
            (NoSphereReason::Implausible, 6, "implausible"),
        ];
        assert_eq!(NoSphereReason::ALL.len(), sphere.len());
        for (r, code, label) in sphere {
            assert_eq!((r.code(), r.label()), (code, label));
        }
    }

    #[test]
    fn range_checks_accept_20_m_and_refuse_beyond_or_non_finite() {
        assert!(value_in_range(0.0) && value_in_range(-20_000.0) && value_in_range(20_000.0));
        assert!(!value_in_range(20_001.0) && !value_in_range(f32::NAN));
        assert!(!value_in_range(f32::INFINITY) && !value_in_range(3e38));
        assert!(point_in_range([0.0, 0.0, 20_000.0]));
        assert!(point_in_range([12_000.0, -16_000.0, 0.0]));
        assert!(!point_in_range([12_000.0, 16_000.0, 100.0]));
        // Its square overflows f32; the check squares in f64.
        assert!(!point_in_range([3e38, 0.0, 0.0]));
        assert!(!point_in_range([0.0, f32::NAN, 100.0]));
        assert!(!point_in_range([0.0, 0.0, f32::NEG_INFINITY]));
    }

    #[test]
    fn measurement_records_values_and_reasons() {
        let mut m = FrameMeasurement::empty(7, 1000, 1);
        assert_eq!(m.status(), Ok(()));
        assert_eq!(
            m.measure(Measure::Height),
            Err(NotMeasuredReason::NoEstimate)
        );
        m.set_measure(Measure::Height, Ok(1750.0));
        m.set_measure(
            Measure::WristFingertip,
            Err(NotMeasuredReason::LimbOverBody),
        );
        assert_eq!(m.measure(Measure::Height), Ok(1750.0));
        assert_eq!(
            m.measure(Measure::WristFingertip),
            Err(NotMeasuredReason::LimbOverBody)
        );
        m.spheres[Joint::Head.index()] = SphereMeasurement::fitted(Sphere {
            center_mm: [0.0, 700.0, 3000.0],
            radius_mm: 90.0,
            bound: RadiusBound::PlusU,
        });
        assert_eq!(m.sphere(Joint::Head).unwrap().radius_mm, 90.0);
        assert_eq!(m.sphere(Joint::Neck), Err(NoSphereReason::NoValidCandidate));
        m.reject(RejectReason::NoSubjectPixels);
        assert_eq!(m.status(), Err(RejectReason::NoSubjectPixels));
    }
}
