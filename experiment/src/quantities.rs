//! What the experiment compares with ground truth, and where each truth comes from.
//!
//! - every body measure the processor reports (Table 1, eq. 6–7), against contract 2's
//!   truth keys (the synthetic sensor's [`Truth`]: stature and biacromial breadth from the
//!   body geometry, the rest from the subject's ANSUR II row);
//! - the proportion-scaled estimates of eq. 6 one by one (ratio × measured part), so the
//!   bias each ratio of a table brings is visible, not only their mean;
//! - each collision sphere's radius, against the distance from the true joint centre to
//!   the nearest surface point of the body (contract 2's `sphere_radius_mm`);
//! - each collision sphere as published (its own centre, the tracker's joint averaged over
//!   the window, and its radius), against the true bare body in the window's middle frame:
//!   the truth is the centre's clearance (signed distance to the body's surface, negative
//!   outside), so the error radius − clearance is how far the sphere reaches outside the
//!   body (it crosses the surface when that is positive). This is what a cloth simulator
//!   meets; the radius error above also counts the tracker's joint offset, which moves
//!   the centre and so the radius that fits there;
//! - the avatar's and the garment's scale factors (Alg. 3), against the same factors
//!   computed from the true stature and shoulder width (the garment's against the size
//!   the true dimensions call for, so a wrong size shows as scale error);
//! - the recommended garment size as contract 3 publishes it (the configured garment,
//!   chosen by fit body), against the size recommended from the true stature and
//!   shoulder width (estimate and truth are the size's index in the catalogue: the error
//!   is 0 exactly when the two agree);
//! - for every garment of the built-in catalogue that has sizes ([`sized_garments`]), the
//!   size [`Garment::recommend_by`] picks from the window's estimated dimensions (height,
//!   chest, waist and hip girth, shoulder width) against the size it picks from the true
//!   ones (issue 25: "the share of people for whom the recommended size equals the size
//!   their true dimensions call for, per garment"). A person counts for a garment only
//!   when its cut is made for them ([`SizedGarment::fits`]): a garment whose sizes are all
//!   men's is asked of men only, all women's of women only, one with both cuts of
//!   everyone (a kiosk does not know the shopper's sex, so it offers both racks).
//!
//! A measure with no truth key (`torso_height_mm`) gets estimates only; no truth is
//! invented for it.

use std::sync::LazyLock;

use fitroom_consumer::{BodyDimension, Cut, Garment, GarmentCatalogue, ReferenceBody};
use fitroom_processor::ProportionTable;
use fitroom_producer::truth::Truth;
use fitroom_shared_types::{JOINT_COUNT, Joint, MEASURE_COUNT, Measure, SimulationParametersV2};
use fitroom_world::anthropometry::Sex;

/// Which mesh a scale factor scales.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Mesh {
    Avatar,
    Garment,
}

/// One compared quantity.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Quantity {
    /// A body measure as the consumer averaged it (contract 3's `body`).
    Body(Measure),
    /// Body height estimated from one part alone: the table's ratio × the averaged part.
    HeightFrom(Measure),
    /// Shoulder width estimated from one part alone: ratio × the averaged part.
    ShoulderWidthFrom(Measure),
    /// The averaged collision-sphere radius of a joint.
    SphereRadius(Joint),
    /// The same sphere against the clearance of its own centre in the true bare body
    /// (truth from the body, not from contract 2: [`Quantity::truth`] gives `None`).
    SphereClearance(Joint),
    /// A scale factor; axis 0, 1, 2 = x, y, z. The truth of z is the true chest depth
    /// over the reference's (the z the body's true depth calls for) whenever both are
    /// known, whichever rule the consumer used, so that `z = x` and `z` from the measured
    /// depth are judged against the same true z; else the true width over the
    /// reference's, as x.
    Scale(Mesh, usize),
    /// The recommended size of the garment, as its index in the garment's sizes.
    GarmentSize,
    /// The size [`Garment::recommend_by`] picks for one garment of the built-in catalogue,
    /// as its index in the garment's sizes; only for people its cut is made for.
    SizeOf(SizedGarment),
}

/// One garment of the built-in catalogue that has sizes: an index into
/// [`sized_garments`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct SizedGarment(pub u8);

