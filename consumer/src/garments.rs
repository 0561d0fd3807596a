//! The garment catalogue and the avatar's reference body: the "cloth type" table of
//! Alg. 3 (lines 3–4 and 13: `width_main = t_proportion.width(ct)`, the cloth's width and
//! height that the shopper's estimated width and height are divided by).
//!
//! A garment mesh is modelled on a fit body. Its reference dimensions are that body's
//! **shoulder width** (biacromial breadth) and **height** (stature), in mm: the same two
//! primary dimensions the processor estimates (eq. 6–7), so a shopper with exactly the fit
//! body's dimensions gets a scale of 1. The paper scales every cloth type by these two
//! dimensions (the whole mesh by one factor per axis, no per-segment fit), trousers included.
//! A fit body may also give its **chest depth** (ANSUR II `chestdepth`, optional), the
//! reference of the consumer's `z-scale = "depth"` rule ([`crate::scale`]); every built-in
//! fit body gives it.
//!
//! A garment comes in sizes (men's and women's cuts), each modelled on its own fit body;
//! the garment is scaled against the chosen size's fit body. A size is chosen per window
//! in one of two ways:
//!
//! - **By body ranges** (the way EN 13402-3 / ISO 8559-2 size garments): the garment names
//!   its *primary* dimension(s) (a t-shirt: chest girth; women's trousers: waist and hip
//!   girth) and *secondary* ones (height), and each size gives the body range it is made
//!   for in each, in cm (`chest-girth-cm = [102, 110]`). A range includes its lower bound
//!   and excludes its upper one, so a shopper exactly on a shared boundary (102 cm) gets
//!   the larger size, as the standard's touching ranges need one side. The chosen size is
//!   the one whose ranges contain the shopper in every primary dimension, else the nearest
//!   one in them (the smallest Euclidean distance, in mm, from the shopper to the ranges);
//!   between sizes that are equally good in the primary dimensions (a garment with both
//!   cuts has a men's and a women's L whose chest ranges overlap) the secondary dimensions
//!   decide: first the size containing the shopper in more of them, then the one whose
//!   ranges' centres are nearer (in range widths), then catalogue order.
//!   [`Garment::recommend_by`] does this; [`SizeChoice::margin_mm`] says how far inside
//!   the size the shopper is, [`SizeChoice::dimension`] in which primary dimension.
//! - **By fit body** (the original rule, for a garment without primary dimensions, and the
//!   fallback when a primary dimension was not measured): the size whose fit body needs the
//!   least scaling to become the shopper, [`Garment::recommend`].
//!
//! **Cuts.** A kiosk does not know the shopper's sex, so a garment that lists both cuts
//! (`tshirt-men-women`) considers every size of both: the primary dimension picks the letter
//! size, and between a men's and a women's size that both contain the shopper the secondary
//! dimension (height) picks the cut. A kiosk that shows one rack only shows that cut's
//! garment (`tshirt-men`, `trousers-women`, ...).
//!
//! The built-in catalogue keeps the original `tshirt`, `dress` and `trousers` (men's and
//! women's S/M/L on ANSUR II p10/p50/p90 fit bodies, chosen by fit body) so existing kiosk
//! configurations keep their meaning, and adds EN 13402-3 letter sizes: `tshirt-men`,
//! `tshirt-women`, `tshirt-men-women`, `trousers-men`, `trousers-women`. Their ranges and
//! how their fit bodies were derived from ANSUR II (`data/anthropometry/ansur2-*.csv`) are
//! documented at [`EN13402_MEN_CHEST_CM`] and the tables after it, and in
//! `config/garments.toml`, which is the same catalogue as a documented example
//! configuration; `cargo run --release -p fitroom-consumer --example derive_fit_bodies --
//! --check` re-derives every built-in fit body and height range from the data.
//!
//! The window loop ([`crate::sessions`]) chooses by the garment's own rule
//! ([`Garment::recommend_by`] on the window's measures).

use std::fmt;

use serde::{Deserialize, Serialize};

/// A body dimension a garment size can be chosen by, in the shopper's measures.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum BodyDimension {
    /// Stature, floor to vertex.
    Height,
    /// Chest girth (men) or bust girth (women; the tape over the bust prominence): ISO
    /// 8559-1 / EN 13402-1 chest and bust girth, ANSUR II `chestcircumference`.
    ChestGirth,
    /// Waist girth (EN 13402-1: at the natural waistline; ANSUR II's
    /// `waistcircumference` is taken at the navel instead, so its waists read larger than the standard's).
    WaistGirth,
    /// Hip girth, the horizontal girth at the greatest buttock prominence (ANSUR II
    /// `buttockcircumference`).
    HipGirth,
    /// Biacromial breadth: the fit body's own width, not a size range; listed so the
    /// fallback to the fit-body rule can ask for it.
    ShoulderWidth,
}

impl BodyDimension {
    /// Every dimension, in code order.
    pub const ALL: [Self; 5] = [
        Self::Height,
        Self::ChestGirth,
        Self::WaistGirth,
        Self::HipGirth,
        Self::ShoulderWidth,
    ];

    /// The dimension's key in contract 3 (`body` and `scale.size.dimension`), in mm.
    #[must_use]
    pub const fn key(self) -> &'static str {
        match self {
            Self::Height => "height_mm",
            Self::ChestGirth => "chest_girth_mm",
            Self::WaistGirth => "waist_girth_mm",
            Self::HipGirth => "hip_girth_mm",
            Self::ShoulderWidth => "shoulder_width_mm",
        }
    }

    /// The catalogue's name (`primary = ["chest-girth"]`).
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Self::Height => "height",
            Self::ChestGirth => "chest-girth",
            Self::WaistGirth => "waist-girth",
            Self::HipGirth => "hip-girth",
            Self::ShoulderWidth => "shoulder-width",
        }
    }

    /// The key of a size's range in this dimension (`chest-girth-cm`); `None` for the
    /// shoulder width, which is a fit-body dimension, not a size range.
    #[must_use]
    pub const fn range_key(self) -> Option<&'static str> {
        match self {
            Self::Height => Some("height-cm"),
            Self::ChestGirth => Some("chest-girth-cm"),
            Self::WaistGirth => Some("waist-girth-cm"),
            Self::HipGirth => Some("hip-girth-cm"),
            Self::ShoulderWidth => None,
        }
    }

    /// A code for a binary sample (1.. in [`Self::ALL`] order; 0 is "none").
    #[must_use]
    pub const fn code(self) -> u32 {
        match self {
            Self::Height => 1,
            Self::ChestGirth => 2,
            Self::WaistGirth => 3,
            Self::HipGirth => 4,
            Self::ShoulderWidth => 5,
        }
    }

    /// The word a shop assistant uses for it on a body of `cut`: a woman's chest girth is
    /// her bust.
    #[must_use]
    pub const fn word(self, cut: Cut) -> &'static str {
        match (self, cut) {
            (Self::Height, _) => "height",
            (Self::ChestGirth, Cut::Men) => "chest",
            (Self::ChestGirth, Cut::Women) => "bust",
            (Self::WaistGirth, _) => "waist",
            (Self::HipGirth, _) => "hip",
            (Self::ShoulderWidth, _) => "shoulders",
        }
    }
}

/// The dimensions of a body a mesh was made for, in mm: the two primary ones and the
/// chest depth the `z-scale = "depth"` rule scales `z` against ([`crate::scale`]).
///
/// Equality treats two unknown (NaN) dimensions as equal: both say "not given", so a
/// reference without a chest depth equals itself.
#[derive(Clone, Copy, Debug)]
pub struct ReferenceBody {
    /// Biacromial breadth of the fit body.
    pub shoulder_width_mm: f32,
    /// Stature of the fit body, floor to vertex.
    pub height_mm: f32,
    /// Chest depth of the fit body (ANSUR II `chestdepth`: the horizontal depth of the
    /// trunk at the nipple level of men, the bust point of women); NaN when the
    /// catalogue does not give it.
    pub chest_depth_mm: f32,
}

impl PartialEq for ReferenceBody {
    fn eq(&self, other: &Self) -> bool {
        let same = |a: f32, b: f32| a == b || (a.is_nan() && b.is_nan());
        same(self.shoulder_width_mm, other.shoulder_width_mm)
            && same(self.height_mm, other.height_mm)
            && same(self.chest_depth_mm, other.chest_depth_mm)
    }
}

/// Which cut of a garment a size belongs to.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Cut {
    #[default]
    Men,
    Women,
}

