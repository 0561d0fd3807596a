//! A real depth sensor's faults (docs/contracts.md, contract 1, "Depth noise"), applied to the
//! synthetic sensor's exact frames. Every fault is separately switchable and
//! parameterised; [`SensorFaults::default`] is a realistic Kinect v1 and
//! [`SensorFaults::none`] is exact geometry.
//!
//! - depth noise σ(Z) = 1.425e-3 · Z² (Z, σ in metres; Khoshelham & Elberink 2012);
//! - Kinect v1 disparity quantisation: depth steps of 2.85e-3 · Z² (m), i.e. a uniform
//!   grid in 1/Z;
//! - missing pixels (0) and flying pixels (between foreground and background) along the
//!   silhouette;
//! - label-map errors of a pixel or two along the silhouette;
//! - per-frame joint jitter, a per-subject joint bias and lost joints (confidence 0);
//! - the subject's natural sway and breathing.
//!
//! The per-frame work is table lookups and a fast counter-based RNG so the cycle mode
//! reaches ≥ 1,000 frames/s; the tables come from `rand_chacha`, so a seed reproduces a
//! recording to the byte.

use fitroom_shared_types::{JOINT_COUNT, Joint, JointSample};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;
use serde::{Deserialize, Serialize};

use crate::geometry::Vec3;
use crate::render::PixelBox;
use crate::tracker_model::{self, PersonError};

/// Depth noise σ(Z) = `coefficient_per_m` · Z², Z and σ in metres.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields, rename_all = "kebab-case")]
pub struct DepthNoise {
    pub enabled: bool,
    pub coefficient_per_m: f32,
}
impl Default for DepthNoise {
    fn default() -> Self {
        Self {
            enabled: true,
            coefficient_per_m: 1.425e-3,
        }
    }
}

/// Disparity quantisation: depth takes only values `1 / (n · step_per_m)` m, whose
/// spacing is `step_per_m` · Z² (Kinect v1: 1/8-pixel disparity, 2.85e-3 · Z²).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields, rename_all = "kebab-case")]
pub struct DisparityQuantisation {
    pub enabled: bool,
    pub step_per_m: f32,
}
impl Default for DisparityQuantisation {
    fn default() -> Self {
        Self {
            enabled: true,
            step_per_m: 2.85e-3,
        }
    }
}

/// Silhouette pixels that read 0 (no reading).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields, rename_all = "kebab-case")]
pub struct EdgeDropout {
    pub enabled: bool,
    /// Probability that a subject pixel on the silhouette reads 0.
    pub probability: f32,
}
impl Default for EdgeDropout {
    fn default() -> Self {
        Self {
            enabled: true,
            probability: 0.25,
        }
    }
}

/// Silhouette pixels whose depth is a mix of foreground and background.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields, rename_all = "kebab-case")]
pub struct FlyingPixels {
    pub enabled: bool,
    /// Probability that a (not dropped) subject pixel on the silhouette flies.
    pub probability: f32,
}
impl Default for FlyingPixels {
    fn default() -> Self {
        Self {
            enabled: true,
            probability: 0.1,
        }
    }
}

/// The middleware's user map wrong by a pixel or two along the silhouette.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields, rename_all = "kebab-case")]
pub struct LabelErrors {
    pub enabled: bool,
    /// Probability that a pixel of the first ring inside (outside) the silhouette is
    /// labelled background (subject); the second ring flips with half of it.
    pub probability: f32,
    /// 1 or 2: how many rings may flip.
    pub max_width_px: u8,
}
impl Default for LabelErrors {
    fn default() -> Self {
        Self {
            enabled: true,
            probability: 0.2,
            max_width_px: 2,
        }
    }
}

/// The joints' error from frame to frame: by default a real tracker's
/// ([`crate::tracker_model`]: a slow AR(1) wander with τ = 1 s and white jitter, per
/// joint and axis as measured on Kinect v1 skeletons); with `sigma-mm`, independent
/// Gaussian error of that SD on every joint coordinate, every frame, instead.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields, rename_all = "kebab-case")]
pub struct JointJitter {
    pub enabled: bool,
    pub sigma_mm: Option<f32>,
}
impl Default for JointJitter {
    fn default() -> Self {
        Self {
            enabled: true,
            sigma_mm: None,
        }
    }
}