/// Whom a garment's cuts are made for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum CutFit {
    /// Every size is a men's size.
    Men,
    /// Every size is a women's size.
    Women,
    /// Men's and women's sizes: everyone.
    Both,
}

impl CutFit {
    /// `men`, `women`, `everyone`.
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            CutFit::Men => "men",
            CutFit::Women => "women",
            CutFit::Both => "everyone",
        }
    }
}

/// The garments of `GarmentCatalogue::default()` that have sizes, in catalogue order.
#[must_use]
pub fn sized_garments() -> &'static [Garment] {
    static SIZED: LazyLock<Vec<Garment>> = LazyLock::new(|| {
        GarmentCatalogue::default()
            .garments
            .into_iter()
            .filter(|g| !g.sizes.is_empty())
            .collect()
    });
    &SIZED
}

impl SizedGarment {
    /// Every sized garment of the built-in catalogue.
    pub fn all() -> impl Iterator<Item = SizedGarment> {
        (0..sized_garments().len().min(usize::from(u8::MAX)))
            .filter_map(|i| u8::try_from(i).ok().map(SizedGarment))
    }

    /// The garment; `None` for an index the catalogue does not have.
    #[must_use]
    pub fn garment(self) -> Option<&'static Garment> {
        sized_garments().get(usize::from(self.0))
    }

    /// The garment's id (`?` for an index the catalogue does not have).
    #[must_use]
    pub fn id(self) -> &'static str {
        self.garment().map_or("?", |g| g.id.as_str())
    }

    /// Whom its cuts are made for: from the cuts of its sizes.
    #[must_use]
    pub fn cut_fit(self) -> CutFit {
        let sizes = self.garment().map_or(&[][..], |g| g.sizes.as_slice());
        let men = sizes.iter().any(|s| s.cut == Cut::Men);
        let women = sizes.iter().any(|s| s.cut == Cut::Women);
        match (men, women) {
            (true, false) => CutFit::Men,
            (false, true) => CutFit::Women,
            _ => CutFit::Both,
        }
    }

    /// Whether a person of `sex` counts for this garment: its cut is made for them.
    #[must_use]
    pub fn fits(self, sex: Sex) -> bool {
        match self.cut_fit() {
            CutFit::Men => sex == Sex::Male,
            CutFit::Women => sex == Sex::Female,
            CutFit::Both => true,
        }
    }

    /// The index of the size the garment's rule picks for a body whose dimensions `body`
    /// gives in mm (NaN: unknown).
    fn pick(self, body: impl Fn(BodyDimension) -> f32) -> Option<usize> {
        self.garment()?.recommend_by(body).index
    }
}

/// The body measure a garment's size dimension is estimated as.
const fn measure_of(d: BodyDimension) -> Measure {
    match d {
        BodyDimension::Height => Measure::Height,
        BodyDimension::ChestGirth => Measure::ChestGirth,
        BodyDimension::WaistGirth => Measure::WaistGirth,
        BodyDimension::HipGirth => Measure::HipGirth,
        BodyDimension::ShoulderWidth => Measure::ShoulderWidth,
    }
}

/// The true value of a garment's size dimension, mm; `None` when the truth lacks it.
fn true_dimension(truth: &Truth, d: BodyDimension) -> Option<f32> {
    match d {
        BodyDimension::Height => Some(truth.stature_mm),
        BodyDimension::ChestGirth => truth.chest_girth_mm,
        BodyDimension::WaistGirth => truth.waist_girth_mm,
        BodyDimension::HipGirth => truth.hip_girth_mm,
        BodyDimension::ShoulderWidth => Some(truth.shoulder_width_mm),
    }
    .filter(|v| v.is_finite())
}

/// The trunk measures of issue 25: three girths and the chest depth.
pub const TRUNK_MEASURES: [Measure; 4] = [
    Measure::ChestGirth,
    Measure::WaistGirth,
    Measure::HipGirth,
    Measure::ChestDepth,
];

/// What a quantity's numbers are.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Kind {
    /// A body dimension, mm.
    BodyMm,
    /// A proportion-scaled estimate of a primary dimension, mm.
    ProportionMm,
    /// A collision-sphere radius, mm.
    SphereMm,
    /// A collision sphere's radius against its centre's clearance in the body, mm.
    ClearanceMm,
    /// A dimensionless scale factor.
    Scale,
    /// A garment size, as an index into the garment's sizes.
    Size,
}