impl Cut {
    /// `men` / `women`, as contract 3's JSON carries it.
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Cut::Men => "men",
            Cut::Women => "women",
        }
    }

    /// Contract 3's `garment_cut` code: 1 men's, 2 women's (0: no size).
    #[must_use]
    pub const fn code(self) -> u32 {
        match self {
            Cut::Men => 1,
            Cut::Women => 2,
        }
    }

    /// `men's` / `women's`, as a shop assistant says it.
    #[must_use]
    pub const fn possessive(self) -> &'static str {
        match self {
            Cut::Men => "men's",
            Cut::Women => "women's",
        }
    }
}

/// One size of a garment: its label, its cut, the fit body its mesh was modelled on and,
/// for a garment sized by body ranges, the body it is made for in each dimension.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
pub struct GarmentSize {
    /// The size's label (`S`, `M`, `L`, ...): at most 8 bytes, no NUL.
    pub size: String,
    pub cut: Cut,
    /// Biacromial breadth of the body this size's mesh was modelled on, mm.
    pub shoulder_width_mm: f32,
    /// Stature of the body this size's mesh was modelled on, mm.
    pub height_mm: f32,
    /// Chest depth of the body this size's mesh was modelled on, mm (ANSUR II
    /// `chestdepth`); `None`: unknown, so `z-scale = "depth"` falls back to `x`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub chest_depth_mm: Option<f32>,
    /// Statures this size is made for, `[from, to)` in cm.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub height_cm: Option<[f32; 2]>,
    /// Chest (men) or bust (women) girths this size is made for, `[from, to)` in cm.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub chest_girth_cm: Option<[f32; 2]>,
    /// Waist girths this size is made for, `[from, to)` in cm.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub waist_girth_cm: Option<[f32; 2]>,
    /// Hip girths this size is made for, `[from, to)` in cm.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hip_girth_cm: Option<[f32; 2]>,
}

impl GarmentSize {
    /// The fit body's primary dimensions.
    #[must_use]
    pub fn reference(&self) -> ReferenceBody {
        ReferenceBody {
            shoulder_width_mm: self.shoulder_width_mm,
            height_mm: self.height_mm,
            chest_depth_mm: self.chest_depth_mm.unwrap_or(f32::NAN),
        }
    }

    /// The size's range in `dimension`, `[from, to)` in cm, if it gives one.
    #[must_use]
    pub fn range_cm(&self, dimension: BodyDimension) -> Option<[f32; 2]> {
        match dimension {
            BodyDimension::Height => self.height_cm,
            BodyDimension::ChestGirth => self.chest_girth_cm,
            BodyDimension::WaistGirth => self.waist_girth_cm,
            BodyDimension::HipGirth => self.hip_girth_cm,
            BodyDimension::ShoulderWidth => None,
        }
    }

    /// `men's L`.
    #[must_use]
    pub fn label(&self) -> String {
        format!("{} {}", self.cut.possessive(), self.size)
    }
}

/// One garment of the catalogue: either one size (`shoulder-width-mm` and `height-mm` of
/// its fit body) or several (`sizes`, each with its own fit body, men's and women's cuts),
/// optionally sized by body ranges (`primary`, `secondary` and each size's ranges).
///
/// Deserializing checks the size system ([`Garment::check`]), so a configuration with
/// overlapping or inverted ranges does not load.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "GarmentToml", rename_all = "kebab-case")]
pub struct Garment {
    /// The id contract 3 carries in `scale.garment_id`: at most 32 bytes, no NUL.
    pub id: String,
    /// What a shop assistant calls it (`t-shirt`); empty: the id.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub name: String,
    /// What the garment is and which body its reference dimensions describe.
    #[serde(default)]
    pub description: String,
    /// A one-size garment: biacromial breadth of the body the mesh was modelled on, mm.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shoulder_width_mm: Option<f32>,
    /// A one-size garment: stature of the body the mesh was modelled on, mm.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub height_mm: Option<f32>,
    /// A one-size garment: chest depth of the body the mesh was modelled on, mm
    /// (optional: unknown, `z-scale = "depth"` falls back to `x`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub chest_depth_mm: Option<f32>,
    /// The dimensions a size is chosen by (EN 13402-2's primary dimensions); empty: by fit
    /// body. Every size gives a range in each.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub primary: Vec<BodyDimension>,
    /// The dimensions that choose between sizes equally good in the primary ones
    /// (EN 13402-2's secondary dimensions); a size may leave one out.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub secondary: Vec<BodyDimension>,
    /// The sizes, each with its fit body; the consumer recommends one per window.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub sizes: Vec<GarmentSize>,
}

/// [`Garment`] as the catalogue spells it, before [`Garment::check`].
#[derive(Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
struct GarmentToml {
    id: String,
    #[serde(default)]
    name: String,
    #[serde(default)]
    description: String,
    #[serde(default)]
    shoulder_width_mm: Option<f32>,
    #[serde(default)]
    height_mm: Option<f32>,
    #[serde(default)]
    chest_depth_mm: Option<f32>,
    #[serde(default)]
    primary: Vec<BodyDimension>,
    #[serde(default)]
    secondary: Vec<BodyDimension>,
    #[serde(default)]
    sizes: Vec<GarmentSize>,
}

impl TryFrom<GarmentToml> for Garment {
    type Error = GarmentError;

    fn try_from(t: GarmentToml) -> Result<Self, GarmentError> {
        let garment = Garment {
            id: t.id,
            name: t.name,
            description: t.description,
            shoulder_width_mm: t.shoulder_width_mm,
            height_mm: t.height_mm,
            chest_depth_mm: t.chest_depth_mm,
            primary: t.primary,
            secondary: t.secondary,
            sizes: t.sizes,
        };
        garment.check()?;
        Ok(garment)
    }
}

/// A garment whose size system cannot be used; the message names the garment and size.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub struct GarmentError {
    /// The garment's id.
    pub garment: String,
    /// The size (`men's L`), when the problem is one size's.
    pub size: Option<String>,
    pub problem: String,
}

impl fmt::Display for GarmentError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "garment \"{}\"", self.garment)?;
        if let Some(size) = &self.size {
            write!(f, ", size {size}")?;
        }
        write!(f, ": {}", self.problem)
    }
}

/// The size recommended for one body, and by how much.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SizeChoice {
    /// Index into [`Garment::sizes`]; `None` for a one-size garment.
    pub index: Option<usize>,
    /// The reference body the garment is scaled against (that size's fit body).
    pub reference: ReferenceBody,
    /// How much nearer the chosen size's fit body is than the next nearest size's, as a
    /// distance of scale factors (`0.02`: 2 % of a scale factor; 0: halfway between two
    /// sizes). NaN for a one-size garment. For a size chosen by body ranges it is the same
    /// quantity, so it may be negative there: another size's fit body would need less
    /// scaling. NaN when neither shoulder width nor height is known.
    pub margin: f32,
    /// For a size chosen by body ranges: how far inside the chosen size's range the
    /// shopper is in the primary dimension [`Self::dimension`], mm — the distance from the
    /// shopper's value to the nearer bound of the range beyond which another size of the
    /// same cut lies (a bound with no size beyond it, the smallest size's lower one, does
    /// not count while the shopper is inside it), the smallest over the primary
    /// dimensions. 0 on the lower bound (a range includes it); negative when the shopper
    /// is outside the range (no size contained them: by how much the nearest misses).
    /// NaN when the size was chosen by fit body, or the size has no other size beside it.
    pub margin_mm: f32,
    /// The primary dimension [`Self::margin_mm`] was measured in (the tightest one);
    /// `None` when the size was chosen by fit body.
    pub dimension: Option<BodyDimension>,
}

fn usable(v: f32) -> bool {
    v.is_finite() && v > 0.0
}

/// The distance `√((x_s − 1)² + (y_s − 1)²)` of the scale factors that map `r` onto a body
/// `shoulder_width_mm` wide and `height_mm` tall; an unknown dimension is left out.
fn scale_distance(shoulder_width_mm: f32, height_mm: f32, r: ReferenceBody) -> f32 {
    let term = |measured: f32, reference: f32| {
        if usable(measured) && usable(reference) {
            let d = measured / reference - 1.0;
            d * d
        } else {
            0.0
        }
    };
    (term(shoulder_width_mm, r.shoulder_width_mm) + term(height_mm, r.height_mm)).sqrt()
}

/// How far `v_mm` lies outside `[lo, hi)` (cm), in mm; 0 inside.
fn outside_mm(v_mm: f32, [lo, hi]: [f32; 2]) -> f32 {
    (lo * 10.0 - v_mm).max(v_mm - hi * 10.0).max(0.0)
}

