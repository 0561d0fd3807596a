//! Body proportions as data: Table 1's ratios (section 3.2.2, eq. 6) by which a measure
//! is scaled to estimate the body height or the shoulder width.
//!
//! Two tables ship under `config/proportions/`, embedded at build time:
//! - `paper-canon.toml`: the paper's 7-head canon (Table 1, after Willis);
//! - `ansur2-fitted.toml`: ratios fitted to one half of ANSUR II (even rows), so the
//!   other half stays free for an honest evaluation. [`fit_table`] is the pure fit; the
//!   `fit_proportions` example regenerates the file.
//!
//! The canon is biased (in ANSUR II stature / head height ≈ 7.5 and stature / hand length
//! ≈ 9, not 7): that is a finding to measure, which is why the ratios are not code.

use serde::{Deserialize, Serialize};

use fitroom_shared_types::Measure;

/// A proportion table is unusable: it does not parse, or a ratio or residual is not
/// finite and positive. Its own type (not the processor's `ConfigError`) so that this
/// module, a leaf, depends on nothing above it; `ConfigError` wraps it.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("proportion table `{origin}`: {message}")]
pub struct ProportionsError {
    /// The table's name or path.
    pub origin: String,
    pub message: String,
}

/// Name of the paper's 7-head canon.
pub const PAPER_CANON: &str = "paper-canon";
/// Name of the table fitted to ANSUR II.
pub const ANSUR2_FITTED: &str = "ansur2-fitted";

const PAPER_CANON_TOML: &str = include_str!("../../config/proportions/paper-canon.toml");
const ANSUR2_FITTED_TOML: &str = include_str!("../../config/proportions/ansur2-fitted.toml");

/// Body height = ratio × measure (eq. 6); a missing ratio leaves that measure out.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
pub struct HeightRatios {
    pub head_height: Option<f32>,
    pub hip_height: Option<f32>,
    pub elbow_fingertip: Option<f32>,
    pub wrist_fingertip: Option<f32>,
}

/// Shoulder width = ratio × measure (eq. 6).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
pub struct WidthRatios {
    pub head_width: Option<f32>,
}

/// A proportion table (Table 1 as data).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
pub struct ProportionTable {
    pub name: String,
    #[serde(default)]
    pub description: String,
    pub height: HeightRatios,
    pub width: WidthRatios,
    /// RMS error of each height estimate over ANSUR II (mm): the population's spread,
    /// which weighs the estimates when they are combined by inverse variance.
    #[serde(default)]
    pub height_residual_mm: HeightRatios,
    #[serde(default)]
    pub width_residual_mm: WidthRatios,
}

impl ProportionTable {
    /// A built-in table by name, or `None` when `name` is not one.
    #[must_use]
    pub fn builtin(name: &str) -> Option<Result<Self, ProportionsError>> {
        let text = match name {
            PAPER_CANON => PAPER_CANON_TOML,
            ANSUR2_FITTED => ANSUR2_FITTED_TOML,
            _ => return None,
        };
        Some(Self::from_toml_str(text, name))
    }

    /// The paper's 7-head canon.
    pub fn paper_canon() -> Result<Self, ProportionsError> {
        Self::from_toml_str(PAPER_CANON_TOML, PAPER_CANON)
    }

    /// The table fitted to ANSUR II.
    pub fn ansur2_fitted() -> Result<Self, ProportionsError> {
        Self::from_toml_str(ANSUR2_FITTED_TOML, ANSUR2_FITTED)
    }