impl Kind {
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Kind::BodyMm => "body",
            Kind::ProportionMm => "proportion",
            Kind::SphereMm => "sphere",
            Kind::ClearanceMm => "clearance",
            Kind::Scale => "scale",
            Kind::Size => "size",
        }
    }

    /// The unit of the quantity's estimate, truth and error.
    #[must_use]
    pub const fn unit(self) -> &'static str {
        match self {
            Kind::Scale => "ratio",
            Kind::Size => "index",
            _ => "mm",
        }
    }
}

/// The parts eq. 6 scales to a body height.
pub const HEIGHT_PARTS: [Measure; 4] = [
    Measure::HeadHeight,
    Measure::HipHeight,
    Measure::ElbowFingertip,
    Measure::WristFingertip,
];
/// The parts eq. 6 scales to a shoulder width.
pub const WIDTH_PARTS: [Measure; 1] = [Measure::HeadWidth];

impl Quantity {
    /// Every quantity, in report order.
    #[must_use]
    pub fn all() -> Vec<Quantity> {
        let mut out: Vec<Quantity> = Measure::ALL.iter().map(|&m| Quantity::Body(m)).collect();
        out.extend(HEIGHT_PARTS.iter().map(|&m| Quantity::HeightFrom(m)));
        out.extend(WIDTH_PARTS.iter().map(|&m| Quantity::ShoulderWidthFrom(m)));
        out.extend(Joint::ALL.iter().map(|&j| Quantity::SphereRadius(j)));
        out.extend(Joint::ALL.iter().map(|&j| Quantity::SphereClearance(j)));
        for mesh in [Mesh::Avatar, Mesh::Garment] {
            out.extend((0..3).map(|axis| Quantity::Scale(mesh, axis)));
        }
        out.push(Quantity::GarmentSize);
        out.extend(SizedGarment::all().map(Quantity::SizeOf));
        debug_assert_eq!(
            out.len(),
            MEASURE_COUNT
                + HEIGHT_PARTS.len()
                + WIDTH_PARTS.len()
                + 2 * JOINT_COUNT
                + 7
                + sized_garments().len()
        );
        out
    }

    /// Whether a person of `sex` is compared in this quantity: every quantity but a
    /// garment's size, which only counts for the people its cut is made for.
    #[must_use]
    pub fn applies_to(self, sex: Sex) -> bool {
        match self {
            Quantity::SizeOf(g) => g.fits(sex),
            _ => true,
        }
    }

    /// The quantities compared for a person of `sex`, in report order.
    #[must_use]
    pub fn all_for(sex: Sex) -> Vec<Quantity> {
        Self::all()
            .into_iter()
            .filter(|q| q.applies_to(sex))
            .collect()
    }

    /// The quantity's name in the CSV and the summary (contract-3 style keys).
    #[must_use]
    pub fn name(self) -> String {
        match self {
            Quantity::Body(m) => m.key().to_owned(),
            Quantity::HeightFrom(m) => format!("height_from_{}", m.key()),
            Quantity::ShoulderWidthFrom(m) => format!("shoulder_width_from_{}", m.key()),
            Quantity::SphereRadius(j) => format!("sphere_radius_{}_mm", j.name()),
            Quantity::SphereClearance(j) => format!("sphere_clearance_{}_mm", j.name()),
            Quantity::Scale(mesh, axis) => format!(
                "{}_scale_{}",
                match mesh {
                    Mesh::Avatar => "avatar",
                    Mesh::Garment => "garment",
                },
                ["x", "y", "z"][axis.min(2)]
            ),
            Quantity::GarmentSize => "garment_size".to_owned(),
            Quantity::SizeOf(g) => format!("size_{}", g.id()),
        }
    }

    #[must_use]
    pub const fn kind(self) -> Kind {
        match self {
            Quantity::Body(_) => Kind::BodyMm,
            Quantity::HeightFrom(_) | Quantity::ShoulderWidthFrom(_) => Kind::ProportionMm,
            Quantity::SphereRadius(_) => Kind::SphereMm,
            Quantity::SphereClearance(_) => Kind::ClearanceMm,
            Quantity::Scale(..) => Kind::Scale,
            Quantity::GarmentSize | Quantity::SizeOf(_) => Kind::Size,
        }
    }

