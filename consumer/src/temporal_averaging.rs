//! Section 3.3 and Alg. 4: temporal averaging. The parameters of each frame (body
//! measures, collision spheres), not its depth map, are collected for one window (one
//! second, 30 frames at 30 fps by default) and reduced to one value each.
//!
//! The paper takes the plain mean ([`Averaging::Mean`], the default). A frame with a
//! mislabelled arm or a flying-pixel head top drags a mean by a thirtieth of its error, so
//! [`Averaging::Median`] and [`Averaging::TrimmedMean`] are selectable too, to be compared
//! on the ground-truth benchmark.
//!
//! [`WindowAverager`] is a tumbling window over explicit sensor timestamps: it reads no
//! clock, and a test drives it with a mock time sequence. It completes after
//! `frames` samples, returns the [`WindowEstimate`] and starts empty again; a partial
//! window is never estimated.
//!
//! Every estimate also carries the **population** standard deviation (divide by `n`) of
//! the window's values around their mean, whatever the estimator: it describes the
//! spread of the frames that were averaged, is defined for a single frame (0), and an
//! outlier frame shows in it even when a robust estimator ignored that frame.

use fitroom_shared_types::{
    FrameMeasurement, JOINT_COUNT, Joint, MEASURE_COUNT, Measure, NoSphereReason,
};
use serde::{Deserialize, Serialize};

/// How a window's per-frame values are reduced to one value.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(
    tag = "estimator",
    rename_all = "kebab-case",
    rename_all_fields = "kebab-case",
    deny_unknown_fields
)]
pub enum Averaging {
    /// The paper's Alg. 4: the arithmetic mean.
    #[default]
    Mean,
    /// The median (the mean of the two middle values for an even count).
    Median,
    /// The mean after dropping `floor(n · trim_fraction)` values from each end of the
    /// sorted values; `trim_fraction` is in `[0, 0.5)`, and 0 is the plain mean.
    TrimmedMean { trim_fraction: f32 },
}

impl Averaging {
    /// A short name, for logs and benchmark labels.
    #[must_use]
    pub fn name(&self) -> &'static str {
        match self {
            Averaging::Mean => "mean",
            Averaging::Median => "median",
            Averaging::TrimmedMean { .. } => "trimmed-mean",
        }
    }
}

/// One collision sphere of one frame. The centre is the joint position, known even when
/// no radius could be fitted (joint off the subject, scans at the border ...); it is NaN
/// when the middleware lost the joint. `radius_mm` is NaN when the frame fitted none.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SphereSample {
    pub center_mm: [f32; 3],
    pub radius_mm: f32,
}

impl SphereSample {
    const MISSING: SphereSample = SphereSample {
        center_mm: [f32::NAN; 3],
        radius_mm: f32::NAN,
    };

    fn is_fitted(&self) -> bool {
        self.radius_mm.is_finite()
    }
}

/// The parameters of one frame that the window averages. NaN marks a value the frame
/// did not measure.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameSample {
    /// Sensor time of the capture.
    pub timestamp_us: u64,
    /// `CLOCK_MONOTONIC` ns at capture, carried to contract 3.
    pub capture_monotonic_ns: u64,
    /// Indexed by [`Measure`].
    pub measures_mm: [f32; MEASURE_COUNT],
    /// Indexed by [`Joint`].
    pub spheres: [SphereSample; JOINT_COUNT],
    /// Indexed by [`Measure`]: the frame's value was fused from the shopper's turn
    /// (`FrameMeasurement::from_turn`).
    pub from_turn: [bool; MEASURE_COUNT],
}

impl FrameSample {
    /// A sample at `timestamp_us` with nothing measured.
    #[must_use]
    pub fn empty(timestamp_us: u64) -> Self {
        Self {
            timestamp_us,
            capture_monotonic_ns: 0,
            measures_mm: [f32::NAN; MEASURE_COUNT],
            spheres: [SphereSample::MISSING; JOINT_COUNT],
            from_turn: [false; MEASURE_COUNT],
        }
    }