/// The joints' error constant per subject (the tracker's systematic error): by default a
/// real tracker's ([`crate::tracker_model`]: per-joint offsets with the measured
/// left–right correlations and a shared width factor); with `sigma-mm`, an independent
/// Gaussian offset of that SD on every joint coordinate instead.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields, rename_all = "kebab-case")]
pub struct JointBias {
    pub enabled: bool,
    pub sigma_mm: Option<f32>,
    /// Moves both shoulder joints this far outward along the camera's X (away from each
    /// other; negative: inward), on top of the random offset and whether or not that is
    /// enabled: the experiment's test that a width follows the body, not the joints.
    pub shoulders_out_mm: f32,
}
impl Default for JointBias {
    fn default() -> Self {
        Self {
            enabled: true,
            sigma_mm: None,
            shoulders_out_mm: 0.0,
        }
    }
}

/// Joints the middleware loses (confidence 0) in a frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields, rename_all = "kebab-case")]
pub struct LostJoints {
    pub enabled: bool,
    /// Probability per joint and frame.
    pub probability: f32,
}
impl Default for LostJoints {
    fn default() -> Self {
        Self {
            enabled: true,
            probability: 0.01,
        }
    }
}

/// Postural sway: the body tilts about the ankles; amplitude at the vertex.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields, rename_all = "kebab-case")]
pub struct Sway {
    pub enabled: bool,
    /// Side-to-side amplitude at the top of the head (front-to-back is half of it).
    pub amplitude_mm: f32,
}
impl Default for Sway {
    fn default() -> Self {
        Self {
            enabled: true,
            amplitude_mm: 10.0,
        }
    }
}

/// Breathing: the chest grows by `amplitude` (fraction of its depth) at inspiration.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields, rename_all = "kebab-case")]
pub struct Breathing {
    pub enabled: bool,
    pub amplitude: f32,
}
impl Default for Breathing {
    fn default() -> Self {
        Self {
            enabled: true,
            amplitude: 0.015,
        }
    }
}

/// Every fault of the sensor model.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields, rename_all = "kebab-case")]
pub struct SensorFaults {
    pub depth_noise: DepthNoise,
    pub disparity_quantisation: DisparityQuantisation,
    pub edge_dropout: EdgeDropout,
    pub flying_pixels: FlyingPixels,
    pub label_errors: LabelErrors,
    pub joint_jitter: JointJitter,
    pub joint_bias: JointBias,
    pub lost_joints: LostJoints,
    pub sway: Sway,
    pub breathing: Breathing,
}

impl SensorFaults {
    /// Checks every value (enabled or not, so that turning a fault on later cannot make a
    /// bad value count): the key under `faults.` at fault and why. A probability must be
    /// in [0, 1]; a coefficient, σ, step or amplitude finite and ≥ 0 (and below an
    /// absurd bound: a metre of sway, breathing that doubles the chest).
    pub fn check(&self) -> Result<(), (&'static str, String)> {
        let probability = |key: &'static str, v: f32| {
            if v.is_finite() && (0.0..=1.0).contains(&v) {
                Ok(())
            } else {
                Err((key, format!("must be a probability in 0..=1, not {v}")))
            }
        };
        let amount = |key: &'static str, v: f32, max: f32, unit: &str| {
            if v.is_finite() && (0.0..=max).contains(&v) {
                Ok(())
            } else {
                Err((key, format!("must be a number in 0..={max}{unit}, not {v}")))
            }
        };
        amount(
            "faults.depth-noise.coefficient-per-m",
            self.depth_noise.coefficient_per_m,
            1.0,
            " (σ in m per m²)",
        )?;
        amount(
            "faults.disparity-quantisation.step-per-m",
            self.disparity_quantisation.step_per_m,
            1.0,
            " (m per m²)",
        )?;
        probability(
            "faults.edge-dropout.probability",
            self.edge_dropout.probability,
        )?;
        probability(
            "faults.flying-pixels.probability",
            self.flying_pixels.probability,
        )?;
        probability(
            "faults.label-errors.probability",
            self.label_errors.probability,
        )?;
        if let Some(sigma) = self.joint_jitter.sigma_mm {
            amount("faults.joint-jitter.sigma-mm", sigma, 1000.0, " mm")?;
        }
        if let Some(sigma) = self.joint_bias.sigma_mm {
            amount("faults.joint-bias.sigma-mm", sigma, 1000.0, " mm")?;
        }
        let out = self.joint_bias.shoulders_out_mm;
        if !(out.is_finite() && out.abs() <= 1000.0) {
            return Err((
                "faults.joint-bias.shoulders-out-mm",
                format!("must be a number in -1000..=1000 mm, not {out}"),
            ));
        }
        probability(
            "faults.lost-joints.probability",
            self.lost_joints.probability,
        )?;
        amount(
            "faults.sway.amplitude-mm",
            self.sway.amplitude_mm,
            1000.0,
            " mm",
        )?;
        amount(
            "faults.breathing.amplitude",
            self.breathing.amplitude,
            1.0,
            "",
        )?;
        Ok(())
    }

    /// No faults at all: exact geometry, a still subject.
    #[must_use]
    pub fn none() -> Self {
        let mut f = Self::default();
        f.depth_noise.enabled = false;
        f.disparity_quantisation.enabled = false;
        f.edge_dropout.enabled = false;
        f.flying_pixels.enabled = false;
        f.label_errors.enabled = false;
        f.joint_jitter.enabled = false;
        f.joint_bias.enabled = false;
        f.lost_joints.enabled = false;
        f.sway.enabled = false;
        f.breathing.enabled = false;
        f
    }
}

