//! The synthetic tracker's default error model, measured on real Kinect v1 skeletons
//! (UTKinect-Action3D: 10 subjects tracked twice, 15,860 samples;
//! `docs/tracker-error-model.md` has the source, the method and every number; only the
//! statistics are here, no data).
//!
//! Three terms, each per joint and axis (lateral = the camera's X, outward for a joint
//! of a left/right pair; up = Y; forward = towards the camera, −Z):
//! - **per person**, drawn once per subject: the session-to-session offset SDs (the
//!   same person tracked twice, so the tracker's own error, not anatomy), with the
//!   pairs' measured left–right correlations, and one width factor shared by the
//!   shoulders' and the hips' spread (their size-removed spreads correlate at 0.95; its
//!   SD is the shoulder spread's session SD, 2.5 %);
//! - **slow wander**, an AR(1) process with τ = 1 s (the bones' autocorrelation:
//!   τ = 0.8–1.5 s), its stationary SD the still windows' wander over 0.45 (what an AR(1)
//!   of that τ leaves about a 1.1 s trend);
//! - **white jitter** per frame, the still windows' residual about a quadratic.
//!
//! Where the recordings give no number for a joint, the nearest measured one stands in,
//! said at the constant. The recordings were smoothed before they were stored, so the
//! white jitter is that of a filtered stream (a raw tracker's is larger).

use fitroom_shared_types::{JOINT_COUNT, Joint};

use crate::faults::{FastRng, FaultModel};
use crate::geometry::Vec3;

/// SDs of one joint's error, mm, per axis (lateral, up, forward).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointErrorSd {
    /// Per person, constant over a session.
    pub person_mm: [f32; 3],
    /// The slow wander's stationary SD.
    pub wander_mm: [f32; 3],
    /// Per-frame white jitter.
    pub white_mm: [f32; 3],
}

const fn sd(person_mm: [f32; 3], wander_mm: [f32; 3], white_mm: [f32; 3]) -> JointErrorSd {
    JointErrorSd {
        person_mm,
        wander_mm,
        white_mm,
    }
}

/// The measured model, indexed by joint (contract 1's order).
/// - Head: person 7.6 / 5.3 / 3.8; wander 2.8 / 0.8 / 2.1 → over 0.45; jitter 0.9 / 0.2 / 0.4.
/// - Neck (Kinect's ShoulderCenter): person up 6.1 (its other axes are fixed by the
///   body frame the offsets were measured in; up stands in for them); wander 2.0 /
///   1.4 / 1.7; jitter 0.3 / 1.0 / 0.2.
/// - Shoulders: person 6.7 / 5.3 / 7.2 (the means of left and right); wander 2.2 /
///   1.0 / 2.0, laterally the spread's episode SD (9.2 mm → 6.5 per shoulder);
///   jitter 0.5.
/// - Elbows: person 5.0 (the upper arm's session SD, on every axis); wander 5.0 / 3.0 /
///   7.4; jitter 1.5 / 2.1 / 2.6.
/// - Hands: person 4.4 (the forearm's session SD); wander 18.6 / 10.1 / 19.1, capped at
///   15 (the still windows' hands still gesture); jitter 13.8 / 6.7 / 7.9.
/// - Torso (Kinect's Spine) and hips: person 2.4; wander 1.4 / 1.2 / 1.1 and
///   1.5 / 0.8 / 1.3; jitter 0.2–0.5.
/// - Knees: person 12.7 (the thigh's session SD, on every axis); wander 0.9; jitter 0.2.
/// - Feet: person 12.0 (the shin's session SD); wander 3.3 / 3.0 / 6.2; jitter 2.3 /
///   1.8 / 4.5.
pub const MEASURED: [JointErrorSd; JOINT_COUNT] = {
    const W: f32 = 1.0 / 0.45;
    let head = sd(
        [7.6, 5.3, 3.8],
        [2.8 * W, 0.8 * W, 2.1 * W],
        [0.9, 0.2, 0.4],
    );
    let neck = sd([6.1; 3], [2.0 * W, 1.4 * W, 1.7 * W], [0.3, 1.0, 0.2]);
    let shoulder = sd([6.7, 5.3, 7.2], [6.5, 1.0 * W, 2.0 * W], [0.5; 3]);
    let elbow = sd([5.0; 3], [5.0 * W, 3.0 * W, 7.4 * W], [1.5, 2.1, 2.6]);
    let hand = sd([4.4; 3], [15.0; 3], [13.8, 6.7, 7.9]);
    let torso = sd([2.4; 3], [1.4 * W, 1.2 * W, 1.1 * W], [0.2; 3]);
    let hip = sd([2.4; 3], [1.5 * W, 0.8 * W, 1.3 * W], [0.35; 3]);
    let knee = sd([12.7; 3], [0.9 * W; 3], [0.2; 3]);
    let foot = sd([12.0; 3], [3.3 * W, 3.0 * W, 6.2 * W], [2.3, 1.8, 4.5]);
    let mut m = [torso; JOINT_COUNT];
    m[Joint::Head.index()] = head;
    m[Joint::Neck.index()] = neck;
    m[Joint::Torso.index()] = torso;
    m[Joint::LeftShoulder.index()] = shoulder;
    m[Joint::RightShoulder.index()] = shoulder;
    m[Joint::LeftElbow.index()] = elbow;
    m[Joint::RightElbow.index()] = elbow;
    m[Joint::LeftHand.index()] = hand;
    m[Joint::RightHand.index()] = hand;
    m[Joint::LeftHip.index()] = hip;
    m[Joint::RightHip.index()] = hip;
    m[Joint::LeftKnee.index()] = knee;
    m[Joint::RightKnee.index()] = knee;
    m[Joint::LeftFoot.index()] = foot;
    m[Joint::RightFoot.index()] = foot;
    m
};