    /// The usable parameters of a measured frame, and how many values the processor
    /// marked as measured but that are unusable: a measure that is not finite and
    /// positive, a sphere whose radius is not finite and positive or whose centre is not
    /// finite. Those are treated as not measured. An unfitted sphere keeps its centre
    /// (the joint position) unless the joint was lost. The frame's rejection flag is not
    /// looked at: that is the caller's decision.
    #[must_use]
    pub fn from_measurement(m: &FrameMeasurement) -> (Self, u32) {
        let mut sample = Self::empty(m.timestamp_us);
        sample.capture_monotonic_ns = m.capture_monotonic_ns;
        sample.from_turn = Measure::ALL.map(|q| m.from_turn(q));
        let mut ignored = 0;
        for measure in Measure::ALL {
            if let Ok(value_mm) = m.measure(measure) {
                if value_mm.is_finite() && value_mm > 0.0 {
                    sample.measures_mm[measure.index()] = value_mm;
                } else {
                    ignored += 1;
                }
            }
        }
        let finite = |c: &[f32; 3]| c.iter().all(|v| v.is_finite());
        for joint in Joint::ALL {
            let out = &mut sample.spheres[joint.index()];
            match m.sphere(joint) {
                Ok(sphere) => {
                    if sphere.radius_mm.is_finite()
                        && sphere.radius_mm > 0.0
                        && finite(&sphere.center_mm)
                    {
                        *out = SphereSample {
                            center_mm: sphere.center_mm,
                            radius_mm: sphere.radius_mm,
                        };
                    } else {
                        ignored += 1;
                    }
                }
                Err(NoSphereReason::JointLost) => {}
                Err(_) => {
                    let center_mm = m.spheres[joint.index()].center_mm;
                    if finite(&center_mm) {
                        out.center_mm = center_mm;
                    }
                }
            }
        }
        (sample, ignored)
    }

    /// True when the sample carries no measure and no sphere at all.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.measures_mm.iter().all(|v| v.is_nan()) && !self.spheres.iter().any(|s| s.is_fitted())
    }
}

/// One averaged value. `value` and `stddev` are NaN when no frame measured it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ValueEstimate {
    pub value: f32,
    /// Population standard deviation of the frames' values.
    pub stddev: f32,
    /// Frames of the window that measured the value.
    pub frames: u32,
}

impl ValueEstimate {
    const NONE: ValueEstimate = ValueEstimate {
        value: f32::NAN,
        stddev: f32::NAN,
        frames: 0,
    };
}

/// One averaged collision sphere. The radius (and its stddev) comes from the frames that
/// fitted it and is NaN when none did; the centre, the joint position, comes from every
/// frame that saw the joint and is NaN only when the joint was lost in all of them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SphereEstimate {
    /// Each coordinate reduced by the window's estimator.
    pub center_mm: [f32; 3],
    pub radius_mm: f32,
    pub radius_stddev_mm: f32,
    pub frames_used: u32,
}

/// The result of one completed window.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WindowEstimate {
    pub first_timestamp_us: u64,
    pub last_timestamp_us: u64,
    /// Capture time of the window's last frame.
    pub last_capture_monotonic_ns: u64,
    pub frames_used: u32,
    /// Indexed by [`Measure`].
    pub body: [ValueEstimate; MEASURE_COUNT],
    /// Indexed by [`Joint`].
    pub spheres: [SphereEstimate; JOINT_COUNT],
    /// Indexed by [`Measure`]: the value is the turn's. Some frame of the window had the
    /// measure fused from the shopper's turn, and only such frames were averaged for it
    /// (the turn's value replaces the front-only ones of the frames before it was fused).
    pub from_turn: [bool; MEASURE_COUNT],
}