/// SplitMix64: a counter-based generator, enough for per-pixel noise.
#[derive(Clone, Copy, Debug)]
pub struct FastRng(u64);

impl FastRng {
    #[must_use]
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }

    /// A generator for `stream` (e.g. a frame index) of `seed`.
    #[must_use]
    pub fn for_stream(seed: u64, stream: u64) -> Self {
        let mut r = Self(seed ^ stream.wrapping_mul(0xD1B5_4A32_D192_ED03));
        r.next_u64();
        r
    }

    #[inline]
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    #[inline]
    pub fn next_f32(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 * (1.0 / (1u64 << 24) as f32)
    }
}

/// Pixels on and next to the subject's silhouette in an exact frame.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Silhouette {
    /// Subject pixels with a non-subject 4-neighbour, with the deepest neighbour's depth.
    pub inner: Vec<(u32, u16)>,
    /// Subject pixels next to `inner` (second ring inside).
    pub inner2: Vec<u32>,
    /// Non-subject pixels with a subject 4-neighbour.
    pub outer: Vec<u32>,
    /// Non-subject pixels next to `outer` (second ring outside).
    pub outer2: Vec<u32>,
}

impl Silhouette {
    /// Finds the silhouette of `label` within `bbox` (grown by two pixels).
    #[must_use]
    pub fn find(
        depth_mm: &[u16],
        labels: &[u8],
        width: u32,
        height: u32,
        bbox: PixelBox,
        label: u8,
    ) -> Self {
        let mut s = Silhouette::default();
        if bbox.is_empty() {
            return s;
        }
        let (w, h) = (width as i64, height as i64);
        let u0 = (bbox.u0 as i64 - 2).max(0);
        let v0 = (bbox.v0 as i64 - 2).max(0);
        let u1 = (bbox.u1 as i64 + 2).min(w);
        let v1 = (bbox.v1 as i64 + 2).min(h);
        let bw = (u1 - u0) as usize;
        // Ring marks within the grown box: 1 = inner, 2 = outer.
        let mut ring = vec![0u8; bw * (v1 - v0) as usize];
        let at = |u: i64, v: i64| (v * w + u) as usize;
        let is_subject =
            |u: i64, v: i64| u >= 0 && v >= 0 && u < w && v < h && labels[at(u, v)] == label;
        const N4: [(i64, i64); 4] = [(-1, 0), (1, 0), (0, -1), (0, 1)];
        for v in v0..v1 {
            for u in u0..u1 {
                let inside = is_subject(u, v);
                let mut boundary = false;
                let mut deepest = 0u16;
                for (du, dv) in N4 {
                    let (nu, nv) = (u + du, v + dv);
                    if nu < 0 || nv < 0 || nu >= w || nv >= h {
                        continue;
                    }
                    if is_subject(nu, nv) != inside {
                        boundary = true;
                        if inside {
                            deepest = deepest.max(depth_mm[at(nu, nv)]);
                        }
                    }
                }
                if boundary {
                    let i = at(u, v) as u32;
                    ring[(v - v0) as usize * bw + (u - u0) as usize] = if inside { 1 } else { 2 };
                    if inside {
                        s.inner.push((i, deepest));
                    } else {
                        s.outer.push(i);
                    }
                }
            }
        }
        for v in v0..v1 {
            for u in u0..u1 {
                if ring[(v - v0) as usize * bw + (u - u0) as usize] != 0 {
                    continue;
                }
                let inside = is_subject(u, v);
                let want = if inside { 1 } else { 2 };
                let next_to_ring = N4.iter().any(|(du, dv)| {
                    let (nu, nv) = (u + du, v + dv);
                    nu >= u0
                        && nv >= v0
                        && nu < u1
                        && nv < v1
                        && ring[(nv - v0) as usize * bw + (nu - u0) as usize] == want
                });
                if next_to_ring {
                    let i = at(u, v) as u32;
                    if inside {
                        s.inner2.push(i);
                    } else {
                        s.outer2.push(i);
                    }
                }
            }
        }
        s
    }
}