/// The left–right correlation of the per-person offsets of a pair, per axis (lateral
/// measured outward, so +1 is both moving out), where measured: shoulders outward 0.62,
/// up 0.36, forward 0.98; hips outward 0.997, up 0.91, forward −0.92 (the hip line
/// twisted against the shoulders). Other pairs: uncorrelated.
const PAIRS: [(Joint, Joint, [f32; 3]); 2] = [
    (
        Joint::LeftShoulder,
        Joint::RightShoulder,
        [0.62, 0.36, 0.98],
    ),
    (Joint::LeftHip, Joint::RightHip, [0.997, 0.91, -0.92]),
];

/// SD of the width factor shared by the shoulders' and hips' spread: the shoulder
/// spread's session SD, 8.3 mm of 330 (2.5 %).
pub const WIDTH_FACTOR_SD: f32 = 0.025;

/// The slow wander's time constant, s.
pub const WANDER_TAU_S: f32 = 1.0;

/// Past frames the wander sums (φ^128 < 0.02 at 30 frames/s: the truncation loses
/// less than 0.1 % of its variance).
const WANDER_TERMS: u64 = 128;

/// One subject's constant error: an offset per joint (lateral outward for a pair's
/// joints) and the width factor.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PersonError {
    /// Per joint, (lateral, up, forward), mm.
    pub offset_mm: [Vec3; JOINT_COUNT],
    /// The shoulders' and hips' spread are scaled by `1 + width_factor` about their
    /// midpoints.
    pub width_factor: f32,
}

impl PersonError {
    /// No error.
    #[must_use]
    pub fn zero() -> Self {
        Self {
            offset_mm: [Vec3::zeros(); JOINT_COUNT],
            width_factor: 0.0,
        }
    }

    /// A subject's error drawn from `rng` with `model`'s per-person SDs.
    #[must_use]
    pub fn draw(faults: &FaultModel, rng: &mut FastRng) -> Self {
        let mut g = || faults.gauss(rng);
        let mut offset_mm: [Vec3; JOINT_COUNT] = std::array::from_fn(|_| Vec3::zeros());
        for joint in Joint::ALL {
            let s = MEASURED[joint.index()].person_mm;
            offset_mm[joint.index()] = Vec3::new(s[0] * g(), s[1] * g(), s[2] * g());
        }
        // A pair's correlated part: one shared draw per axis replaces part of each
        // side's own, `√|ρ|` of it, the right side's sign following ρ's.
        for (left, right, rho) in PAIRS {
            let s = MEASURED[left.index()].person_mm;
            for axis in 0..3 {
                let shared = g();
                let (own, common) = ((1.0 - rho[axis].abs()).sqrt(), rho[axis].abs().sqrt());
                let sign = rho[axis].signum();
                offset_mm[left.index()][axis] = s[axis] * (own * g() + common * shared);
                offset_mm[right.index()][axis] = s[axis] * (own * g() + sign * common * shared);
            }
        }
        Self {
            offset_mm,
            width_factor: WIDTH_FACTOR_SD * g(),
        }
    }

    /// `joints_mm` (camera coordinates) with this error and `frame_mm` (the wander and
    /// jitter, (lateral, up, forward) per joint) added.
    #[must_use]
    pub fn apply(
        &self,
        joints_mm: &[Vec3; JOINT_COUNT],
        frame_mm: &[Vec3; JOINT_COUNT],
    ) -> [Vec3; JOINT_COUNT] {
        let mut out = *joints_mm;
        // Lateral errors of a pair's joints point outward (away from the pair's middle).
        let mut outward = [1.0f32; JOINT_COUNT];
        for (left, right) in [
            (Joint::LeftShoulder, Joint::RightShoulder),
            (Joint::LeftHip, Joint::RightHip),
            (Joint::LeftElbow, Joint::RightElbow),
            (Joint::LeftHand, Joint::RightHand),
            (Joint::LeftKnee, Joint::RightKnee),
            (Joint::LeftFoot, Joint::RightFoot),
        ] {
            let (l, r) = (joints_mm[left.index()], joints_mm[right.index()]);
            let mid_x = 0.5 * (l.x + r.x);
            outward[left.index()] = if l.x >= mid_x { 1.0 } else { -1.0 };
            outward[right.index()] = -outward[left.index()];
            if matches!(left, Joint::LeftShoulder | Joint::LeftHip) {
                out[left.index()].x += self.width_factor * (l.x - mid_x);
                out[right.index()].x += self.width_factor * (r.x - mid_x);
            }
        }
        for joint in Joint::ALL {
            let i = joint.index();
            let e = self.offset_mm[i] + frame_mm[i];
            out[i] += Vec3::new(outward[i] * e.x, e.y, -e.z);
        }
        out
    }
}