impl WindowEstimate {
    /// The estimate of `measure`.
    #[must_use]
    pub fn body(&self, measure: Measure) -> ValueEstimate {
        self.body[measure.index()]
    }
}

/// What [`WindowAverager::push`] did with a sample.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PushOutcome {
    /// The sample joined the window, which is not complete yet.
    Added,
    /// The sample completed the window: [`WindowAverager::estimate`] now returns it, and
    /// the next push starts a new window.
    Completed,
    /// The sample is not later than the window's last one, and was not added.
    OutOfOrder,
    /// The sample lies more than the maximum span after the window's first one: the
    /// partial window (`discarded_frames` samples) was dropped and the sample starts a
    /// new one.
    Restarted { discarded_frames: u32 },
}

/// A tumbling window of `frames` samples (Alg. 4).
#[derive(Clone, Debug)]
pub struct WindowAverager {
    frames: usize,
    max_span_us: u64,
    averaging: Averaging,
    samples: Vec<FrameSample>,
    scratch: Vec<f32>,
}

impl WindowAverager {
    /// A window completing after `frames` samples (at least 1), reduced with
    /// `averaging`. `max_span_us` > 0 bounds the time from the window's first to its
    /// last sample; 0 leaves it unbounded. All storage is reserved here, so neither
    /// pushing nor estimating allocates.
    #[must_use]
    pub fn new(frames: usize, max_span_us: u64, averaging: Averaging) -> Self {
        let frames = frames.max(1);
        Self {
            frames,
            max_span_us,
            averaging,
            samples: Vec::with_capacity(frames),
            scratch: Vec::with_capacity(frames),
        }
    }

    /// Samples in the current window.
    #[must_use]
    pub fn len(&self) -> usize {
        self.samples.len()
    }

    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    /// True when the window holds its `frames` samples.
    #[must_use]
    pub fn is_complete(&self) -> bool {
        self.samples.len() >= self.frames
    }

    /// Drops the current window; returns how many samples it held.
    pub fn clear(&mut self) -> usize {
        let n = self.samples.len();
        self.samples.clear();
        n
    }

    /// Adds one frame's parameters. A push after a completed window starts the next one.
    pub fn push(&mut self, sample: FrameSample) -> PushOutcome {
        if self.is_complete() {
            self.samples.clear();
        }
        let mut outcome = PushOutcome::Added;
        if let (Some(first), Some(last)) = (self.samples.first(), self.samples.last()) {
            if sample.timestamp_us <= last.timestamp_us {
                return PushOutcome::OutOfOrder;
            }
            if self.max_span_us > 0 && sample.timestamp_us - first.timestamp_us > self.max_span_us {
                let discarded = self.clear();
                outcome = PushOutcome::Restarted {
                    discarded_frames: u32::try_from(discarded).unwrap_or(u32::MAX),
                };
            }
        }
        self.samples.push(sample);
        if self.is_complete() {
            PushOutcome::Completed
        } else {
            outcome
        }
    }

    /// The estimate of the completed window; `None` while the window is partial.
    pub fn estimate(&mut self) -> Option<WindowEstimate> {
        self.is_complete().then(|| self.estimate_complete())
    }