fn contains(v_mm: f32, [lo, hi]: [f32; 2]) -> bool {
    lo * 10.0 <= v_mm && v_mm < hi * 10.0
}

/// How a size ranks for a shopper: smaller is better, compared in field order.
#[derive(Clone, Copy, PartialEq, PartialOrd)]
struct Rank {
    /// 0 when every primary range contains the shopper, else 1.
    outside: u8,
    /// Euclidean distance from the shopper to the primary ranges, mm.
    distance_mm: f32,
    /// Secondary dimensions measured in which the size's range misses the shopper.
    secondary_misses: u32,
    /// Sum over the measured secondary dimensions of |value − range centre| / width.
    secondary_offset: f32,
}

impl Garment {
    /// The reference body of a one-size garment, or of its first size.
    #[must_use]
    pub fn reference(&self) -> ReferenceBody {
        match (self.shoulder_width_mm, self.height_mm, self.sizes.first()) {
            (Some(shoulder_width_mm), Some(height_mm), _) => ReferenceBody {
                shoulder_width_mm,
                height_mm,
                chest_depth_mm: self.chest_depth_mm.unwrap_or(f32::NAN),
            },
            (_, _, Some(size)) => size.reference(),
            _ => ReferenceBody {
                shoulder_width_mm: f32::NAN,
                height_mm: f32::NAN,
                chest_depth_mm: f32::NAN,
            },
        }
    }

    /// What a shop assistant calls the garment: its `name`, else its id.
    #[must_use]
    pub fn display_name(&self) -> &str {
        if self.name.is_empty() {
            &self.id
        } else {
            &self.name
        }
    }

    /// The size whose fit body needs the least scaling to become a body
    /// `shoulder_width_mm` wide and `height_mm` tall: the smallest distance
    /// `√((x_s − 1)² + (y_s − 1)²)` of its scale factors from 1, over every size of every
    /// cut. A dimension that is unknown (NaN) is left out of the distance; with both
    /// unknown no size is chosen (`index` `None`, the first size's reference). Body
    /// ranges are not looked at (see [`Self::recommend_by`]). Allocation-free.
    #[must_use]
    pub fn recommend(&self, shoulder_width_mm: f32, height_mm: f32) -> SizeChoice {
        let one_size = SizeChoice {
            index: None,
            reference: self.reference(),
            margin: f32::NAN,
            margin_mm: f32::NAN,
            dimension: None,
        };
        if self.sizes.is_empty() || !(usable(shoulder_width_mm) || usable(height_mm)) {
            return one_size;
        }
        let (mut best, mut best_d) = (0, f32::INFINITY);
        for (i, size) in self.sizes.iter().enumerate() {
            let d = scale_distance(shoulder_width_mm, height_mm, size.reference());
            if d < best_d {
                (best, best_d) = (i, d);
            }
        }
        SizeChoice {
            index: Some(best),
            reference: self.sizes[best].reference(),
            margin: self.scale_margin(best, shoulder_width_mm, height_mm),
            margin_mm: f32::NAN,
            dimension: None,
        }
    }

    /// How much nearer size `chosen`'s fit body is than the nearest other size's, as a
    /// distance of scale factors; NaN with one size or both dimensions unknown.
    fn scale_margin(&self, chosen: usize, shoulder_width_mm: f32, height_mm: f32) -> f32 {
        if !(usable(shoulder_width_mm) || usable(height_mm)) {
            return f32::NAN;
        }
        let d = |s: &GarmentSize| scale_distance(shoulder_width_mm, height_mm, s.reference());
        let own = d(&self.sizes[chosen]);
        let other = self
            .sizes
            .iter()
            .enumerate()
            .filter(|&(i, _)| i != chosen)
            .map(|(_, s)| d(s))
            .fold(f32::INFINITY, f32::min);
        if other.is_finite() {
            other - own
        } else {
            f32::NAN
        }
    }

    /// The size for a shopper whose dimensions `body` gives, in mm (NaN: not measured), by
    /// the garment's body ranges (module docs): the size containing the shopper in every
    /// primary dimension, else the nearest in them, the secondary dimensions choosing
    /// between equally good sizes; with [`SizeChoice::margin_mm`] and
    /// [`SizeChoice::dimension`]. A garment without primary dimensions, or a shopper with a
    /// primary dimension unknown, gets [`Self::recommend`] on `body`'s shoulder width and
    /// height instead (`dimension` `None`). Allocation-free; never panics, also on a
    /// garment that fails [`Self::check`] (a size missing a primary range is skipped).
    pub fn recommend_by(&self, body: impl Fn(BodyDimension) -> f32) -> SizeChoice {
        let shoulder_width_mm = body(BodyDimension::ShoulderWidth);
        let height_mm = body(BodyDimension::Height);
        let by_fit_body = || self.recommend(shoulder_width_mm, height_mm);
        if self.primary.is_empty() || self.primary.iter().any(|&d| !usable(body(d))) {
            return by_fit_body();
        }
        let mut best: Option<(usize, Rank)> = None;
        for (i, size) in self.sizes.iter().enumerate() {
            let Some(rank) = self.rank(size, &body) else {
                continue;
            };
            if best.is_none_or(|(_, b)| rank < b) {
                best = Some((i, rank));
            }
        }
        let Some((index, _)) = best else {
            return by_fit_body();
        };
        let (margin_mm, dimension) = self.margin_mm(index, &body);
        SizeChoice {
            index: Some(index),
            reference: self.sizes[index].reference(),
            margin: self.scale_margin(index, shoulder_width_mm, height_mm),
            margin_mm,
            dimension: Some(dimension),
        }
    }

    /// How `size` ranks for the shopper; `None` when it lacks a primary range.
    fn rank(&self, size: &GarmentSize, body: &impl Fn(BodyDimension) -> f32) -> Option<Rank> {
        let (mut inside, mut sum_sq) = (true, 0.0_f32);
        for &d in &self.primary {
            let range = size.range_cm(d)?;
            let v = body(d);
            inside &= contains(v, range);
            let out = outside_mm(v, range);
            sum_sq += out * out;
        }
        let (mut secondary_misses, mut secondary_offset) = (0, 0.0_f32);
        for &d in &self.secondary {
            let (v, Some([lo, hi])) = (body(d), size.range_cm(d)) else {
                continue;
            };
            if !usable(v) || hi <= lo {
                continue;
            }
            if !contains(v, [lo, hi]) {
                secondary_misses += 1;
            }
            secondary_offset += (v - (lo + hi) * 5.0).abs() / ((hi - lo) * 10.0);
        }
        Some(Rank {
            outside: u8::from(!inside),
            distance_mm: sum_sq.sqrt(),
            secondary_misses,
            secondary_offset,
        })
    }

    /// [`SizeChoice::margin_mm`] and [`SizeChoice::dimension`] of size `chosen`.
    fn margin_mm(
        &self,
        chosen: usize,
        body: &impl Fn(BodyDimension) -> f32,
    ) -> (f32, BodyDimension) {
        let size = &self.sizes[chosen];
        let mut tightest = (f32::NAN, self.primary[0]);
        for &d in &self.primary {
            let (Some([lo, hi]), v) = (size.range_cm(d), body(d)) else {
                continue;
            };
            let (lo_mm, hi_mm) = (lo * 10.0, hi * 10.0);
            let (mut below, mut above) = (false, false);
            for (i, other) in self.sizes.iter().enumerate() {
                if i == chosen || other.cut != size.cut {
                    continue;
                }
                if let Some([o_lo, o_hi]) = other.range_cm(d) {
                    below |= o_hi <= lo;
                    above |= o_lo >= hi;
                }
            }
            let mut m = f32::INFINITY;
            if below || v < lo_mm {
                m = m.min(v - lo_mm);
            }
            if above || v >= hi_mm {
                m = m.min(hi_mm - v);
            }
            if m.is_finite() && (tightest.0.is_nan() || m < tightest.0) {
                tightest = (m, d);
            }
        }
        tightest
    }

    /// What a shop assistant says: `t-shirt, men's L (chest 104 cm)`,
    /// `trousers, women's M (waist 76 cm, hip 100 cm)`: the garment's name, the chosen
    /// size and, when the size was chosen by body ranges, the shopper's primary dimensions
    /// in whole cm (a size chosen by fit body has none to quote: `tshirt, men's M`);
    /// `scarf, one size` for a one-size garment, `t-shirt, no size` when none was chosen.
    #[must_use]
    pub fn shop_words(&self, choice: &SizeChoice, body: impl Fn(BodyDimension) -> f32) -> String {
        let name = self.display_name();
        let Some(size) = choice.index.and_then(|i| self.sizes.get(i)) else {
            return if self.sizes.is_empty() {
                format!("{name}, one size")
            } else {
                format!("{name}, no size")
            };
        };
        let mut words = format!("{name}, {}", size.label());
        let mut first = true;
        let quoted = if choice.dimension.is_some() {
            self.primary.as_slice()
        } else {
            &[]
        };
        for &d in quoted {
            let v = body(d);
            if !usable(v) {
                continue;
            }
            words.push_str(if first { " (" } else { ", " });
            first = false;
            words.push_str(&format!("{} {:.0} cm", d.word(size.cut), v / 10.0));
        }
        if !first {
            words.push(')');
        }
        words
    }