    /// The ground truth, or `None` when the truth does not define this quantity.
    #[must_use]
    pub fn truth(self, truth: &Truth, references: &References) -> Option<f64> {
        let mm = |v: f32| Some(f64::from(v));
        match self {
            Quantity::Body(m) => match m {
                Measure::Height | Measure::HeightDirect => mm(truth.stature_mm),
                Measure::ShoulderWidth | Measure::ShoulderWidthDirect => {
                    mm(truth.shoulder_width_mm)
                }
                Measure::HeadHeight => mm(truth.head_height_mm),
                Measure::HeadWidth => mm(truth.head_breadth_mm),
                Measure::HipHeight => mm(truth.hip_height_mm),
                Measure::ElbowFingertip => mm(truth.forearm_hand_length_mm),
                Measure::WristFingertip => mm(truth.hand_length_mm),
                Measure::HipWidth => mm(truth.hip_breadth_mm),
                // Neck to mid-hip: contract 2 has no truth key for it.
                Measure::TorsoHeight => None,
                Measure::ChestGirth => truth.chest_girth_mm.and_then(mm),
                Measure::WaistGirth => truth.waist_girth_mm.and_then(mm),
                Measure::HipGirth => truth.hip_girth_mm.and_then(mm),
                Measure::ChestDepth => truth.chest_depth_mm.and_then(mm),
            },
            Quantity::HeightFrom(_) => mm(truth.stature_mm),
            Quantity::ShoulderWidthFrom(_) => mm(truth.shoulder_width_mm),
            Quantity::SphereRadius(j) => mm(truth.sphere_radius_mm.get(j)),
            // The centre's clearance depends on the window: the runner computes it.
            Quantity::SphereClearance(_) => None,
            Quantity::Scale(mesh, axis) => {
                let reference = match mesh {
                    Mesh::Avatar => references.avatar,
                    Mesh::Garment => references.true_size(truth).reference,
                };
                let usable = |v: f32| v.is_finite() && v > 0.0;
                let true_depth = truth.chest_depth_mm.filter(|&d| usable(d));
                let (measured, reference) = match (axis, true_depth) {
                    (1, _) => (truth.stature_mm, reference.height_mm),
                    (2, Some(depth_mm)) if usable(reference.chest_depth_mm) => {
                        (depth_mm, reference.chest_depth_mm)
                    }
                    _ => (truth.shoulder_width_mm, reference.shoulder_width_mm),
                };
                finite(f64::from(measured) / f64::from(reference))
            }
            Quantity::GarmentSize => references.true_size(truth).index.map(|i| i as f64),
            Quantity::SizeOf(g) => {
                // Every dimension the garment's rule reads must be known: a size chosen by
                // the fallback (fit body) for want of a true girth is not the size the
                // true dimensions call for.
                let garment = g.garment()?;
                let needed = garment
                    .primary
                    .iter()
                    .chain(&garment.secondary)
                    .chain(&[BodyDimension::Height, BodyDimension::ShoulderWidth]);
                for &d in needed {
                    true_dimension(truth, d)?;
                }
                g.pick(|d| true_dimension(truth, d).unwrap_or(f32::NAN))
                    .map(|i| i as f64)
            }
        }
    }

    /// The estimate in one window's parameters, or `None` when the window has none.
    /// `table` is the proportion table the processor used (for the per-part estimates).
    #[must_use]
    pub fn estimate(
        self,
        p: &SimulationParametersV2,
        table: &ProportionTable,
        references: &References,
    ) -> Option<f64> {
        match self {
            Quantity::Body(m) => p.body(m).and_then(|v| finite(f64::from(v))),
            Quantity::HeightFrom(part) => {
                let ratio = table.height_ratios().find(|(m, _)| *m == part)?.1;
                finite(f64::from(ratio) * f64::from(p.body(part)?))
            }
            Quantity::ShoulderWidthFrom(part) => {
                let ratio = table.width_ratios().find(|(m, _)| *m == part)?.1;
                finite(f64::from(ratio) * f64::from(p.body(part)?))
            }
            Quantity::SphereRadius(j) | Quantity::SphereClearance(j) => {
                finite(f64::from(p.spheres[j.index()].radius_mm))
            }
            Quantity::Scale(mesh, axis) => {
                let s = match mesh {
                    Mesh::Avatar => p.avatar_scale,
                    Mesh::Garment => p.garment_scale,
                };
                finite(f64::from(*s.get(axis)?))
            }
            Quantity::GarmentSize => {
                let size = p.garment_size();
                references
                    .garment
                    .sizes
                    .iter()
                    .position(|s| s.size == size && s.cut.code() == p.garment_cut)
                    .map(|i| i as f64)
            }
            // What the kiosk would recommend from the window: an unmeasured girth leaves
            // the garment's rule to its fallback (by fit body), as the consumer's would.
            Quantity::SizeOf(g) => g
                .pick(|d| p.body(measure_of(d)).unwrap_or(f32::NAN))
                .map(|i| i as f64),
        }
    }
}