    fn estimate_complete(&mut self) -> WindowEstimate {
        let (first, last) = match (self.samples.first(), self.samples.last()) {
            (Some(f), Some(l)) => (*f, *l),
            _ => (FrameSample::empty(0), FrameSample::empty(0)),
        };
        let mut out = WindowEstimate {
            first_timestamp_us: first.timestamp_us,
            last_timestamp_us: last.timestamp_us,
            last_capture_monotonic_ns: last.capture_monotonic_ns,
            frames_used: u32::try_from(self.samples.len()).unwrap_or(u32::MAX),
            body: [ValueEstimate::NONE; MEASURE_COUNT],
            spheres: [SphereEstimate {
                center_mm: [f32::NAN; 3],
                radius_mm: f32::NAN,
                radius_stddev_mm: f32::NAN,
                frames_used: 0,
            }; JOINT_COUNT],
            from_turn: [false; MEASURE_COUNT],
        };
        for i in 0..MEASURE_COUNT {
            let turn = self
                .samples
                .iter()
                .any(|s| s.from_turn[i] && s.measures_mm[i].is_finite());
            out.from_turn[i] = turn;
            out.body[i] = self.reduce(|s| {
                if s.from_turn[i] == turn {
                    s.measures_mm[i]
                } else {
                    f32::NAN
                }
            });
        }
        for j in 0..JOINT_COUNT {
            let radius = self.reduce(|s| s.spheres[j].radius_mm);
            // The centre is the joint position: from every frame that saw the joint, so
            // a sphere no frame could fit still says where the joint is.
            let mut center_mm = [f32::NAN; 3];
            for (axis, c) in center_mm.iter_mut().enumerate() {
                *c = self.reduce(|s| s.spheres[j].center_mm[axis]).value;
            }
            out.spheres[j] = SphereEstimate {
                center_mm,
                radius_mm: radius.value,
                radius_stddev_mm: radius.stddev,
                frames_used: radius.frames,
            };
        }
        out
    }

    /// Reduces the finite values `value_of` reads from each sample.
    fn reduce(&mut self, value_of: impl Fn(&FrameSample) -> f32) -> ValueEstimate {
        self.scratch.clear();
        self.scratch
            .extend(self.samples.iter().map(&value_of).filter(|v| v.is_finite()));
        estimate(&mut self.scratch, self.averaging)
    }
}

/// Reduces `values` (finite, in any order; reordered in place) with `averaging`.
#[must_use]
pub fn estimate(values: &mut [f32], averaging: Averaging) -> ValueEstimate {
    let n = values.len();
    if n == 0 {
        return ValueEstimate::NONE;
    }
    let mean = mean_of(values);
    let variance = values
        .iter()
        .map(|&v| (f64::from(v) - mean).powi(2))
        .sum::<f64>()
        / n as f64;
    let value = match averaging {
        Averaging::Mean => mean,
        Averaging::Median => {
            values.sort_unstable_by(f32::total_cmp);
            let mid = n / 2;
            if n % 2 == 1 {
                f64::from(values[mid])
            } else {
                (f64::from(values[mid - 1]) + f64::from(values[mid])) / 2.0
            }
        }
        Averaging::TrimmedMean { trim_fraction } => {
            values.sort_unstable_by(f32::total_cmp);
            // A NaN or negative fraction trims nothing; at most (n - 1) / 2 from each end,
            // so at least one value remains.
            let trim = ((n as f32 * trim_fraction).floor().max(0.0) as usize).min((n - 1) / 2);
            mean_of(&values[trim..n - trim])
        }
    };
    ValueEstimate {
        value: value as f32,
        stddev: variance.sqrt() as f32,
        frames: u32::try_from(n).unwrap_or(u32::MAX),
    }
}

fn mean_of(values: &[f32]) -> f64 {
    values.iter().map(|&v| f64::from(v)).sum::<f64>() / values.len().max(1) as f64
}

#[cfg(test)]
mod tests {
    use super::*;
    use fitroom_shared_types::{NotMeasuredReason, RadiusBound, Sphere, SphereMeasurement};

    const FRAME_US: u64 = 33_333;

    fn sample(timestamp_us: u64, height_mm: f32) -> FrameSample {
        let mut s = FrameSample::empty(timestamp_us);
        s.measures_mm[Measure::Height.index()] = height_mm;
        s
    }