    /// Checks the size system: every dimension named once, as primary or secondary, and
    /// able to carry a range; every size giving a range in each primary dimension and
    /// none in an undeclared one; every range `[from, to)` finite, positive and not
    /// inverted; no two sizes of one cut overlapping in every primary dimension (a shopper
    /// could not be told which to try). Sizes without ranges on a garment without primary
    /// dimensions (the original catalogue) pass.
    pub fn check(&self) -> Result<(), GarmentError> {
        let garment_error = |size: Option<&GarmentSize>, problem: String| GarmentError {
            garment: self.id.clone(),
            size: size.map(GarmentSize::label),
            problem,
        };
        let declared = self.primary.iter().chain(&self.secondary);
        for (k, &d) in declared.clone().enumerate() {
            if d.range_key().is_none() {
                return Err(garment_error(
                    None,
                    format!(
                        "{} is a fit-body dimension (shoulder-width-mm), not a size range",
                        d.name()
                    ),
                ));
            }
            if declared.clone().take(k).any(|&o| o == d) {
                return Err(garment_error(
                    None,
                    format!("{} is listed twice in primary/secondary", d.name()),
                ));
            }
        }
        if !self.primary.is_empty() && self.sizes.is_empty() {
            return Err(garment_error(
                None,
                format!(
                    "primary dimension {} has no ranges: the garment has no sizes",
                    self.primary[0].name()
                ),
            ));
        }
        for (j, size) in self.sizes.iter().enumerate() {
            for d in BodyDimension::ALL {
                let (Some(key), is_primary) = (d.range_key(), self.primary.contains(&d)) else {
                    continue;
                };
                let Some([lo, hi]) = size.range_cm(d) else {
                    if is_primary {
                        return Err(garment_error(
                            Some(size),
                            format!("has no {key}, a primary dimension's range"),
                        ));
                    }
                    continue;
                };
                if !(is_primary || self.secondary.contains(&d)) {
                    return Err(garment_error(
                        Some(size),
                        format!(
                            "gives {key} but {} is not a primary or secondary dimension \
                             of the garment",
                            d.name()
                        ),
                    ));
                }
                if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && lo < hi) {
                    return Err(garment_error(
                        Some(size),
                        format!(
                            "{key} [{lo}, {hi}] is not a range from a positive value to a larger one"
                        ),
                    ));
                }
            }
            if self.primary.is_empty() {
                continue;
            }
            for other in self.sizes[..j].iter().filter(|o| o.cut == size.cut) {
                let overlaps =
                    self.primary
                        .iter()
                        .all(|&d| match (size.range_cm(d), other.range_cm(d)) {
                            (Some([a, b]), Some([c, e])) => a < e && c < b,
                            _ => false,
                        });
                if overlaps {
                    return Err(garment_error(
                        Some(size),
                        format!(
                            "overlaps {} in every primary dimension ({})",
                            other.label(),
                            self.primary
                                .iter()
                                .filter_map(|d| d.range_key())
                                .collect::<Vec<_>>()
                                .join(", ")
                        ),
                    ));
                }
            }
        }
        Ok(())
    }
}

/// The avatar mesh's own dimensions: the avatar is scaled against them the way a garment is
/// scaled against its fit body (Alg. 3).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields, rename_all = "kebab-case")]
pub struct AvatarReference {
    /// A name for the avatar mesh (not sent in contract 3).
    pub id: String,
    pub description: String,
    /// Biacromial breadth of the avatar mesh, mm.
    pub shoulder_width_mm: f32,
    /// Stature of the avatar mesh, mm.
    pub height_mm: f32,
    /// Chest depth of the avatar mesh, mm (ANSUR II `chestdepth`). Optional: an
    /// `[avatar]` table without it leaves it unknown (not the default avatar's), so
    /// `z-scale = "depth"` falls back to `x` for the avatar.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub chest_depth_mm: Option<f32>,
}

impl AvatarReference {
    /// The avatar's primary dimensions.
    #[must_use]
    pub fn reference(&self) -> ReferenceBody {
        ReferenceBody {
            shoulder_width_mm: self.shoulder_width_mm,
            height_mm: self.height_mm,
            chest_depth_mm: self.chest_depth_mm.unwrap_or(f32::NAN),
        }
    }
}

impl Default for AvatarReference {
    /// An avatar modelled on the ANSUR II male median (stature 1755 mm, biacromial
    /// breadth 415 mm, chest depth 253 mm).
    fn default() -> Self {
        Self {
            id: "ansur2-male-p50".to_owned(),
            description: "neutral avatar on the ANSUR II male median body".to_owned(),
            shoulder_width_mm: 415.0,
            height_mm: 1755.0,
            chest_depth_mm: Some(253.0),
        }
    }
}

/// The garments a kiosk can show, keyed by id (ids are unique; see
/// [`ConsumerConfig::validate`](crate::ConsumerConfig::validate)).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct GarmentCatalogue {
    pub garments: Vec<Garment>,
}

impl GarmentCatalogue {
    /// The garment with id `id`, if any.
    #[must_use]
    pub fn get(&self, id: &str) -> Option<&Garment> {
        self.garments.iter().find(|g| g.id == id)
    }

    /// The ids, in catalogue order.
    pub fn ids(&self) -> impl Iterator<Item = &str> {
        self.garments.iter().map(|g| g.id.as_str())
    }
}

fn size(
    size: &str,
    cut: Cut,
    shoulder_width_mm: f32,
    height_mm: f32,
    chest_depth_mm: f32,
) -> GarmentSize {
    GarmentSize {
        size: size.to_owned(),
        cut,
        shoulder_width_mm,
        height_mm,
        chest_depth_mm: Some(chest_depth_mm),
        ..GarmentSize::default()
    }
}

/// Men's and women's S / M / L on the ANSUR II 10th / 50th / 90th percentiles (nearest
/// rank) of biacromial breadth, stature and chest depth, each taken on its own
/// (`data/anthropometry/ansur2-*.csv`; `examples/derive_fit_bodies.rs` checks them).
fn ansur_sizes(cuts: &[Cut]) -> Vec<GarmentSize> {
    let mut sizes = Vec::new();
    for &cut in cuts {
        let dims: [(&str, f32, f32, f32); 3] = match cut {
            Cut::Men => [
                ("S", 392.0, 1669.0, 220.0),
                ("M", 415.0, 1755.0, 253.0),
                ("L", 441.0, 1844.0, 288.0),
            ],
            Cut::Women => [
                ("S", 342.0, 1547.0, 213.0),
                ("M", 365.0, 1626.0, 245.0),
                ("L", 389.0, 1713.0, 284.0),
            ],
        };
        sizes.extend(dims.iter().map(|&(s, w, h, d)| size(s, cut, w, h, d)));
    }
    sizes
}

fn garment(id: &str, description: &str, sizes: Vec<GarmentSize>) -> Garment {
    Garment {
        id: id.to_owned(),
        description: description.to_owned(),
        sizes,
        ..Garment::default()
    }
}