/// Number of entries of the Gaussian table (indexed by 12 random bits): 16 KiB, so the
/// per-pixel lookups stay in L1 (a 256 KiB table made the noise pass twice as slow).
const GAUSS_TABLE_BITS: u32 = 12;
const GAUSS_TABLE_LEN: usize = 1 << GAUSS_TABLE_BITS;

/// The faults of a [`SensorFaults`] prepared for fast per-frame use.
#[derive(Clone, Debug)]
pub struct FaultModel {
    pub config: SensorFaults,
    gauss: Vec<f32>,
    /// Quantised depth for each depth in mm (identity when quantisation is off).
    quantised_mm: Vec<u16>,
    /// σ in mm = `noise_mm_per_mm2` · Z², Z in mm.
    noise_mm_per_mm2: f32,
    /// Noisy, quantised depth for each depth below [`NOISY_TABLE_DEPTHS`] mm and each of
    /// [`NOISE_LEVELS`] equiprobable noise values: one lookup per pixel. Empty when the
    /// noise is off.
    noisy_mm: Vec<u16>,
}

/// Depths (mm) covered by the fused noise table; deeper readings take the slow path.
const NOISY_TABLE_DEPTHS: usize = 1 << 14;
/// Noise values per depth in the fused table (6 random bits).
const NOISE_LEVEL_BITS: u32 = 6;
const NOISE_LEVELS: usize = 1 << NOISE_LEVEL_BITS;

fn gaussian_levels_cached() -> &'static [f32; NOISE_LEVELS] {
    static LEVELS: std::sync::OnceLock<[f32; NOISE_LEVELS]> = std::sync::OnceLock::new();
    LEVELS.get_or_init(gaussian_levels)
}