/// The reference bodies the scale factors divide by: the avatar's, and the garment's
/// sizes.
#[derive(Clone, Debug, PartialEq)]
pub struct References {
    pub avatar: ReferenceBody,
    pub garment: Garment,
}

impl References {
    /// The size the true dimensions call for, by the garment's own rule (its primary
    /// dimensions' ranges, or its sizes' fit bodies), as the consumer chooses it from the
    /// measured ones. (It used to be chosen by fit body whatever the garment's rule, so
    /// for a garment sized by girth the garment's true scale was taken against another
    /// size's fit body than the estimate's.)
    #[must_use]
    pub fn true_size(&self, truth: &Truth) -> fitroom_consumer::SizeChoice {
        self.garment
            .recommend_by(|d| true_dimension(truth, d).unwrap_or(f32::NAN))
    }
}

fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

#[cfg(test)]
mod tests {
    use super::*;
    use bytemuck::Zeroable;
    use fitroom_shared_types::{LAYOUT1_MEASURE_COUNT, SimulationParameters};
    use fitroom_world::anthropometry::{Sex, embedded_subject};
    use fitroom_world::body::{Body, Pose};
    use fitroom_world::truth::truth_of;

    fn truth() -> Truth {
        let s = embedded_subject(Sex::Male, 1).unwrap();
        truth_of(&s, &Body::build(&s, Pose::APose, 0.0))
    }

    fn refs() -> References {
        References {
            avatar: ReferenceBody {
                shoulder_width_mm: 400.0,
                height_mm: 1800.0,
                chest_depth_mm: 250.0,
            },
            garment: Garment {
                id: "one-size".to_owned(),
                description: String::new(),
                shoulder_width_mm: Some(500.0),
                height_mm: Some(1500.0),
                chest_depth_mm: Some(200.0),
                sizes: Vec::new(),
                ..Garment::default()
            },
        }
    }

    #[test]
    fn names_are_unique() {
        let all = Quantity::all();
        for (i, a) in all.iter().enumerate() {
            assert!(
                all[i + 1..].iter().all(|b| b.name() != a.name()),
                "{}",
                a.name()
            );
        }
    }

    #[test]
    fn every_measure_but_torso_height_has_a_truth_and_torso_height_has_none() {
        let t = truth();
        for m in Measure::ALL {
            let v = Quantity::Body(m).truth(&t, &refs());
            assert_eq!(v.is_none(), m == Measure::TorsoHeight, "{m}");
        }
        assert_eq!(
            Quantity::Body(Measure::Height).truth(&t, &refs()),
            Some(f64::from(t.stature_mm))
        );
        assert_eq!(
            Quantity::Body(Measure::WristFingertip).truth(&t, &refs()),
            Some(f64::from(t.hand_length_mm))
        );
    }