    /// Parses a table; `origin` (a name or path) goes into any error.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, ProportionsError> {
        let table: Self = toml::from_str(text).map_err(|e| ProportionsError {
            origin: origin.to_owned(),
            message: e.to_string(),
        })?;
        table.validate(origin)?;
        Ok(table)
    }

    /// Every ratio must be finite and positive.
    pub fn validate(&self, origin: &str) -> Result<(), ProportionsError> {
        for (measure, _, residual) in self.height_estimates().chain(self.width_estimates()) {
            if let Some(e) = residual
                && !(e.is_finite() && e > 0.0)
            {
                return Err(ProportionsError {
                    origin: origin.to_owned(),
                    message: format!(
                        "residual of {measure} is {e} mm, must be finite and positive"
                    ),
                });
            }
        }
        for (measure, ratio) in self.height_ratios().chain(self.width_ratios()) {
            if !(ratio.is_finite() && ratio > 0.0) {
                return Err(ProportionsError {
                    origin: origin.to_owned(),
                    message: format!("ratio of {measure} is {ratio}, must be finite and positive"),
                });
            }
        }
        Ok(())
    }

    /// The measures that estimate body height, with their ratios.
    pub fn height_ratios(&self) -> impl Iterator<Item = (Measure, f32)> + '_ {
        self.height_estimates().map(|(m, r, _)| (m, r))
    }

    /// The measures that estimate shoulder width, with their ratios.
    pub fn width_ratios(&self) -> impl Iterator<Item = (Measure, f32)> + '_ {
        self.width_estimates().map(|(m, r, _)| (m, r))
    }

    /// The height estimates: measure, ratio, RMS residual in mm if known.
    pub fn height_estimates(&self) -> impl Iterator<Item = (Measure, f32, Option<f32>)> + '_ {
        let (h, e) = (&self.height, &self.height_residual_mm);
        [
            (Measure::HeadHeight, h.head_height, e.head_height),
            (Measure::HipHeight, h.hip_height, e.hip_height),
            (
                Measure::ElbowFingertip,
                h.elbow_fingertip,
                e.elbow_fingertip,
            ),
            (
                Measure::WristFingertip,
                h.wrist_fingertip,
                e.wrist_fingertip,
            ),
        ]
        .into_iter()
        .filter_map(|(m, r, e)| Some((m, r?, e)))
    }

    /// The shoulder-width estimates: measure, ratio, RMS residual in mm if known.
    pub fn width_estimates(&self) -> impl Iterator<Item = (Measure, f32, Option<f32>)> + '_ {
        [(
            Measure::HeadWidth,
            self.width.head_width,
            self.width_residual_mm.head_width,
        )]
        .into_iter()
        .filter_map(|(m, r, e)| Some((m, r?, e)))
    }

    /// The table as a TOML file, with a comment header.
    #[must_use]
    pub fn to_toml(&self, header_comment: &str) -> String {
        let mut out = String::new();
        for line in header_comment.lines() {
            out.push_str("# ");
            out.push_str(line);
            out.push('\n');
        }
        out.push_str(&toml::to_string(self).unwrap_or_default());
        out
    }
}

/// One person's dimensions in mm, as the fit needs them (all truths, not measurements).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BodyDimensions {
    pub stature_mm: f64,
    pub head_height_mm: f64,
    pub hip_height_mm: f64,
    pub elbow_fingertip_mm: f64,
    pub wrist_fingertip_mm: f64,
    pub shoulder_width_mm: f64,
    pub head_width_mm: f64,
    /// Floor to the acromion's top (`acromialheight`).
    pub acromial_height_mm: f64,
    /// Floor to the armpit (`axillaheight`).
    pub axilla_height_mm: f64,
}

/// The ratio `R` minimising `Σ (primary − R · measure)²`: the least-squares estimator of
/// the primary dimension from one measure through the origin. `None` without data.
#[must_use]
pub fn fit_ratio(pairs: impl Iterator<Item = (f64, f64)>) -> Option<f64> {
    let (mut pm, mut mm) = (0.0, 0.0);
    for (primary, measure) in pairs {
        if primary.is_finite() && measure.is_finite() && measure > 0.0 {
            pm += primary * measure;
            mm += measure * measure;
        }
    }
    (mm > 0.0).then(|| pm / mm)
}

type Dim = fn(&BodyDimensions) -> f64;