    #[test]
    fn mean_median_and_trimmed_mean_match_hand_computed_values() {
        // 1, 2, 3, 4, 100: mean 22, median 3, trimmed 20 % (one from each end) 3.
        let values = [4.0, 100.0, 1.0, 3.0, 2.0];
        let mean = estimate(&mut values.clone(), Averaging::Mean);
        assert_eq!(mean.value, 22.0);
        assert_eq!(mean.frames, 5);
        // Population variance: (21² + 20² + 19² + 18² + 78²) / 5 = 7610 / 5 = 1522.
        assert!((mean.stddev - 1522.0_f32.sqrt()).abs() < 1e-4);
        assert_eq!(estimate(&mut values.clone(), Averaging::Median).value, 3.0);
        let trimmed = Averaging::TrimmedMean { trim_fraction: 0.2 };
        assert_eq!(estimate(&mut values.clone(), trimmed).value, 3.0);
        // Even count: median is the mean of the two middle values.
        assert_eq!(
            estimate(&mut [1.0, 2.0, 4.0, 10.0], Averaging::Median).value,
            3.0
        );
        // 10 values, 0.25 → drop 2 from each end: mean of 3..=8 = 5.5.
        let mut ten: Vec<f32> = (1..=10).map(|v| v as f32).collect();
        let t = estimate(
            &mut ten,
            Averaging::TrimmedMean {
                trim_fraction: 0.25,
            },
        );
        assert_eq!(t.value, 5.5);
    }

    #[test]
    fn a_single_value_has_zero_stddev_and_no_value_is_nan() {
        let one = estimate(&mut [1750.0], Averaging::Median);
        assert_eq!((one.value, one.stddev, one.frames), (1750.0, 0.0, 1));
        let none = estimate(&mut [], Averaging::Mean);
        assert!(none.value.is_nan() && none.stddev.is_nan());
        assert_eq!(none.frames, 0);
    }

    #[test]
    fn trimmed_mean_keeps_a_value_whatever_the_fraction() {
        for fraction in [0.0, 0.49, 0.5, 3.0, -1.0, f32::NAN] {
            let e = estimate(
                &mut [5.0, 1.0, 9.0],
                Averaging::TrimmedMean {
                    trim_fraction: fraction,
                },
            );
            assert!(e.value.is_finite(), "fraction {fraction}");
        }
    }

    #[test]
    fn thirty_frames_of_a_mock_clock_complete_exactly_one_window() {
        let mut w = WindowAverager::new(30, 0, Averaging::Mean);
        let mut completed = Vec::new();
        for i in 0..30u64 {
            let mut s = sample(i * FRAME_US, 1700.0 + i as f32);
            s.capture_monotonic_ns = 5_000_000 + i;
            match w.push(s) {
                PushOutcome::Completed => completed.push((i, w.estimate())),
                PushOutcome::Added => assert_eq!(w.estimate(), None),
                other => panic!("frame {i}: {other:?}"),
            }
        }
        assert_eq!(completed.len(), 1);
        let (at, Some(e)) = &completed[0] else {
            panic!("a completed window has an estimate");
        };
        assert_eq!(*at, 29);
        assert_eq!(e.first_timestamp_us, 0);
        assert_eq!(e.last_timestamp_us, 29 * FRAME_US);
        assert_eq!(e.last_capture_monotonic_ns, 5_000_029);
        assert_eq!(e.frames_used, 30);
        // Mean of 1700..=1729.
        assert_eq!(e.body(Measure::Height).value, 1714.5);
        assert_eq!(e.body(Measure::Height).frames, 30);
        assert!(e.body(Measure::HipWidth).value.is_nan());
        // The next push starts a new window.
        assert_eq!(w.push(sample(30 * FRAME_US, 1.0)), PushOutcome::Added);
        assert_eq!(w.len(), 1);
    }