    #[test]
    fn scale_truth_is_true_dimension_over_reference_and_z_the_true_depth_when_known() {
        let t = truth();
        let depth_mm = f64::from(t.chest_depth_mm.expect("the body has a chest section"));
        let x = Quantity::Scale(Mesh::Garment, 0)
            .truth(&t, &refs())
            .unwrap();
        let y = Quantity::Scale(Mesh::Garment, 1)
            .truth(&t, &refs())
            .unwrap();
        let z = Quantity::Scale(Mesh::Garment, 2)
            .truth(&t, &refs())
            .unwrap();
        assert!((x - f64::from(t.shoulder_width_mm) / 500.0).abs() < 1e-9);
        assert!((y - f64::from(t.stature_mm) / 1500.0).abs() < 1e-9);
        assert!((z - depth_mm / 200.0).abs() < 1e-9);
        let ay = Quantity::Scale(Mesh::Avatar, 1).truth(&t, &refs()).unwrap();
        assert!((ay - f64::from(t.stature_mm) / 1800.0).abs() < 1e-9);
        let az = Quantity::Scale(Mesh::Avatar, 2).truth(&t, &refs()).unwrap();
        assert!((az - depth_mm / 250.0).abs() < 1e-9);
        // A reference without a chest depth, or a truth without one: z's truth follows x.
        let mut r = refs();
        r.garment.chest_depth_mm = None;
        let z = Quantity::Scale(Mesh::Garment, 2).truth(&t, &r).unwrap();
        assert_eq!(z, x);
        let mut shallow = t;
        shallow.chest_depth_mm = None;
        let z = Quantity::Scale(Mesh::Garment, 2)
            .truth(&shallow, &refs())
            .unwrap();
        assert_eq!(z, x);
    }

    #[test]
    fn per_part_estimate_is_the_tables_ratio_times_the_averaged_part() {
        let mut p = SimulationParametersV2::from_layout1(SimulationParameters::zeroed());
        p.body_mm = [f32::NAN; LAYOUT1_MEASURE_COUNT];
        p.set_body(Measure::HeadHeight, 250.0, 0.0);
        let canon = ProportionTable::paper_canon().unwrap();
        let q = Quantity::HeightFrom(Measure::HeadHeight);
        let r = refs();
        assert_eq!(q.estimate(&p, &canon, &r), Some(1750.0));
        assert_eq!(
            Quantity::HeightFrom(Measure::HipHeight).estimate(&p, &canon, &r),
            None
        );
        assert_eq!(
            Quantity::Body(Measure::Height).estimate(&p, &canon, &r),
            None
        );
    }

    #[test]
    fn the_true_size_of_a_garment_sized_by_girth_is_chosen_by_the_true_girth() {
        // A man with a true chest of 100 cm: EN 13402-3's men's M (94–102 cm), whatever
        // size his shoulders and height would pick by fit body.
        let mut t = truth();
        let r = References {
            garment: fitroom_consumer::GarmentCatalogue::default()
                .get("tshirt-men")
                .cloned()
                .unwrap(),
            ..refs()
        };
        for (chest_mm, label) in [(1000.0, "M"), (900.0, "S"), (1060.0, "L")] {
            t.chest_girth_mm = Some(chest_mm);
            let i = r.true_size(&t).index.unwrap();
            assert_eq!(r.garment.sizes[i].size, label, "chest {chest_mm}");
        }
    }

    #[test]
    fn size_estimate_and_truth_are_the_catalogue_index_and_agree_only_on_the_same_size() {
        let t = truth();
        let r = References {
            garment: fitroom_consumer::GarmentCatalogue::default()
                .get("tshirt")
                .cloned()
                .unwrap(),
            ..refs()
        };
        let true_index = Quantity::GarmentSize.truth(&t, &r).unwrap();
        let size = &r.garment.sizes[true_index as usize];
        let mut p = SimulationParametersV2::from_layout1(SimulationParameters::zeroed());
        p.set_garment_size(&size.size);
        p.garment_cut = size.cut.code();
        let canon = ProportionTable::paper_canon().unwrap();
        assert_eq!(
            Quantity::GarmentSize.estimate(&p, &canon, &r),
            Some(true_index)
        );
        // Another cut of the same label is another size.
        p.garment_cut = 3 - p.garment_cut;
        let other = Quantity::GarmentSize.estimate(&p, &canon, &r).unwrap();
        assert_ne!(other, true_index);
        // No size chosen: no estimate.
        p.garment_cut = 0;
        assert_eq!(Quantity::GarmentSize.estimate(&p, &canon, &r), None);
        // The garment's true scale is against the true size's fit body.
        let y = Quantity::Scale(Mesh::Garment, 1).truth(&t, &r).unwrap();
        assert!((y - f64::from(t.stature_mm) / f64::from(size.height_mm)).abs() < 1e-9);
    }