/// The wander and white jitter of every joint at `frame` ((lateral, up, forward), mm),
/// a function of `seed` and the frame alone (frames may be rendered in any order): the
/// wander is its AR(1)'s moving-average form, `√(1 − φ²)·σ·Σ φ^k ε(frame − k)`, over
/// `WANDER_TERMS` past frames of unit normal innovations drawn per frame from `seed`.
#[must_use]
pub fn frame_error(faults: &FaultModel, seed: u64, frame: u64, fps: u32) -> [Vec3; JOINT_COUNT] {
    let phi = (-1.0 / (fps.max(1) as f32 * WANDER_TAU_S)).exp();
    let gain = (1.0 - phi * phi).sqrt();
    let mut wander = [[0.0f32; 3]; JOINT_COUNT];
    let mut weight = gain;
    for k in 0..WANDER_TERMS {
        let mut rng = FastRng::for_stream(seed, frame.wrapping_sub(k));
        for w in &mut wander {
            for c in w.iter_mut() {
                *c += weight * faults.gauss(&mut rng);
            }
        }
        weight *= phi;
    }
    let mut white = FastRng::for_stream(seed ^ 0x00A1_7E00_0000_0000, frame);
    std::array::from_fn(|i| {
        let m = MEASURED[i];
        Vec3::from_fn(|axis, _| {
            m.wander_mm[axis] * wander[i][axis] + m.white_mm[axis] * faults.gauss(&mut white)
        })
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::faults::SensorFaults;

    fn model() -> FaultModel {
        FaultModel::new(SensorFaults::default(), 1)
    }

    #[test]
    fn the_person_offsets_have_the_measured_spread_and_pair_correlation() {
        let m = model();
        let n = 4000u32;
        let (mut sum_sq, mut cross, mut width_sq) = (0.0f64, 0.0f64, 0.0f64);
        let (l, r) = (Joint::LeftHip.index(), Joint::RightHip.index());
        for i in 0..n {
            let e = PersonError::draw(&m, &mut FastRng::for_stream(7, u64::from(i)));
            sum_sq += f64::from(e.offset_mm[l].z).powi(2);
            cross += f64::from(e.offset_mm[l].z * e.offset_mm[r].z);
            width_sq += f64::from(e.width_factor).powi(2);
        }
        let sd = (sum_sq / f64::from(n)).sqrt();
        let rho = cross / sum_sq;
        let width_sd = (width_sq / f64::from(n)).sqrt();
        assert!((sd - 2.4).abs() < 0.15, "{sd}");
        assert!((rho + 0.92).abs() < 0.05, "{rho}");
        assert!(
            (width_sd - f64::from(WIDTH_FACTOR_SD)).abs() < 0.002,
            "{width_sd}"
        );
    }

    #[test]
    fn the_wander_has_its_sd_and_its_one_second_memory() {
        let m = model();
        let head = Joint::Head.index();
        let frames: Vec<f32> = (0..6000u64)
            .map(|f| frame_error(&m, 3, f, 30)[head].x)
            .collect();
        let n = frames.len() as f32;
        let mean = frames.iter().sum::<f32>() / n;
        let var = frames.iter().map(|x| (x - mean).powi(2)).sum::<f32>() / n;
        let expected = MEASURED[head].wander_mm[0].powi(2) + MEASURED[head].white_mm[0].powi(2);
        assert!((var / expected - 1.0).abs() < 0.25, "{var} vs {expected}");
        // Thirty frames (one τ) apart, the wander keeps e^-1 of its correlation.
        let lag = 30;
        let cov = frames
            .windows(lag + 1)
            .map(|w| (w[0] - mean) * (w[lag] - mean))
            .sum::<f32>()
            / (n - lag as f32);
        let r = cov / var;
        assert!((r - (-1.0f32).exp()).abs() < 0.15, "{r}");
        // The same frame is the same error, whatever was rendered before.
        assert_eq!(frame_error(&m, 3, 100, 30), frame_error(&m, 3, 100, 30));
    }

    #[test]
    fn a_wider_person_error_widens_the_shoulders_about_their_middle() {
        let mut joints = [Vec3::zeros(); JOINT_COUNT];
        joints[Joint::LeftShoulder.index()] = Vec3::new(-200.0, 0.0, 0.0);
        joints[Joint::RightShoulder.index()] = Vec3::new(200.0, 0.0, 0.0);
        let e = PersonError {
            width_factor: 0.1,
            ..PersonError::zero()
        };
        let out = e.apply(&joints, &[Vec3::zeros(); JOINT_COUNT]);
        assert_eq!(out[Joint::LeftShoulder.index()].x, -220.0);
        assert_eq!(out[Joint::RightShoulder.index()].x, 220.0);
    }
}