    #[test]
    fn a_measure_fused_from_the_turn_is_averaged_over_the_frames_that_had_it_only() {
        // Ten front-only waists, then twenty from the turn; the chest never fused.
        let mut w = WindowAverager::new(30, 0, Averaging::Mean);
        for i in 0..30u64 {
            let mut s = sample(i * FRAME_US, 1700.0);
            let turn = i >= 10;
            s.measures_mm[Measure::WaistGirth.index()] = if turn { 800.0 } else { 860.0 };
            s.from_turn[Measure::WaistGirth.index()] = turn;
            s.measures_mm[Measure::ChestGirth.index()] = 950.0 + (i % 2) as f32;
            w.push(s);
        }
        let e = w.estimate().unwrap();
        assert_eq!(e.body(Measure::WaistGirth).value, 800.0);
        assert_eq!(e.body(Measure::WaistGirth).frames, 20);
        assert!(e.from_turn[Measure::WaistGirth.index()]);
        assert_eq!(e.body(Measure::ChestGirth).value, 950.5);
        assert!(!e.from_turn[Measure::ChestGirth.index()]);
        assert_eq!(e.body(Measure::Height).frames, 30);
    }

    #[test]
    fn a_partial_window_is_never_estimated() {
        let mut w = WindowAverager::new(30, 0, Averaging::Mean);
        for i in 0..29u64 {
            assert_eq!(w.push(sample(i * FRAME_US, 1700.0)), PushOutcome::Added);
        }
        assert_eq!(w.len(), 29);
        assert_eq!(w.estimate(), None);
        assert_eq!(w.clear(), 29);
        // After the partial window is dropped, 29 more frames still complete nothing.
        for i in 100..129u64 {
            assert_eq!(w.push(sample(i * FRAME_US, 1700.0)), PushOutcome::Added);
        }
    }

    #[test]
    fn out_of_order_samples_are_refused_not_averaged() {
        let mut w = WindowAverager::new(3, 0, Averaging::Mean);
        assert_eq!(w.push(sample(1000, 1.0)), PushOutcome::Added);
        assert_eq!(w.push(sample(1000, 2.0)), PushOutcome::OutOfOrder);
        assert_eq!(w.push(sample(10, 2.0)), PushOutcome::OutOfOrder);
        assert_eq!(w.len(), 1);
    }

    #[test]
    fn a_window_longer_than_the_maximum_span_restarts() {
        let mut w = WindowAverager::new(3, 100_000, Averaging::Mean);
        assert_eq!(w.push(sample(0, 1.0)), PushOutcome::Added);
        assert_eq!(w.push(sample(50_000, 1.0)), PushOutcome::Added);
        assert_eq!(
            w.push(sample(150_000, 1.0)),
            PushOutcome::Restarted {
                discarded_frames: 2
            }
        );
        assert_eq!(w.len(), 1);
        assert_eq!(w.push(sample(200_000, 1.0)), PushOutcome::Added);
        assert_eq!(w.push(sample(250_000, 1.0)), PushOutcome::Completed);
        assert_eq!(w.estimate().map(|e| e.first_timestamp_us), Some(150_000));
    }

    #[test]
    fn the_robust_estimators_resist_an_outlier_frame_the_mean_does_not() {
        // 29 frames at 1750 mm, one with a flying-pixel head top at 2350 mm.
        let run = |averaging| {
            let mut w = WindowAverager::new(30, 0, averaging);
            let mut result = None;
            for i in 0..30u64 {
                let h = if i == 17 { 2350.0 } else { 1750.0 };
                if w.push(sample(i * FRAME_US, h)) == PushOutcome::Completed {
                    result = w.estimate().map(|e| e.body(Measure::Height));
                }
            }
            result.unwrap()
        };
        let mean = run(Averaging::Mean);
        assert_eq!(mean.value, 1770.0);
        assert_eq!(run(Averaging::Median).value, 1750.0);
        let trimmed = run(Averaging::TrimmedMean { trim_fraction: 0.1 });
        assert_eq!(trimmed.value, 1750.0);
        // The spread still shows the outlier, whichever estimator.
        assert_eq!(trimmed.stddev, mean.stddev);
        assert!(mean.stddev > 100.0);
    }