    #[test]
    fn sized_garments_are_every_built_in_garment_with_sizes_and_cuts_decide_who_counts() {
        let catalogue = fitroom_consumer::GarmentCatalogue::default();
        let ids: Vec<&str> = SizedGarment::all().map(SizedGarment::id).collect();
        let expected: Vec<&str> = catalogue
            .garments
            .iter()
            .filter(|g| !g.sizes.is_empty())
            .map(|g| g.id.as_str())
            .collect();
        assert_eq!(ids, expected);
        let fit = |id: &str| {
            SizedGarment::all()
                .find(|g| g.id() == id)
                .map(SizedGarment::cut_fit)
        };
        assert_eq!(fit("tshirt-men"), Some(CutFit::Men));
        assert_eq!(fit("trousers-men"), Some(CutFit::Men));
        assert_eq!(fit("tshirt-women"), Some(CutFit::Women));
        assert_eq!(fit("trousers-women"), Some(CutFit::Women));
        assert_eq!(fit("dress"), Some(CutFit::Women));
        assert_eq!(fit("tshirt"), Some(CutFit::Both));
        assert_eq!(fit("tshirt-men-women"), Some(CutFit::Both));
        let men = Quantity::all_for(Sex::Male);
        let women = Quantity::all_for(Sex::Female);
        for g in SizedGarment::all() {
            let q = Quantity::SizeOf(g);
            assert_eq!(men.contains(&q), g.cut_fit() != CutFit::Women, "{}", g.id());
            assert_eq!(women.contains(&q), g.cut_fit() != CutFit::Men, "{}", g.id());
        }
    }

    /// A window whose estimates are `t`'s true dimensions (girths included).
    fn window_of(t: &Truth) -> SimulationParametersV2 {
        let mut p = SimulationParametersV2::from_layout1(SimulationParameters::zeroed());
        p.set_body(Measure::Height, t.stature_mm, 0.0);
        p.set_body(Measure::ShoulderWidth, t.shoulder_width_mm, 0.0);
        p.set_body(Measure::ChestGirth, t.chest_girth_mm.unwrap(), 0.0);
        p.set_body(Measure::WaistGirth, t.waist_girth_mm.unwrap(), 0.0);
        p.set_body(Measure::HipGirth, t.hip_girth_mm.unwrap(), 0.0);
        p
    }

    #[test]
    fn a_garments_size_from_the_true_dimensions_agrees_and_a_wrong_girth_moves_it() {
        let t = truth();
        let r = refs();
        let canon = ProportionTable::paper_canon().unwrap();
        let shirt = Quantity::SizeOf(
            SizedGarment::all()
                .find(|g| g.id() == "tshirt-men")
                .unwrap(),
        );
        let true_index = shirt.truth(&t, &r).unwrap();
        let mut p = window_of(&t);
        assert_eq!(shirt.estimate(&p, &canon, &r), Some(true_index));
        // A chest girth in another size's range is that size (and so disagrees).
        let garment = sized_garments()
            .iter()
            .find(|g| g.id == "tshirt-men")
            .unwrap();
        for (k, size) in garment.sizes.iter().enumerate() {
            let [lo, hi] = size.chest_girth_cm.unwrap();
            p.set_body(Measure::ChestGirth, (lo + hi) * 5.0, 0.0);
            assert_eq!(
                shirt.estimate(&p, &canon, &r),
                Some(k as f64),
                "{}",
                size.size
            );
        }
        // No chest girth in the window: the kiosk's fallback (by fit body) still answers.
        p.set_body(Measure::ChestGirth, f32::NAN, f32::NAN);
        assert!(shirt.estimate(&p, &canon, &r).is_some());
        // No true chest girth: no true size (not the fallback's).
        let no_chest = Truth {
            chest_girth_mm: None,
            ..t
        };
        assert_eq!(shirt.truth(&no_chest, &r), None);
        // A fit-body garment needs no girth: its true size is `recommend`'s.
        let tshirt = Quantity::SizeOf(SizedGarment::all().find(|g| g.id() == "tshirt").unwrap());
        let by_fit_body = fitroom_consumer::GarmentCatalogue::default()
            .get("tshirt")
            .unwrap()
            .recommend(t.shoulder_width_mm, t.stature_mm)
            .index
            .map(|i| i as f64);
        assert_eq!(tshirt.truth(&no_chest, &r), by_fit_body);
        assert!(by_fit_body.is_some());
    }
}