const HEIGHT_MEASURES: [Dim; 4] = [
    |p| p.head_height_mm,
    |p| p.hip_height_mm,
    |p| p.elbow_fingertip_mm,
    |p| p.wrist_fingertip_mm,
];

/// RMS of `primary − ratio × measure` over `people`, mm.
#[must_use]
pub fn residual_rms_mm(
    people: &[BodyDimensions],
    ratio: f64,
    measure: Dim,
    primary: Dim,
) -> Option<f64> {
    let (mut sum, mut n) = (0.0, 0.0);
    for p in people {
        let e = primary(p) - ratio * measure(p);
        if e.is_finite() {
            sum += e * e;
            n += 1.0;
        }
    }
    (n > 0.0).then(|| (sum / n).sqrt())
}

/// Fits every ratio of a table to `people`, with its RMS residual.
#[must_use]
pub fn fit_table(people: &[BodyDimensions], name: &str, description: &str) -> ProportionTable {
    let stature: Dim = |p| p.stature_mm;
    let shoulder: Dim = |p| p.shoulder_width_mm;
    let ratio =
        |measure: Dim, primary: Dim| fit_ratio(people.iter().map(|p| (primary(p), measure(p))));
    let h = HEIGHT_MEASURES.map(|m| ratio(m, stature));
    let w = ratio(|p| p.head_width_mm, shoulder);
    let mut table = ProportionTable {
        name: name.to_owned(),
        description: description.to_owned(),
        height: HeightRatios {
            head_height: h[0].map(|r| r as f32),
            hip_height: h[1].map(|r| r as f32),
            elbow_fingertip: h[2].map(|r| r as f32),
            wrist_fingertip: h[3].map(|r| r as f32),
        },
        width: WidthRatios {
            head_width: w.map(|r| r as f32),
        },
        height_residual_mm: HeightRatios::default(),
        width_residual_mm: WidthRatios::default(),
    };
    table.set_residuals(people);
    table
}

/// The anatomical constants of the two height terms that stand in for the direct measure
/// when the image's top cuts the crown off (`body_dimensions`), fitted to the same people
/// as the table (true dimensions, not measurements).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CrownCutFit {
    /// Mean half head height (vertex to chin / 2): how far the vertex lies above the head's
    /// centre, where trackers put the head joint.
    pub head_joint_to_vertex_mm: f64,
    /// Its RMS spread about the mean, mm.
    pub head_joint_to_vertex_residual_mm: f64,
    /// Mean of half the acromion-to-armpit height: how far the glenohumeral centre (the
    /// shoulder joint) lies below the acromion's top, taken half way down to the armpit.
    pub shoulder_joint_below_acromion_mm: f64,
    /// Stature / acromial height, least squares through the origin.
    pub stature_per_acromial_height: f64,
    /// RMS of stature − ratio × acromial height, mm.
    pub stature_from_acromial_residual_mm: f64,
}

/// Fits [`CrownCutFit`] to `people`; `None` without data.
#[must_use]
pub fn fit_crown_cut(people: &[BodyDimensions]) -> Option<CrownCutFit> {
    let mean = |f: Dim| {
        let (sum, n) = people
            .iter()
            .map(f)
            .filter(|v| v.is_finite())
            .fold((0.0, 0.0), |(s, n), v| (s + v, n + 1.0));
        (n > 0.0).then(|| sum / n)
    };
    let head_joint_to_vertex_mm = mean(|p| 0.5 * p.head_height_mm)?;
    let acromial: Dim = |p| p.acromial_height_mm;
    let stature: Dim = |p| p.stature_mm;
    let ratio = fit_ratio(people.iter().map(|p| (p.stature_mm, p.acromial_height_mm)))?;
    Some(CrownCutFit {
        head_joint_to_vertex_mm,
        head_joint_to_vertex_residual_mm: mean(|p| p.head_height_mm.powi(2)).map(|sq| {
            (sq - (2.0 * head_joint_to_vertex_mm).powi(2))
                .max(0.0)
                .sqrt()
                / 2.0
        })?,
        shoulder_joint_below_acromion_mm: mean(|p| {
            0.5 * (p.acromial_height_mm - p.axilla_height_mm)
        })?,
        stature_per_acromial_height: ratio,
        stature_from_acromial_residual_mm: residual_rms_mm(people, ratio, acromial, stature)?,
    })
}