    #[test]
    fn radii_average_the_fitted_frames_and_centres_every_frame_that_saw_the_joint() {
        let mut w = WindowAverager::new(4, 0, Averaging::Mean);
        let mut result = None;
        for i in 0..4u64 {
            let mut s = FrameSample::empty(i * FRAME_US);
            let head = &mut s.spheres[Joint::Head.index()];
            head.center_mm = [i as f32, 700.0, 3000.0];
            if i != 2 {
                head.radius_mm = 80.0 + i as f32;
            }
            // The left hand is seen in frames 1 and 2 but never fitted.
            if i == 1 || i == 2 {
                s.spheres[Joint::LeftHand.index()].center_mm = [200.0, 10.0 * i as f32, 2900.0];
            }
            if w.push(s) == PushOutcome::Completed {
                result = w.estimate();
            }
        }
        let e = result.unwrap();
        let head = e.spheres[Joint::Head.index()];
        assert_eq!(head.frames_used, 3);
        // Radius from frames 0, 1, 3; centre from all four.
        assert_eq!(head.radius_mm, 244.0 / 3.0);
        assert_eq!(head.center_mm, [1.5, 700.0, 3000.0]);
        let hand = e.spheres[Joint::LeftHand.index()];
        assert_eq!(hand.frames_used, 0);
        assert!(hand.radius_mm.is_nan() && hand.radius_stddev_mm.is_nan());
        assert_eq!(hand.center_mm, [200.0, 15.0, 2900.0]);
        let neck = e.spheres[Joint::Neck.index()];
        assert_eq!(neck.frames_used, 0);
        assert!(neck.radius_mm.is_nan() && neck.center_mm.iter().all(|c| c.is_nan()));
    }

    #[test]
    fn unusable_values_marked_measured_are_ignored_and_counted() {
        let mut m = FrameMeasurement::empty(1, 2, 1);
        m.set_measure(Measure::Height, Ok(1750.0));
        m.set_measure(Measure::ShoulderWidth, Ok(f32::NAN));
        m.set_measure(Measure::HipWidth, Ok(-4.0));
        m.set_measure(Measure::HeadWidth, Err(NotMeasuredReason::LimbOverBody));
        m.spheres[Joint::Head.index()] = SphereMeasurement::fitted(Sphere {
            center_mm: [0.0, 700.0, 3000.0],
            radius_mm: 90.0,
            bound: RadiusBound::Depth,
        });
        m.spheres[Joint::Neck.index()] = SphereMeasurement::fitted(Sphere {
            center_mm: [f32::INFINITY, 0.0, 0.0],
            radius_mm: 50.0,
            bound: RadiusBound::Depth,
        });
        m.spheres[Joint::LeftHand.index()] =
            SphereMeasurement::missing([150.0, 20.0, 2800.0], NoSphereReason::JointOffSubject);
        m.spheres[Joint::RightHand.index()] =
            SphereMeasurement::missing([-150.0, 20.0, 2800.0], NoSphereReason::JointLost);
        let (s, ignored) = FrameSample::from_measurement(&m);
        let hand = |j: Joint| s.spheres[j.index()];
        assert_eq!(hand(Joint::LeftHand).center_mm, [150.0, 20.0, 2800.0]);
        assert!(hand(Joint::LeftHand).radius_mm.is_nan());
        assert!(hand(Joint::RightHand).center_mm.iter().all(|c| c.is_nan()));
        assert_eq!(ignored, 3);
        assert_eq!(s.measures_mm[Measure::Height.index()], 1750.0);
        assert!(s.measures_mm[Measure::ShoulderWidth.index()].is_nan());
        assert!(s.measures_mm[Measure::HipWidth.index()].is_nan());
        assert_eq!(s.spheres[Joint::Head.index()].radius_mm, 90.0);
        assert!(s.spheres[Joint::Neck.index()].radius_mm.is_nan());
        assert!(!s.is_empty());
        assert!(
            FrameSample::from_measurement(&FrameMeasurement::empty(1, 2, 1))
                .0
                .is_empty()
        );
    }
}