/// The standard normal's quantiles at the centres of `NOISE_LEVELS` equal-probability
/// bins, rescaled to unit variance: a discrete Gaussian whose σ is exact.
fn gaussian_levels() -> [f32; NOISE_LEVELS] {
    // Acklam's rational approximation of the inverse normal CDF (|error| < 1.2e-9).
    fn inverse_normal(p: f64) -> f64 {
        const A: [f64; 6] = [
            -3.969_683_028_665_376e1,
            2.209_460_984_245_205e2,
            -2.759_285_104_469_687e2,
            1.383_577_518_672_69e2,
            -3.066_479_806_614_716e1,
            2.506_628_277_459_239,
        ];
        const B: [f64; 5] = [
            -5.447_609_879_822_406e1,
            1.615_858_368_580_409e2,
            -1.556_989_798_598_866e2,
            6.680_131_188_771_972e1,
            -1.328_068_155_288_572e1,
        ];
        const C: [f64; 6] = [
            -7.784_894_002_430_293e-3,
            -3.223_964_580_411_365e-1,
            -2.400_758_277_161_838,
            -2.549_732_539_343_734,
            4.374_664_141_464_968,
            2.938_163_982_698_783,
        ];
        const D: [f64; 4] = [
            7.784_695_709_041_462e-3,
            3.224_671_290_700_398e-1,
            2.445_134_137_142_996,
            3.754_408_661_907_416,
        ];
        let tail = |q: f64| {
            (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
                / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
        };
        if p < 0.02425 {
            tail((-2.0 * p.ln()).sqrt())
        } else if p > 1.0 - 0.02425 {
            -tail((-2.0 * (1.0 - p).ln()).sqrt())
        } else {
            let q = p - 0.5;
            let r = q * q;
            (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
                / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
        }
    }
    let raw: Vec<f64> = (0..NOISE_LEVELS)
        .map(|i| inverse_normal((i as f64 + 0.5) / NOISE_LEVELS as f64))
        .collect();
    let sd = (raw.iter().map(|g| g * g).sum::<f64>() / NOISE_LEVELS as f64).sqrt();
    std::array::from_fn(|i| (raw[i] / sd) as f32)
}

impl FaultModel {
    /// Prepares `config`; the Gaussian table is drawn from ChaCha8 seeded with `seed`.
    #[must_use]
    pub fn new(config: SensorFaults, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut gauss = Vec::with_capacity(GAUSS_TABLE_LEN);
        while gauss.len() < GAUSS_TABLE_LEN {
            // Box–Muller.
            let u1: f64 = rng.random::<f64>().max(1e-300);
            let u2: f64 = rng.random::<f64>();
            let r = (-2.0 * u1.ln()).sqrt();
            let a = std::f64::consts::TAU * u2;
            gauss.push((r * a.cos()) as f32);
            gauss.push((r * a.sin()) as f32);
        }
        let q = &config.disparity_quantisation;
        let quantised_mm: Vec<u16> = (0..=u16::MAX as u32)
            .map(|z| {
                if z == 0 || !q.enabled || !q.step_per_m.is_finite() || q.step_per_m <= 0.0 {
                    return z as u16;
                }
                let inverse_m = 1000.0 / z as f64;
                let step = q.step_per_m as f64;
                let n = (inverse_m / step).round().max(1.0);
                (1000.0 / (n * step)).round().clamp(1.0, 65535.0) as u16
            })
            .collect();
        let noise_mm_per_mm2 = config.depth_noise.coefficient_per_m * 1e-3;
        let noise_on = config.depth_noise.enabled && noise_mm_per_mm2 > 0.0;
        let noisy_mm = if noise_on {
            let levels = gaussian_levels();
            let mut table = vec![0u16; NOISY_TABLE_DEPTHS * NOISE_LEVELS];
            // Row 0 stays 0: no reading stays no reading.
            for z in 1..NOISY_TABLE_DEPTHS {
                let zf = z as f32;
                let sigma = noise_mm_per_mm2 * zf * zf;
                for (r, g) in levels.iter().enumerate() {
                    let noisy = (zf + sigma * g + 0.5).clamp(1.0, 65535.0) as u16;
                    table[(z << NOISE_LEVEL_BITS) | r] = quantised_mm[noisy as usize];
                }
            }
            table
        } else {
            Vec::new()
        };
        Self {
            config,
            gauss,
            quantised_mm,
            noise_mm_per_mm2,
            noisy_mm,
        }
    }

    /// A standard normal sample.
    #[inline]
    pub fn gauss(&self, rng: &mut FastRng) -> f32 {
        self.gauss[(rng.next_u64() >> (64 - GAUSS_TABLE_BITS)) as usize]
    }

    /// σ of the depth noise at `depth_mm`, in mm.
    #[must_use]
    pub fn noise_sigma_mm(&self, depth_mm: f32) -> f32 {
        self.noise_mm_per_mm2 * depth_mm * depth_mm
    }

    /// The quantised depth of `depth_mm`.
    #[must_use]
    pub fn quantise(&self, depth_mm: u16) -> u16 {
        self.quantised_mm[depth_mm as usize]
    }

    /// Applies the image faults to an exact frame whose subject `label` has the
    /// silhouette `silhouette`.
    pub fn apply_to_image(
        &self,
        rng: &mut FastRng,
        silhouette: &Silhouette,
        label: u8,
        depth_mm: &mut [u16],
        labels: &mut [u8],
    ) {
        let c = &self.config;
        let drop_p = if c.edge_dropout.enabled {
            c.edge_dropout.probability
        } else {
            0.0
        };
        let fly_p = if c.flying_pixels.enabled {
            c.flying_pixels.probability
        } else {
            0.0
        };
        if drop_p > 0.0 || fly_p > 0.0 {
            for &(i, deepest) in &silhouette.inner {
                let x = rng.next_f32();
                let i = i as usize;
                if x < drop_p {
                    depth_mm[i] = 0;
                } else if x < drop_p + fly_p && deepest > depth_mm[i] {
                    let mix = rng.next_f32();
                    let fg = depth_mm[i] as f32;
                    depth_mm[i] = (fg + mix * (deepest as f32 - fg)).round() as u16;
                }
            }
        }
        if c.label_errors.enabled && c.label_errors.probability > 0.0 {
            let p = c.label_errors.probability;
            let two = c.label_errors.max_width_px >= 2;
            for &(i, _) in &silhouette.inner {
                if rng.next_f32() < p {
                    labels[i as usize] = 0;
                }
            }
            for &i in &silhouette.outer {
                if rng.next_f32() < p {
                    labels[i as usize] = label;
                }
            }
            if two {
                for &i in &silhouette.inner2 {
                    if rng.next_f32() < 0.5 * p {
                        labels[i as usize] = 0;
                    }
                }
                for &i in &silhouette.outer2 {
                    if rng.next_f32() < 0.5 * p {
                        labels[i as usize] = label;
                    }
                }
            }
        }
        self.apply_noise_and_quantisation(rng, depth_mm);
    }

    /// Depth noise then disparity quantisation on every pixel with a reading.
    ///
    /// The noise is a discrete Gaussian of [`NOISE_LEVELS`] equiprobable values with the
    /// exact σ(Z); below [`NOISY_TABLE_DEPTHS`] mm noise and quantisation are one fused
    /// table lookup per pixel, which is what lets the cycle mode reach 1,000 frames/s.
    pub fn apply_noise_and_quantisation(&self, rng: &mut FastRng, depth_mm: &mut [u16]) {
        if !self.noisy_mm.is_empty() {
            let table = &self.noisy_mm[..];
            let levels = gaussian_levels_cached();
            let k = self.noise_mm_per_mm2;
            // Ten 6-bit noise levels per 64 random bits.
            for chunk in depth_mm.chunks_mut(10) {
                let bits = rng.next_u64();
                for (j, d) in chunk.iter_mut().enumerate() {
                    let r =
                        ((bits >> (NOISE_LEVEL_BITS as usize * j)) as usize) & (NOISE_LEVELS - 1);
                    let z = *d as usize;
                    *d = if z < NOISY_TABLE_DEPTHS {
                        table[(z << NOISE_LEVEL_BITS) | r]
                    } else {
                        let zf = z as f32;
                        let noisy = (zf + k * zf * zf * levels[r] + 0.5).clamp(1.0, 65535.0) as u16;
                        self.quantised_mm[noisy as usize]
                    };
                }
            }
        } else if self.config.disparity_quantisation.enabled {
            for d in depth_mm.iter_mut() {
                *d = self.quantised_mm[*d as usize];
            }
        }
    }

    /// A subject's constant joint error drawn from `rng` (zero when the fault is off),
    /// with the experiment's outward shift of the shoulders on top.
    #[must_use]
    pub fn joint_bias(&self, rng: &mut FastRng) -> PersonError {
        let b = &self.config.joint_bias;
        let mut person = match (b.enabled, b.sigma_mm) {
            (false, _) => PersonError::zero(),
            (true, None) => PersonError::draw(self, rng),
            (true, Some(sigma)) => PersonError {
                offset_mm: std::array::from_fn(|_| {
                    Vec3::new(self.gauss(rng), self.gauss(rng), self.gauss(rng)) * sigma
                }),
                width_factor: 0.0,
            },
        };
        for shoulder in [Joint::LeftShoulder, Joint::RightShoulder] {
            person.offset_mm[shoulder.index()].x += b.shoulders_out_mm;
        }
        person
    }

    /// The joints' error of `frame` ((lateral, up, forward) per joint, mm): the measured
    /// wander and jitter ([`tracker_model::frame_error`], from `seed` and the frame
    /// alone), or white noise of `sigma-mm` from `rng`; zero when the fault is off.
    #[must_use]
    pub fn frame_joint_error(
        &self,
        rng: &mut FastRng,
        seed: u64,
        frame: u64,
        fps: u32,
    ) -> [Vec3; JOINT_COUNT] {
        let j = &self.config.joint_jitter;
        match (j.enabled, j.sigma_mm) {
            (false, _) => [Vec3::zeros(); JOINT_COUNT],
            (true, None) => tracker_model::frame_error(self, seed, frame, fps),
            (true, Some(sigma)) => std::array::from_fn(|_| {
                Vec3::new(self.gauss(rng), self.gauss(rng), self.gauss(rng)) * sigma
            }),
        }
    }

    /// The middleware's report of the true joints `joints_mm` (camera coordinates) with
    /// the subject's constant error `person` and this frame's `frame_mm`; `rng` decides
    /// which joints are lost.
    #[must_use]
    pub fn report_joints(
        &self,
        rng: &mut FastRng,
        joints_mm: &[Vec3; JOINT_COUNT],
        person: &PersonError,
        frame_mm: &[Vec3; JOINT_COUNT],
    ) -> [JointSample; JOINT_COUNT] {
        let c = &self.config;
        let reported = person.apply(joints_mm, frame_mm);
        std::array::from_fn(|j| {
            let p = reported[j];
            let lost = c.lost_joints.enabled && rng.next_f32() < c.lost_joints.probability;
            JointSample {
                position_mm: [p.x, p.y, p.z],
                confidence: if lost { 0.0 } else { 1.0 },
            }
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square_frame() -> (Vec<u16>, Vec<u8>, PixelBox) {
        // 20×20, a 10×10 subject at 2000 mm in front of a wall at 4000 mm.
        let mut depth = vec![4000u16; 400];
        let mut labels = vec![0u8; 400];
        for v in 5..15 {
            for u in 5..15 {
                depth[v * 20 + u] = 2000;
                labels[v * 20 + u] = 1;
            }
        }
        (
            depth,
            labels,
            PixelBox {
                u0: 5,
                v0: 5,
                u1: 15,
                v1: 15,
            },
        )
    }

    fn only(f: impl FnOnce(&mut SensorFaults)) -> SensorFaults {
        let mut c = SensorFaults::none();
        f(&mut c);
        c
    }

    #[test]
    fn silhouette_rings_of_a_square() {
        let (depth, labels, b) = square_frame();
        let s = Silhouette::find(&depth, &labels, 20, 20, b, 1);
        assert_eq!(s.inner.len(), 36);
        assert_eq!(s.outer.len(), 40);
        assert_eq!(s.inner2.len(), 28);
        assert!(s.inner.iter().all(|&(_, deepest)| deepest == 4000));
    }

    #[test]
    fn no_faults_leave_the_frame_exact() {
        let (mut depth, mut labels, b) = square_frame();
        let (d0, l0) = (depth.clone(), labels.clone());
        let m = FaultModel::new(SensorFaults::none(), 1);
        let s = Silhouette::find(&depth, &labels, 20, 20, b, 1);
        m.apply_to_image(&mut FastRng::new(5), &s, 1, &mut depth, &mut labels);
        assert_eq!((depth, labels), (d0, l0));
        let bias = m.joint_bias(&mut FastRng::new(1));
        let truth = [Vec3::new(1.0, 2.0, 3.0); JOINT_COUNT];
        let frame = m.frame_joint_error(&mut FastRng::new(3), 4, 5, 30);
        let j = m.report_joints(&mut FastRng::new(2), &truth, &bias, &frame);
        assert!(
            j.iter()
                .all(|s| s.position_mm == [1.0, 2.0, 3.0] && s.confidence == 1.0)
        );
    }

    #[test]
    fn depth_noise_has_the_khoshelham_sigma() {
        let m = FaultModel::new(only(|c| c.depth_noise.enabled = true), 7);
        let mut depth = vec![3000u16; 200_000];
        m.apply_noise_and_quantisation(&mut FastRng::new(3), &mut depth);
        let n = depth.len() as f64;
        let mean = depth.iter().map(|&d| d as f64).sum::<f64>() / n;
        let sd = (depth
            .iter()
            .map(|&d| (d as f64 - mean).powi(2))
            .sum::<f64>()
            / n)
            .sqrt();
        assert!((mean - 3000.0).abs() < 0.2, "{mean}");
        assert!((sd - 12.825).abs() < 0.3, "{sd}"); // 1.425e-3 · 3² m
    }

    #[test]
    fn quantisation_steps_grow_with_the_square_of_depth() {
        let m = FaultModel::new(only(|c| c.disparity_quantisation.enabled = true), 1);
        let distinct = |lo: u16, hi: u16| {
            let mut v: Vec<u16> = (lo..hi).map(|z| m.quantise(z)).collect();
            v.dedup();
            v
        };
        let near = distinct(1000, 1100);
        let far = distinct(3000, 3300);
        // Steps of ≈ 2.85 mm at 1 m and ≈ 25.6 mm at 3 m.
        let near_step = 100.0 / near.len() as f32;
        let far_step = 300.0 / far.len() as f32;
        assert!((near_step - 2.85).abs() < 0.4, "{near_step}");
        assert!((far_step - 25.6).abs() < 4.0, "{far_step}");
        assert_eq!(m.quantise(0), 0);
    }

    #[test]
    fn edge_dropout_zeroes_only_silhouette_pixels() {
        let (mut depth, mut labels, b) = square_frame();
        let d0 = depth.clone();
        let m = FaultModel::new(
            only(|c| {
                c.edge_dropout.enabled = true;
                c.edge_dropout.probability = 1.0;
            }),
            1,
        );
        let s = Silhouette::find(&depth, &labels, 20, 20, b, 1);
        m.apply_to_image(&mut FastRng::new(5), &s, 1, &mut depth, &mut labels);
        let edge: Vec<usize> = s.inner.iter().map(|&(i, _)| i as usize).collect();
        for i in 0..400 {
            if edge.contains(&i) {
                assert_eq!(depth[i], 0);
            } else {
                assert_eq!(depth[i], d0[i]);
            }
        }
    }

    #[test]
    fn flying_pixels_lie_between_foreground_and_background() {
        let (mut depth, mut labels, b) = square_frame();
        let m = FaultModel::new(
            only(|c| {
                c.flying_pixels.enabled = true;
                c.flying_pixels.probability = 1.0;
            }),
            1,
        );
        let s = Silhouette::find(&depth, &labels, 20, 20, b, 1);
        m.apply_to_image(&mut FastRng::new(5), &s, 1, &mut depth, &mut labels);
        let mut changed = 0;
        for &(i, _) in &s.inner {
            let d = depth[i as usize];
            assert!((2000..=4000).contains(&d), "{d}");
            changed += usize::from(d != 2000);
        }
        assert!(changed > 30, "{changed}");
        assert_eq!(depth[10 * 20 + 10], 2000);
    }

    #[test]
    fn label_errors_flip_at_most_two_pixels_from_the_silhouette() {
        let (mut depth, mut labels, b) = square_frame();
        let l0 = labels.clone();
        let m = FaultModel::new(
            only(|c| {
                c.label_errors.enabled = true;
                c.label_errors.probability = 1.0;
            }),
            1,
        );
        let s = Silhouette::find(&depth, &labels, 20, 20, b, 1);
        m.apply_to_image(&mut FastRng::new(5), &s, 1, &mut depth, &mut labels);
        let changed: Vec<usize> = (0..400).filter(|&i| labels[i] != l0[i]).collect();
        assert!(!changed.is_empty());
        for i in changed {
            let (u, v) = ((i % 20) as i32, (i / 20) as i32);
            // Distance to the square's border (between pixel 4|5 and 14|15).
            let du = (u - 4)
                .abs()
                .min((u - 5).abs())
                .min((u - 14).abs())
                .min((u - 15).abs());
            let dv = (v - 4)
                .abs()
                .min((v - 5).abs())
                .min((v - 14).abs())
                .min((v - 15).abs());
            assert!(du.min(dv) <= 1, "pixel {u},{v}");
        }
    }

    #[test]
    fn joint_jitter_bias_and_loss_change_the_report() {
        let truth = [Vec3::new(0.0, 0.0, 3000.0); JOINT_COUNT];
        let jitter = FaultModel::new(only(|c| c.joint_jitter.enabled = true), 1);
        let zero = [Vec3::zeros(); JOINT_COUNT];
        let still = PersonError::zero();
        let report = |m: &FaultModel, person: &PersonError, frame: u64| {
            let e = m.frame_joint_error(&mut FastRng::new(frame), 11, frame, 30);
            m.report_joints(&mut FastRng::new(1), &truth, person, &e)
        };
        let (a, b) = (report(&jitter, &still, 1), report(&jitter, &still, 2));
        assert_ne!(a, b);
        // The measured hands' wander (15 mm) and jitter (≤ 14 mm) are the largest.
        assert!(
            a.iter()
                .all(|s| (s.position_mm[2] - 3000.0).abs() < 25.0 * 6.0)
        );
        let iso = FaultModel::new(
            only(|c| {
                c.joint_jitter.enabled = true;
                c.joint_jitter.sigma_mm = Some(8.0);
            }),
            1,
        );
        assert_ne!(report(&iso, &still, 1), report(&iso, &still, 2));

        let biased = FaultModel::new(only(|c| c.joint_bias.enabled = true), 1);
        let bias = biased.joint_bias(&mut FastRng::new(9));
        let a = biased.report_joints(&mut FastRng::new(1), &truth, &bias, &zero);
        let b = biased.report_joints(&mut FastRng::new(2), &truth, &bias, &zero);
        assert_eq!(a, b, "a bias is the same every frame");
        assert!(a.iter().any(|s| s.position_mm != [0.0, 0.0, 3000.0]));

        let lossy = FaultModel::new(
            only(|c| {
                c.lost_joints.enabled = true;
                c.lost_joints.probability = 0.5;
            }),
            1,
        );
        let r = lossy.report_joints(&mut FastRng::new(1), &truth, &still, &zero);
        let lost = r.iter().filter(|s| s.confidence == 0.0).count();
        assert!(lost > 0 && lost < JOINT_COUNT, "{lost}");
    }

    #[test]
    fn faults_config_reads_kebab_case_and_rejects_unknown_keys() {
        let c: SensorFaults = serde_json::from_str(
            r#"{"depth-noise": {"enabled": false}, "sway": {"amplitude-mm": 4}}"#,
        )
        .unwrap();
        assert!(!c.depth_noise.enabled);
        assert_eq!(c.sway.amplitude_mm, 4.0);
        assert!(c.edge_dropout.enabled);
        assert!(serde_json::from_str::<SensorFaults>(r#"{"noise": {}}"#).is_err());
    }
}