impl ProportionTable {
    /// Sets the residuals of this table's ratios over `people` (for the paper's canon:
    /// how far its fixed ratios miss real bodies).
    pub fn set_residuals(&mut self, people: &[BodyDimensions]) {
        let stature: Dim = |p| p.stature_mm;
        let shoulder: Dim = |p| p.shoulder_width_mm;
        let res = |ratio: Option<f32>, measure: Dim, primary: Dim| {
            ratio
                .and_then(|r| residual_rms_mm(people, f64::from(r), measure, primary))
                .map(|e| e as f32)
        };
        let h = &self.height;
        self.height_residual_mm = HeightRatios {
            head_height: res(h.head_height, HEIGHT_MEASURES[0], stature),
            hip_height: res(h.hip_height, HEIGHT_MEASURES[1], stature),
            elbow_fingertip: res(h.elbow_fingertip, HEIGHT_MEASURES[2], stature),
            wrist_fingertip: res(h.wrist_fingertip, HEIGHT_MEASURES[3], stature),
        };
        self.width_residual_mm = WidthRatios {
            head_width: res(self.width.head_width, |p| p.head_width_mm, shoulder),
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_canon_is_the_seven_head_canon_of_table_1() {
        let t = ProportionTable::paper_canon().unwrap();
        assert_eq!(t.height.head_height, Some(7.0));
        assert_eq!(t.height.hip_height, Some(7.0 / 4.0));
        assert_eq!(t.height.elbow_fingertip, Some(7.0 / 2.0));
        assert_eq!(t.height.wrist_fingertip, Some(7.0));
        assert_eq!(t.width.head_width, Some(3.0));
    }

    #[test]
    fn fitted_table_parses_and_differs_from_the_canon() {
        let t = ProportionTable::ansur2_fitted().unwrap();
        let head = t.height.head_height.unwrap();
        assert!((7.0..8.5).contains(&head), "{head}");
        let hand = t.height.wrist_fingertip.unwrap();
        assert!((8.5..10.0).contains(&hand), "{hand}");
        assert_eq!(t.name, ANSUR2_FITTED);
    }

    #[test]
    fn builtin_names_resolve_and_others_do_not() {
        assert!(ProportionTable::builtin("paper-canon").unwrap().is_ok());
        assert!(ProportionTable::builtin("ansur2-fitted").unwrap().is_ok());
        assert!(ProportionTable::builtin("canon").is_none());
    }

    #[test]
    fn fit_ratio_recovers_an_exact_proportion() {
        let pairs = [(700.0, 100.0), (1400.0, 200.0), (1050.0, 150.0)];
        assert!((fit_ratio(pairs.into_iter()).unwrap() - 7.0).abs() < 1e-12);
        assert_eq!(fit_ratio(std::iter::empty()), None);
        assert_eq!(fit_ratio([(1.0, 0.0)].into_iter()), None);
    }

    #[test]
    fn rejects_non_positive_ratio_naming_the_table() {
        let text = "name = \"x\"\n[height]\nhead-height = -1.0\n[width]\n";
        let err = ProportionTable::from_toml_str(text, "my.toml").unwrap_err();
        let msg = err.to_string();
        assert!(
            msg.contains("my.toml") && msg.contains("head_height_mm"),
            "{msg}"
        );
    }

    #[test]
    fn table_round_trips_through_its_toml_form() {
        let t = ProportionTable::paper_canon().unwrap();
        let text = t.to_toml("a comment\nsecond line");
        assert!(text.starts_with("# a comment\n# second line\n"));
        assert_eq!(ProportionTable::from_toml_str(&text, "x").unwrap(), t);
    }
}