/// A letter-size table: each letter code and the body range `[from, to)` it is for, cm.
pub type LetterRanges = [(&'static str, [f32; 2]); 7];

/// EN 13402-3's letter codes for men by chest girth, cm: 8 cm steps up to XL, then 11 and
/// 12 cm (XS 78–86 ... 3XL 129–141). XXS and 4XL and above are left out: ANSUR II has
/// (next to) nobody there to derive a fit body from.
///
/// The letter codes were not read in the standard's own text but in summaries of it (the
/// English Wikipedia article "EN 13402", section "Letter codes", and other size-table
/// pages agreeing with it); the test `the_built_in_ranges_are_en_13402_3_letter_codes`
/// pins the boundaries quoted there.
pub const EN13402_MEN_CHEST_CM: LetterRanges = [
    ("XS", [78.0, 86.0]),
    ("S", [86.0, 94.0]),
    ("M", [94.0, 102.0]),
    ("L", [102.0, 110.0]),
    ("XL", [110.0, 118.0]),
    ("XXL", [118.0, 129.0]),
    ("3XL", [129.0, 141.0]),
];

/// EN 13402-3's letter codes for women by bust girth, cm: 8 cm steps to L (98–107, the
/// 9 cm where the standard's bust steps change from 4 to 6 cm), then 12 cm. Same source
/// as [`EN13402_MEN_CHEST_CM`]; note that the women's letters are not the men's ranges.
pub const EN13402_WOMEN_BUST_CM: LetterRanges = [
    ("XS", [74.0, 82.0]),
    ("S", [82.0, 90.0]),
    ("M", [90.0, 98.0]),
    ("L", [98.0, 107.0]),
    ("XL", [107.0, 119.0]),
    ("XXL", [119.0, 131.0]),
    ("3XL", [131.0, 143.0]),
];

/// Men's trousers by waist girth, cm: [`EN13402_MEN_CHEST_CM`] less 12 cm, the drop from
/// chest to waist of a men's regular build. **Not** a letter table of the standard: the
/// summaries give letter codes for chest and bust only, and the 12 cm drop is the usual
/// regular-build proportion (chest 100, waist 88), not verified in EN 13402-3's text.
pub const MEN_WAIST_CM: LetterRanges = [
    ("XS", [66.0, 74.0]),
    ("S", [74.0, 82.0]),
    ("M", [82.0, 90.0]),
    ("L", [90.0, 98.0]),
    ("XL", [98.0, 106.0]),
    ("XXL", [106.0, 117.0]),
    ("3XL", [117.0, 129.0]),
];

/// Women's trousers by waist girth, cm: [`EN13402_WOMEN_BUST_CM`] less 16 cm, the
/// standard's women's proportion (EN 13402-1's example size bust 88, waist 72, hip 96;
/// EN 13402-3's women's waist steps with the bust, 4 cm then 6 cm). Derived, not a letter
/// table of the standard.
pub const WOMEN_WAIST_CM: LetterRanges = [
    ("XS", [58.0, 66.0]),
    ("S", [66.0, 74.0]),
    ("M", [74.0, 82.0]),
    ("L", [82.0, 91.0]),
    ("XL", [91.0, 103.0]),
    ("XXL", [103.0, 115.0]),
    ("3XL", [115.0, 127.0]),
];

/// Women's trousers by hip girth, cm: the bust letter ranges mapped through the
/// standard's women's proportions — hip 8 cm above bust while both step 4 cm (to bust
/// 102 / hip 110), then 5 cm of hip per 6 cm bust step (bust 107 / hip 115, 119 / 125,
/// 131 / 135). Derived, not a letter table of the standard.
pub const WOMEN_HIP_CM: LetterRanges = [
    ("XS", [82.0, 90.0]),
    ("S", [90.0, 98.0]),
    ("M", [98.0, 106.0]),
    ("L", [106.0, 115.0]),
    ("XL", [115.0, 125.0]),
    ("XXL", [125.0, 135.0]),
    ("3XL", [135.0, 145.0]),
];

/// One size's fit body as derived from ANSUR II by `examples/derive_fit_bodies.rs`:
/// `(label, median biacromial breadth mm, median stature mm, stature 10th–90th
/// percentile cm, median chest depth mm)` of the people whose primary dimensions lie in
/// the size's ranges.
type FitRow = (&'static str, f32, f32, [f32; 2], f32);

/// `tshirt-men`: ANSUR II men by `chestcircumference`.
const MEN_BY_CHEST: [FitRow; 7] = [
    ("XS", 384.0, 1688.0, [158.0, 181.0], 195.0),
    ("S", 402.0, 1735.0, [165.0, 182.0], 213.0),
    ("M", 408.0, 1741.0, [166.0, 183.0], 233.0),
    ("L", 415.0, 1751.0, [167.0, 184.0], 253.0),
    ("XL", 423.0, 1772.0, [169.0, 185.0], 276.0),
    ("XXL", 435.0, 1782.0, [169.0, 188.0], 297.0),
    ("3XL", 447.0, 1816.0, [174.0, 188.0], 318.0),
];
/// `tshirt-women`: ANSUR II women by `chestcircumference` (bust girth); nobody has a
/// 3XL bust.
const WOMEN_BY_BUST: [FitRow; 6] = [
    ("XS", 355.0, 1588.0, [153.0, 166.0], 198.0),
    ("S", 359.0, 1611.0, [153.0, 169.0], 222.0),
    ("M", 366.0, 1628.0, [156.0, 172.0], 244.0),
    ("L", 369.0, 1636.0, [156.0, 173.0], 269.0),
    ("XL", 375.0, 1657.0, [159.0, 173.0], 296.0),
    ("XXL", 380.0, 1681.0, [160.0, 177.0], 326.0),
];
/// `trousers-men`: ANSUR II men by `waistcircumference`.
const MEN_BY_WAIST: [FitRow; 7] = [
    ("XS", 403.0, 1718.0, [165.0, 181.0], 206.0),
    ("S", 406.0, 1735.0, [165.0, 183.0], 223.0),
    ("M", 411.0, 1750.0, [166.0, 184.0], 238.0),
    ("L", 415.0, 1753.0, [167.0, 184.0], 253.0),
    ("XL", 419.0, 1758.0, [168.0, 185.0], 269.0),
    ("XXL", 427.0, 1781.0, [169.0, 186.0], 285.0),
    ("3XL", 438.0, 1783.0, [171.0, 188.0], 301.0),
];
/// `trousers-women`: ANSUR II women by `waistcircumference` and `buttockcircumference`
/// together; fewer than 10 women fall in XXL, so it is left out (and 3XL).
const WOMEN_BY_WAIST_HIP: [FitRow; 5] = [
    ("XS", 355.0, 1556.0, [148.0, 163.0], 198.0),
    ("S", 358.0, 1608.0, [154.0, 168.0], 217.0),
    ("M", 366.0, 1634.0, [156.0, 172.0], 234.0),
    ("L", 374.0, 1650.0, [156.0, 174.0], 252.0),
    ("XL", 372.0, 1681.0, [160.0, 178.0], 275.0),
];

/// The range of letter size `label` in `table`.
fn letter_cm(table: &LetterRanges, label: &str) -> [f32; 2] {
    table
        .iter()
        .find(|(l, _)| *l == label)
        .map_or([f32::NAN; 2], |&(_, r)| r)
}

/// Sizes of `cut` from `rows`, each with its letter's range in every `(dimension, table)`.
fn en_sizes(
    rows: &[FitRow],
    cut: Cut,
    ranges: &[(BodyDimension, &LetterRanges)],
) -> Vec<GarmentSize> {
    rows.iter()
        .map(
            |&(label, shoulder_width_mm, height_mm, height_cm, chest_depth_mm)| {
                let mut s = size(label, cut, shoulder_width_mm, height_mm, chest_depth_mm);
                s.height_cm = Some(height_cm);
                for &(d, table) in ranges {
                    let r = Some(letter_cm(table, label));
                    match d {
                        BodyDimension::ChestGirth => s.chest_girth_cm = r,
                        BodyDimension::WaistGirth => s.waist_girth_cm = r,
                        BodyDimension::HipGirth => s.hip_girth_cm = r,
                        BodyDimension::Height | BodyDimension::ShoulderWidth => {}
                    }
                }
                s
            },
        )
        .collect()
}

fn ranged(
    id: &str,
    name: &str,
    description: &str,
    primary: &[BodyDimension],
    sizes: Vec<GarmentSize>,
) -> Garment {
    Garment {
        id: id.to_owned(),
        name: name.to_owned(),
        description: description.to_owned(),
        primary: primary.to_vec(),
        secondary: vec![BodyDimension::Height],
        sizes,
        ..Garment::default()
    }
}

impl Default for GarmentCatalogue {
    /// The original garments (S / M / L on ANSUR II fit bodies, the 10th / 50th / 90th
    /// percentiles of men and of women, chosen by fit body): a t-shirt and trousers in
    /// men's and women's cuts, a dress in women's; and EN 13402-3 letter sizes chosen by
    /// body ranges: t-shirts by chest/bust girth (men's, women's, both racks), men's
    /// trousers by waist girth, women's by waist and hip girth, all with height as the
    /// secondary dimension.
    fn default() -> Self {
        use BodyDimension::{ChestGirth, HipGirth, WaistGirth};
        let tshirt_men = en_sizes(
            &MEN_BY_CHEST,
            Cut::Men,
            &[(ChestGirth, &EN13402_MEN_CHEST_CM)],
        );
        let tshirt_women = en_sizes(
            &WOMEN_BY_BUST,
            Cut::Women,
            &[(ChestGirth, &EN13402_WOMEN_BUST_CM)],
        );
        Self {
            garments: vec![
                garment(
                    "tshirt",
                    "t-shirt, men's and women's S/M/L, fit bodies ANSUR II p10/p50/p90",
                    ansur_sizes(&[Cut::Men, Cut::Women]),
                ),
                garment(
                    "dress",
                    "knee-length dress, women's S/M/L, fit bodies ANSUR II female p10/p50/p90",
                    ansur_sizes(&[Cut::Women]),
                ),
                garment(
                    "trousers",
                    "trousers, men's and women's S/M/L, fit bodies ANSUR II p10/p50/p90",
                    ansur_sizes(&[Cut::Men, Cut::Women]),
                ),
                ranged(
                    "tshirt-men",
                    "t-shirt",
                    "t-shirt, men's EN 13402-3 XS-3XL by chest girth",
                    &[ChestGirth],
                    tshirt_men.clone(),
                ),
                ranged(
                    "tshirt-women",
                    "t-shirt",
                    "t-shirt, women's EN 13402-3 XS-XXL by bust girth",
                    &[ChestGirth],
                    tshirt_women.clone(),
                ),
                ranged(
                    "tshirt-men-women",
                    "t-shirt",
                    "t-shirt, men's and women's EN 13402-3 letter sizes by chest/bust girth; \
                     height picks the cut",
                    &[ChestGirth],
                    tshirt_men.into_iter().chain(tshirt_women).collect(),
                ),
                ranged(
                    "trousers-men",
                    "trousers",
                    "trousers, men's EN 13402-3 XS-3XL by waist girth",
                    &[WaistGirth],
                    en_sizes(&MEN_BY_WAIST, Cut::Men, &[(WaistGirth, &MEN_WAIST_CM)]),
                ),
                ranged(
                    "trousers-women",
                    "trousers",
                    "trousers, women's EN 13402-3 XS-XL by waist and hip girth",
                    &[WaistGirth, HipGirth],
                    en_sizes(
                        &WOMEN_BY_WAIST_HIP,
                        Cut::Women,
                        &[(WaistGirth, &WOMEN_WAIST_CM), (HipGirth, &WOMEN_HIP_CM)],
                    ),
                ),
            ],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_catalogue_has_unique_ids_and_plausible_fit_bodies() {
        let catalogue = GarmentCatalogue::default();
        let mut ids: Vec<&str> = catalogue.ids().collect();
        let n = ids.len();
        ids.sort_unstable();
        ids.dedup();
        assert_eq!(ids.len(), n);
        for g in &catalogue.garments {
            assert!(!g.sizes.is_empty(), "{}", g.id);
            for s in &g.sizes {
                assert!((300.0..500.0).contains(&s.shoulder_width_mm), "{}", g.id);
                assert!((1400.0..2000.0).contains(&s.height_mm), "{}", g.id);
                // ANSUR II chest depths lie within about 170-380 mm.
                let depth = s.chest_depth_mm.unwrap_or(f32::NAN);
                assert!((150.0..400.0).contains(&depth), "{} {}", g.id, s.label());
            }
        }
    }

    #[test]
    fn sizes_grow_from_s_to_l_in_each_cut() {
        let c = GarmentCatalogue::default();
        let Some(tshirt) = c.get("tshirt") else {
            panic!("no t-shirt");
        };
        for cut in [Cut::Men, Cut::Women] {
            let sizes: Vec<&GarmentSize> = tshirt.sizes.iter().filter(|s| s.cut == cut).collect();
            let labels: Vec<&str> = sizes.iter().map(|s| s.size.as_str()).collect();
            assert_eq!(labels, ["S", "M", "L"]);
            for w in sizes.windows(2) {
                assert!(w[0].shoulder_width_mm < w[1].shoulder_width_mm);
                assert!(w[0].height_mm < w[1].height_mm);
            }
        }
        assert!(c.get("no-such-garment").is_none());
    }

    fn label(g: &Garment, choice: SizeChoice) -> String {
        let s = &g.sizes[choice.index.unwrap()];
        if g.primary.is_empty() {
            format!("{} {}", s.cut.name(), s.size)
        } else {
            s.label()
        }
    }

    #[test]
    fn recommends_the_size_whose_fit_body_needs_the_least_scaling() {
        let c = GarmentCatalogue::default();
        let tshirt = c.get("tshirt").unwrap();
        // Exactly a fit body: that size, scaled by 1.
        let m = tshirt.recommend(415.0, 1755.0);
        assert_eq!(label(tshirt, m), "men M");
        assert_eq!(m.reference.height_mm, 1755.0);
        assert!(m.margin > 0.0);
        // The female median: women's M, not a men's size.
        assert_eq!(label(tshirt, tshirt.recommend(365.0, 1626.0)), "women M");
        // Tall and broad: men's L; small: women's S.
        assert_eq!(label(tshirt, tshirt.recommend(450.0, 1900.0)), "men L");
        assert_eq!(label(tshirt, tshirt.recommend(330.0, 1500.0)), "women S");
        // The dress has only women's sizes.
        let dress = c.get("dress").unwrap();
        assert_eq!(label(dress, dress.recommend(415.0, 1755.0)), "women L");
    }

    #[test]
    fn the_margin_shrinks_to_zero_halfway_between_two_sizes() {
        let g = garment(
            "line",
            "",
            vec![
                size("S", Cut::Men, 400.0, 1600.0, 250.0),
                size("M", Cut::Men, 400.0, 1800.0, 250.0),
            ],
        );
        let at_s = g.recommend(400.0, 1600.0);
        let near_s = g.recommend(400.0, 1650.0);
        assert_eq!((at_s.index, near_s.index), (Some(0), Some(0)));
        assert!(at_s.margin > near_s.margin && near_s.margin > 0.0);
        // 1600 · 1800 / 1700 ≈ 1694: about equally far in scale from both.
        let between = g.recommend(400.0, 2.0 / (1.0 / 1600.0 + 1.0 / 1800.0));
        assert!(between.margin.abs() < 1e-4, "{between:?}");
        assert_eq!(g.recommend(400.0, 1790.0).index, Some(1), "nearer M than S");
    }

    #[test]
    fn unknown_dimensions_are_left_out_and_a_one_size_garment_has_no_choice() {
        let c = GarmentCatalogue::default();
        let tshirt = c.get("tshirt").unwrap();
        // Width unknown: height alone decides.
        assert_eq!(label(tshirt, tshirt.recommend(f32::NAN, 1844.0)), "men L");
        let none = tshirt.recommend(f32::NAN, f32::NAN);
        assert_eq!(none.index, None);
        assert!(none.margin.is_nan());
        let one = Garment {
            id: "scarf".to_owned(),
            shoulder_width_mm: Some(400.0),
            height_mm: Some(1700.0),
            ..Garment::default()
        };
        let choice = one.recommend(420.0, 1750.0);
        assert_eq!(choice.index, None);
        assert_eq!(choice.reference.shoulder_width_mm, 400.0);
    }

    fn chest(
        chest_mm: f32,
        height_mm: f32,
        shoulder_width_mm: f32,
    ) -> impl Fn(BodyDimension) -> f32 {
        move |d| match d {
            BodyDimension::ChestGirth => chest_mm,
            BodyDimension::Height => height_mm,
            BodyDimension::ShoulderWidth => shoulder_width_mm,
            _ => f32::NAN,
        }
    }

    /// Equal choices (NaN margins equal NaN ones).
    fn assert_same(a: SizeChoice, b: SizeChoice) {
        let bits = |c: SizeChoice| (c.margin.to_bits(), c.margin_mm.to_bits());
        assert_eq!(
            (a.index, a.reference, a.dimension),
            (b.index, b.reference, b.dimension)
        );
        assert_eq!(bits(a), bits(b), "{a:?} {b:?}");
    }

    fn girths(waist_mm: f32, hip_mm: f32) -> impl Fn(BodyDimension) -> f32 {
        move |d| match d {
            BodyDimension::WaistGirth => waist_mm,
            BodyDimension::HipGirth => hip_mm,
            _ => f32::NAN,
        }
    }

    fn builtin(id: &str) -> Garment {
        GarmentCatalogue::default().get(id).unwrap().clone()
    }

    #[test]
    fn containment_picks_the_size_on_each_side_of_a_boundary() {
        let g = builtin("tshirt-men");
        // EN 13402-3: M is 94–102 cm, L 102–110 cm; the shared bound belongs to L.
        for (chest_mm, expected) in [
            (1019.0, "men's M"),
            (1019.9, "men's M"),
            (1020.0, "men's L"),
            (1020.1, "men's L"),
            (1099.9, "men's L"),
            (1100.0, "men's XL"),
        ] {
            let c = g.recommend_by(chest(chest_mm, f32::NAN, f32::NAN));
            assert_eq!(label(&g, c), expected, "chest {chest_mm} mm");
            assert_eq!(c.dimension, Some(BodyDimension::ChestGirth));
        }
    }

    #[test]
    fn the_margin_is_the_distance_to_the_nearer_bound_with_a_size_beyond_it() {
        let g = builtin("tshirt-men");
        let margin = |chest_mm: f32| {
            g.recommend_by(chest(chest_mm, f32::NAN, f32::NAN))
                .margin_mm
        };
        // L is 1020–1100 mm: 20 mm above its lower bound, 60 below its upper.
        assert!((margin(1040.0) - 20.0).abs() < 1e-3, "{}", margin(1040.0));
        assert!((margin(1090.0) - 10.0).abs() < 1e-3);
        assert_eq!(margin(1020.0), 0.0, "on the lower bound, which L includes");
        // XS (780–860) has no size below it: only its upper bound counts.
        assert!((margin(800.0) - 60.0).abs() < 1e-3, "{}", margin(800.0));
        // 3XL (1290–1410) has none above.
        assert!((margin(1400.0) - 110.0).abs() < 1e-3);
    }

    #[test]
    fn outside_every_range_the_nearest_size_wins_with_a_negative_margin() {
        let g = builtin("tshirt-men");
        let below = g.recommend_by(chest(700.0, f32::NAN, f32::NAN));
        assert_eq!(label(&g, below), "men's XS");
        assert!((below.margin_mm + 80.0).abs() < 1e-3, "{below:?}");
        let above = g.recommend_by(chest(1500.0, f32::NAN, f32::NAN));
        assert_eq!(label(&g, above), "men's 3XL");
        assert!((above.margin_mm + 90.0).abs() < 1e-3, "{above:?}");
        // Women's trousers by waist and hip: waist 76 cm is M (74–82), hip 107 cm is L
        // (106–115); no size holds both. M misses by 1 cm of hip, L by 6 cm of waist.
        let t = builtin("trousers-women");
        let c = t.recommend_by(girths(760.0, 1070.0));
        assert_eq!(label(&t, c), "women's M");
        assert_eq!(c.dimension, Some(BodyDimension::HipGirth));
        assert!((c.margin_mm + 10.0).abs() < 1e-3, "{c:?}");
        // Inside M: 1 cm above its waist's lower bound, 2 cm above its hip's.
        let c = t.recommend_by(girths(750.0, 1000.0));
        assert_eq!(label(&t, c), "women's M");
        assert_eq!(c.dimension, Some(BodyDimension::WaistGirth));
        assert!((c.margin_mm - 10.0).abs() < 1e-3, "{c:?}");
    }

    #[test]
    fn height_picks_the_cut_between_sizes_that_both_contain_the_chest() {
        let g = builtin("tshirt-men-women");
        let short = g.recommend_by(chest(1040.0, 1600.0, f32::NAN));
        assert_eq!(label(&g, short), "women's L");
        let tall = g.recommend_by(chest(1040.0, 1850.0, f32::NAN));
        assert_eq!(label(&g, tall), "men's L");
        // Women's L is 98–107 cm, men's L 102–110 cm: 3 and 2 cm from the nearer bound.
        assert!((short.margin_mm - 30.0).abs() < 1e-3, "{short:?}");
        assert!((tall.margin_mm - 20.0).abs() < 1e-3, "{tall:?}");
        // Height unknown: the catalogue's first (men's) L.
        let unknown = g.recommend_by(chest(1040.0, f32::NAN, f32::NAN));
        assert_eq!(label(&g, unknown), "men's L");
        // Women's sizes end at XXL (119–131): a 135 cm chest is only in men's 3XL.
        let big = g.recommend_by(chest(1350.0, 1600.0, f32::NAN));
        assert_eq!(label(&g, big), "men's 3XL");
    }

    #[test]
    fn an_unknown_primary_dimension_falls_back_to_the_fit_body_rule() {
        let g = builtin("tshirt-men");
        let by_fit = g.recommend(415.0, 1751.0);
        let c = g.recommend_by(chest(f32::NAN, 1751.0, 415.0));
        assert_same(c, by_fit);
        assert_eq!(label(&g, c), "men's L", "the fit body 415 / 1751 mm");
        assert_eq!(c.dimension, None);
        assert!(c.margin_mm.is_nan());
        // Nothing known at all: no size.
        let none = g.recommend_by(|_| f32::NAN);
        assert_eq!(none.index, None);
        // One of women's trousers' two primary dimensions unknown: fit body too.
        let t = builtin("trousers-women");
        assert_eq!(t.recommend_by(girths(760.0, f32::NAN)).dimension, None);
    }

    #[test]
    fn the_scale_margin_keeps_its_meaning_for_a_size_chosen_by_ranges() {
        let g = builtin("tshirt-men");
        // Chest says L, but the body is exactly men's XS's fit body: XS needs less
        // scaling than L, so L's margin in scale-factor units is negative.
        let c = g.recommend_by(chest(1040.0, 1688.0, 384.0));
        assert_eq!(label(&g, c), "men's L");
        assert!(c.margin < 0.0, "{c:?}");
        let l = &g.sizes[c.index.unwrap()];
        let xs = &g.sizes[0];
        let expected = -scale_distance(384.0, 1688.0, l.reference())
            + scale_distance(384.0, 1688.0, xs.reference());
        assert!((c.margin - expected).abs() < 1e-6);
        // On L's own fit body the scale margin is positive again.
        assert!(g.recommend_by(chest(1040.0, 1751.0, 415.0)).margin > 0.0);
    }

    #[test]
    fn shop_words_name_the_garment_size_and_primary_dimensions() {
        let g = builtin("tshirt-men");
        let body = chest(1041.0, 1800.0, 420.0);
        let c = g.recommend_by(&body);
        assert_eq!(g.shop_words(&c, &body), "t-shirt, men's L (chest 104 cm)");
        let w = builtin("tshirt-women");
        let c = w.recommend_by(&body);
        assert_eq!(w.shop_words(&c, &body), "t-shirt, women's L (bust 104 cm)");
        let t = builtin("trousers-women");
        let body = girths(760.0, 1000.0);
        let c = t.recommend_by(&body);
        assert_eq!(
            t.shop_words(&c, &body),
            "trousers, women's M (waist 76 cm, hip 100 cm)"
        );
        // Chosen by fit body: no dimension to quote; a garment without a name says its id.
        let old = builtin("tshirt");
        let c = old.recommend(415.0, 1755.0);
        assert_eq!(old.shop_words(&c, |_| f32::NAN), "tshirt, men's M");
        // A ranged garment whose size fell back to the fit body quotes no girth.
        let t = builtin("trousers-women");
        let body = girths(760.0, f32::NAN);
        let by_fit = t.recommend_by(|d| match d {
            BodyDimension::Height => 1634.0,
            BodyDimension::ShoulderWidth => 366.0,
            d => body(d),
        });
        assert_eq!(t.shop_words(&by_fit, &body), "trousers, women's M");
        assert_eq!(
            old.shop_words(&old.recommend(f32::NAN, f32::NAN), |_| 1.0),
            "tshirt, no size"
        );
        let scarf = Garment {
            id: "scarf".to_owned(),
            shoulder_width_mm: Some(400.0),
            height_mm: Some(1700.0),
            ..Garment::default()
        };
        let c = scarf.recommend_by(|_| 500.0);
        assert_eq!(scarf.shop_words(&c, |_| 500.0), "scarf, one size");
    }

    #[test]
    fn the_built_in_ranges_are_en_13402_3_letter_codes() {
        // EN 13402-3 letter codes: men by chest girth, women by bust girth, cm.
        let men = |l: &str| letter_cm(&EN13402_MEN_CHEST_CM, l);
        assert_eq!(men("XS"), [78.0, 86.0]);
        assert_eq!(men("S"), [86.0, 94.0]);
        assert_eq!(men("M"), [94.0, 102.0]);
        assert_eq!(men("L"), [102.0, 110.0]);
        assert_eq!(men("XL"), [110.0, 118.0]);
        assert_eq!(men("XXL"), [118.0, 129.0]);
        assert_eq!(men("3XL"), [129.0, 141.0]);
        let women = |l: &str| letter_cm(&EN13402_WOMEN_BUST_CM, l);
        assert_eq!(women("XS"), [74.0, 82.0]);
        assert_eq!(women("M"), [90.0, 98.0]);
        assert_eq!(women("L"), [98.0, 107.0]);
        assert_eq!(women("XL"), [107.0, 119.0]);
        assert_eq!(women("XXL"), [119.0, 131.0]);
        // EN 13402-1's example women's size 88–72–96: bust 88 lies in S, and so do
        // waist 72 and hip 96 in the derived trouser tables.
        assert!(contains(880.0, women("S")));
        assert!(contains(720.0, letter_cm(&WOMEN_WAIST_CM, "S")));
        assert!(contains(960.0, letter_cm(&WOMEN_HIP_CM, "S")));
        for table in [
            &EN13402_MEN_CHEST_CM,
            &EN13402_WOMEN_BUST_CM,
            &MEN_WAIST_CM,
            &WOMEN_WAIST_CM,
            &WOMEN_HIP_CM,
        ] {
            for w in table.windows(2) {
                assert_eq!(w[0].1[1], w[1].1[0], "{} and {} touch", w[0].0, w[1].0);
            }
        }
        let c = GarmentCatalogue::default();
        let range = |id: &str, cut: Cut, size: &str, d: BodyDimension| {
            let g = c.get(id).unwrap();
            let s = g.sizes.iter().find(|s| s.cut == cut && s.size == size);
            s.unwrap().range_cm(d).unwrap()
        };
        use BodyDimension::{ChestGirth, HipGirth, WaistGirth};
        let tshirt = "tshirt-men-women";
        assert_eq!(range("tshirt-men", Cut::Men, "M", ChestGirth), men("M"));
        assert_eq!(
            range("tshirt-women", Cut::Women, "XS", ChestGirth),
            women("XS")
        );
        assert_eq!(range(tshirt, Cut::Women, "L", ChestGirth), [98.0, 107.0]);
        assert_eq!(range(tshirt, Cut::Men, "L", ChestGirth), [102.0, 110.0]);
        assert_eq!(
            range("trousers-men", Cut::Men, "M", WaistGirth),
            [82.0, 90.0]
        );
        assert_eq!(
            range("trousers-women", Cut::Women, "M", WaistGirth),
            [74.0, 82.0]
        );
        assert_eq!(
            range("trousers-women", Cut::Women, "M", HipGirth),
            [98.0, 106.0]
        );
        for g in &c.garments {
            g.check().unwrap_or_else(|e| panic!("{e}"));
            if g.primary != [ChestGirth] {
                continue;
            }
            // ANSUR II: people with a larger chest have broader shoulders.
            for cut in [Cut::Men, Cut::Women] {
                let widths: Vec<f32> = g
                    .sizes
                    .iter()
                    .filter(|s| s.cut == cut)
                    .map(|s| s.shoulder_width_mm)
                    .collect();
                assert!(
                    widths.windows(2).all(|w| w[0] < w[1]),
                    "{}: {widths:?}",
                    g.id
                );
            }
        }
    }

    fn config_error(catalogue: &str) -> String {
        let text = format!("garment = \"g\"\n{catalogue}");
        match crate::ConsumerConfig::from_toml_str(&text) {
            Ok(c) => panic!("accepted {text}: {c:?}"),
            Err(e) => e.to_string(),
        }
    }

    const SIZE_S: &str = "[[garments.sizes]]\nsize = \"S\"\ncut = \"men\"\n\
                          shoulder-width-mm = 400.0\nheight-mm = 1700.0\n";
    const SIZE_M: &str = "[[garments.sizes]]\nsize = \"M\"\ncut = \"men\"\n\
                          shoulder-width-mm = 410.0\nheight-mm = 1750.0\n";

    #[test]
    fn an_old_catalogue_without_ranges_loads_and_recommends_as_before() {
        let text = format!("garment = \"g\"\n[[garments]]\nid = \"g\"\n{SIZE_S}{SIZE_M}");
        let config = crate::ConsumerConfig::from_toml_str(&text).unwrap();
        let g = config.garments.get("g").unwrap();
        assert!(g.primary.is_empty() && g.name.is_empty());
        let old = g.recommend(410.0, 1745.0);
        assert_eq!(old.index, Some(1));
        let new = g.recommend_by(chest(1000.0, 1745.0, 410.0));
        assert_same(new, old);
    }

    #[test]
    fn bad_size_systems_are_errors_naming_the_garment_and_size() {
        let garment = "[[garments]]\nid = \"g\"\nprimary = [\"chest-girth\"]\n";
        let e = config_error(&format!(
            "{garment}{SIZE_S}chest-girth-cm = [86, 95]\n{SIZE_M}chest-girth-cm = [94, 102]\n"
        ));
        assert!(
            e.contains("garment \"g\", size men's M: overlaps men's S"),
            "{e}"
        );
        let e = config_error(&format!(
            "{garment}{SIZE_S}chest-girth-cm = [94, 86]\n{SIZE_M}chest-girth-cm = [94, 102]\n"
        ));
        assert!(
            e.contains("garment \"g\", size men's S: chest-girth-cm [94, 86]"),
            "{e}"
        );
        let e = config_error(&format!(
            "{garment}{SIZE_S}chest-girth-cm = [86, 94]\nhip-girth-cm = [90, 98]\n"
        ));
        assert!(
            e.contains("size men's S: gives hip-girth-cm but hip-girth is not a primary"),
            "{e}"
        );
        let e = config_error(&format!(
            "{garment}{SIZE_S}chest-girth-cm = [86, 94]\n{SIZE_M}"
        ));
        assert!(
            e.contains("size men's M: has no chest-girth-cm, a primary dimension's range"),
            "{e}"
        );
        let e = config_error(
            "[[garments]]\nid = \"g\"\nprimary = [\"chest-girth\"]\n\
             shoulder-width-mm = 400.0\nheight-mm = 1700.0\n",
        );
        assert!(
            e.contains("garment \"g\": primary dimension chest-girth has no ranges"),
            "{e}"
        );
        let e = config_error(&format!(
            "[[garments]]\nid = \"g\"\nprimary = [\"chest-girth\"]\nsecondary = [\"chest-girth\"]\n\
             {SIZE_S}chest-girth-cm = [86, 94]\n"
        ));
        assert!(e.contains("chest-girth is listed twice"), "{e}");
        let e = config_error(&format!(
            "[[garments]]\nid = \"g\"\nprimary = [\"shoulder-width\"]\n{SIZE_S}"
        ));
        assert!(e.contains("shoulder-width is a fit-body dimension"), "{e}");
        // Different cuts may share a range: that is how a both-cuts garment is built.
        let women = SIZE_M.replace("\"men\"", "\"women\"");
        let text = format!(
            "garment = \"g\"\n{garment}{SIZE_S}chest-girth-cm = [86, 94]\n{women}chest-girth-cm = [86, 94]\n"
        );
        crate::ConsumerConfig::from_toml_str(&text).unwrap();
    }

    fn any_length() -> impl proptest::strategy::Strategy<Value = f32> {
        use proptest::prelude::*;
        prop_oneof![
            4 => 300.0_f32..2200.0,
            1 => Just(f32::NAN),
            1 => Just(f32::INFINITY),
            1 => -100.0_f32..0.1,
        ]
    }

    proptest::proptest! {
        #[test]
        fn every_built_in_garment_chooses_consistently_for_any_body(
            values in proptest::array::uniform5(any_length()),
        ) {
            let body = |d: BodyDimension| values[d.code() as usize - 1];
            for g in &GarmentCatalogue::default().garments {
                let c = g.recommend_by(body);
                let Some(i) = c.index else { continue };
                proptest::prop_assert!(i < g.sizes.len());
                proptest::prop_assert_eq!(c.reference, g.sizes[i].reference());
                let Some(d) = c.dimension else {
                    // Chosen by fit body: a primary dimension was unknown, or none exists.
                    proptest::prop_assert!(
                        g.primary.is_empty() || g.primary.iter().any(|&d| !usable(body(d)))
                    );
                    continue;
                };
                proptest::prop_assert!(g.primary.contains(&d));
                // The margin is non-negative exactly when the chosen size contains the
                // shopper (NaN only for a size without a neighbour, none built in).
                let inside = g
                    .primary
                    .iter()
                    .all(|&p| contains(body(p), g.sizes[i].range_cm(p).unwrap()));
                proptest::prop_assert_eq!(c.margin_mm >= 0.0, inside, "{:?}", c);
                // A size containing the shopper wins over one that does not.
                let any_inside = g.sizes.iter().any(|s| {
                    g.primary.iter().all(|&p| s.range_cm(p).is_some_and(|r| contains(body(p), r)))
                });
                proptest::prop_assert_eq!(inside, any_inside);
            }
        }
    }
}
