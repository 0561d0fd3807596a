//! ANSUR II anthropometry: the real people the synthetic sensor renders (docs/contracts.md,
//! "Ground truth"). A synthetic subject is one row of `ansur2-{male,female}.csv`
//! (6,068 US Army personnel, measurements in mm). The tables are vendored under
//! `data/anthropometry/` and embedded in the binary, so a kiosk or CI machine needs no
//! data files; [`load_csv`] reads another copy from a path.
//!
//! Columns are found by NAME (the female file's first header is `SubjectId`, the
//! male's `subjectid`), so a reordered or extended table still parses.

use std::path::Path;

use serde::{Deserialize, Serialize};

/// The male table (4,082 rows), embedded.
pub const MALE_CSV: &[u8] = include_bytes!("../../data/anthropometry/ansur2-male.csv");
/// The female table (1,986 rows), embedded.
pub const FEMALE_CSV: &[u8] = include_bytes!("../../data/anthropometry/ansur2-female.csv");

/// Which ANSUR II table a subject comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Sex {
    Female,
    Male,
}

impl Sex {
    /// `female` / `male`.
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Sex::Female => "female",
            Sex::Male => "male",
        }
    }

    /// File name of this sex's table.
    #[must_use]
    pub const fn file_name(self) -> &'static str {
        match self {
            Sex::Female => "ansur2-female.csv",
            Sex::Male => "ansur2-male.csv",
        }
    }
}

impl std::fmt::Display for Sex {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// An ANSUR II table could not be read.
#[derive(Debug, thiserror::Error)]
pub enum AnthropometryError {
    #[error("{file}: cannot read: {cause}")]
    Io { file: String, cause: std::io::Error },
    #[error("{file}: malformed CSV: {cause}")]
    Csv { file: String, cause: csv::Error },
    #[error("{file}: no column `{column}` in the header")]
    MissingColumn { file: String, column: &'static str },
    #[error("{file}:{line}: column `{column}` holds `{value}`, not a positive number")]
    BadValue {
        file: String,
        line: u64,
        column: &'static str,
        value: String,
    },
    #[error("{sex} table has {rows} rows, there is no row {row}")]
    NoSuchRow { sex: Sex, row: usize, rows: usize },
}

macro_rules! ansur_subject {
    ($( $(#[$doc:meta])* $field:ident = $column:literal, )*) => {
        /// One ANSUR II subject: the columns the synthetic body is built from, in mm.
        #[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
        pub struct AnsurSubject {
            pub sex: Sex,
            /// The table's `subjectid` / `SubjectId`.
            pub subject_id: u32,
            /// 0-based index of the row within its sex's table.
            pub row: usize,
            /// Body mass in kg (the table's `weightkg` is in tenths of a kg).
            pub weight_kg: f32,
            $( $(#[$doc])* pub $field: f32, )*
        }

        const MEASUREMENT_COLUMNS: &[&str] = &[$($column),*];

        fn subject_from_record(
            sex: Sex,
            row: usize,
            file: &str,
            line: u64,
            record: &csv::ByteRecord,
            columns: &Columns,
        ) -> Result<AnsurSubject, AnthropometryError> {
            let mut values = columns.measurements.iter().zip(MEASUREMENT_COLUMNS).map(|(&i, &name)| {
                positive(file, line, name, field(record, i))
            });
            let mut next = || values.next().unwrap_or(Ok(f32::NAN));
            $( let $field = next()?; )*
            let id = field(record, columns.subject_id);
            let subject_id = id.trim().parse::<u32>().map_err(|_| AnthropometryError::BadValue {
                file: file.to_owned(),
                line,
                column: "subjectid",
                value: id.to_owned(),
            })?;
            let weight_tenths_kg = positive(file, line, "weightkg", field(record, columns.weight))?;
            Ok(AnsurSubject { sex, subject_id, row, weight_kg: weight_tenths_kg / 10.0, $($field),* })
        }
    };
}

ansur_subject! {
    /// Floor to vertex (top of the head).
    stature_mm = "stature",
    /// Floor to the acromion (top of the shoulder).
    acromial_height_mm = "acromialheight",
    /// Floor to the 7th cervical vertebra (back of the base of the neck).
    cervicale_height_mm = "cervicaleheight",
    /// Floor to the suprasternal notch (front of the base of the neck).
    suprasternale_height_mm = "suprasternaleheight",
    /// Floor to the armpit.
    axilla_height_mm = "axillaheight",
    /// Floor to the chest at nipple level.
    chest_height_mm = "chestheight",
    /// Floor to the lowest point of the tenth rib (the lower ribs).
    tenth_rib_height_mm = "tenthribheight",
    /// Floor to the navel.
    waist_height_omphalion_mm = "waistheightomphalion",
    /// Floor to the top of the iliac crest.
    iliocristale_height_mm = "iliocristaleheight",
    /// Floor to the greater trochanter (hip height).
    trochanterion_height_mm = "trochanterionheight",
    /// Floor to the buttocks' greatest posterior protrusion.
    buttock_height_mm = "buttockheight",
    /// Floor to the crotch.
    crotch_height_mm = "crotchheight",
    /// Floor to the middle of the kneecap.
    knee_height_midpatella_mm = "kneeheightmidpatella",
    /// Floor to the lateral femoral epicondyle (the knee's axis).
    lateral_femoral_epicondyle_height_mm = "lateralfemoralepicondyleheight",
    /// Floor to the lateral malleolus (the ankle).
    lateral_malleolus_height_mm = "lateralmalleolusheight",
    /// Acromion to acromion (shoulder width).
    biacromial_breadth_mm = "biacromialbreadth",
    /// Across the deltoids, arms hanging.
    bideltoid_breadth_mm = "bideltoidbreadth",
    chest_breadth_mm = "chestbreadth",
    /// Chest depth at the nipples (men) / bust points (women).
    chest_depth_mm = "chestdepth",
    /// Horizontal tape circumference at the nipples (men) / bust points (women).
    chest_circumference_mm = "chestcircumference",
    /// Horizontal tape circumference at the navel (omphalion), not the natural waist.
    waist_circumference_mm = "waistcircumference",
    /// Horizontal tape circumference at the buttocks' greatest posterior protrusion.
    buttock_circumference_mm = "buttockcircumference",
    waist_breadth_mm = "waistbreadth",
    waist_depth_mm = "waistdepth",
    /// Maximum breadth of the hips.
    hip_breadth_mm = "hipbreadth",
    /// Maximum depth of the buttocks.
    buttock_depth_mm = "buttockdepth",
    /// Iliac crest to iliac crest.
    bicristal_breadth_mm = "bicristalbreadth",
    head_breadth_mm = "headbreadth",
    /// Glabella to the back of the head.
    head_length_mm = "headlength",
    head_circumference_mm = "headcircumference",
    /// Vertical distance from the tragion (ear) to the top of the head.
    tragion_top_of_head_mm = "tragiontopofhead",
    /// Arc from one tragion under the chin to the other.
    bitragion_chin_arc_mm = "bitragionchinarc",
    /// Sellion (root of the nose) to menton (chin).
    menton_sellion_length_mm = "mentonsellionlength",
    neck_circumference_mm = "neckcircumference",
    neck_circumference_base_mm = "neckcircumferencebase",
    /// Acromion to the tip of the elbow, elbow flexed 90°.
    shoulder_elbow_length_mm = "shoulderelbowlength",
    /// Back of the elbow to the tip of the middle finger, elbow flexed 90°.
    forearm_hand_length_mm = "forearmhandlength",
    /// Wrist crease (stylion) to the tip of the middle finger.
    hand_length_mm = "handlength",
    hand_breadth_mm = "handbreadth",
    /// Wrist crease to the base of the middle finger.
    palm_length_mm = "palmlength",
    biceps_circumference_flexed_mm = "bicepscircumferenceflexed",
    forearm_circumference_flexed_mm = "forearmcircumferenceflexed",
    wrist_circumference_mm = "wristcircumference",
    thigh_circumference_mm = "thighcircumference",
    lower_thigh_circumference_mm = "lowerthighcircumference",
    calf_circumference_mm = "calfcircumference",
    ankle_circumference_mm = "anklecircumference",
    foot_length_mm = "footlength",
    foot_breadth_horizontal_mm = "footbreadthhorizontal",
    /// Fingertip to fingertip, arms outstretched.
    span_mm = "span",
}

/// The truth values contract 2's `truth.json` takes straight from the table.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct AnsurTruth {
    pub stature_mm: f32,
    /// Biacromial breadth.
    pub shoulder_width_mm: f32,
    pub bideltoid_breadth_mm: f32,
    pub hip_breadth_mm: f32,
    pub head_breadth_mm: f32,
    /// Vertex to chin, see [`AnsurSubject::head_height_mm`].
    pub head_height_mm: f32,
    pub forearm_hand_length_mm: f32,
    pub hand_length_mm: f32,
    /// Trochanterion height.
    pub hip_height_mm: f32,
}

impl AnsurSubject {
    /// Height of the head from vertex to chin (menton), which ANSUR II does not measure.
    ///
    /// Derived as `tragiontopofhead` (tragion up to the vertex) plus the drop from the
    /// tragion down to the menton. That drop is `mentonsellionlength` (sellion down to
    /// menton) minus the height of the sellion above the tragion. In the Frankfurt plane
    /// the tragion is level with the orbitale (lower rim of the eye socket), and the
    /// sellion lies about 17 % of the sellion–menton length above it (≈ 20 mm for a
    /// 120 mm face), so the drop is `0.83 × mentonsellionlength`. For the median man
    /// (130 + 0.83 × 122) this gives ≈ 231 mm, the classic vertex–menton head height.
    #[must_use]
    pub fn head_height_mm(&self) -> f32 {
        self.tragion_top_of_head_mm
            + SELLION_TO_MENTON_BELOW_TRAGION * self.menton_sellion_length_mm
    }

    /// The values of `truth.json` that come straight from this row.
    #[must_use]
    pub fn truth(&self) -> AnsurTruth {
        AnsurTruth {
            stature_mm: self.stature_mm,
            shoulder_width_mm: self.biacromial_breadth_mm,
            bideltoid_breadth_mm: self.bideltoid_breadth_mm,
            hip_breadth_mm: self.hip_breadth_mm,
            head_breadth_mm: self.head_breadth_mm,
            head_height_mm: self.head_height_mm(),
            forearm_hand_length_mm: self.forearm_hand_length_mm,
            hand_length_mm: self.hand_length_mm,
            hip_height_mm: self.trochanterion_height_mm,
        }
    }
}

/// Fraction of the sellion–menton length that lies below the tragion (see
/// [`AnsurSubject::head_height_mm`]).
const SELLION_TO_MENTON_BELOW_TRAGION: f32 = 0.83;

struct Columns {
    subject_id: usize,
    weight: usize,
    measurements: Vec<usize>,
}

/// A field as text; the tables hold a few non-UTF-8 bytes in columns we do not read.
fn field(record: &csv::ByteRecord, i: usize) -> &str {
    record
        .get(i)
        .and_then(|b| std::str::from_utf8(b).ok())
        .unwrap_or("")
}

fn positive(
    file: &str,
    line: u64,
    column: &'static str,
    value: &str,
) -> Result<f32, AnthropometryError> {
    match value.trim().parse::<f32>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err(AnthropometryError::BadValue {
            file: file.to_owned(),
            line,
            column,
            value: value.to_owned(),
        }),
    }
}

/// Parses an ANSUR II table from CSV text. `file` names it in errors.
pub fn parse_csv(
    sex: Sex,
    file: &str,
    text: &[u8],
) -> Result<Vec<AnsurSubject>, AnthropometryError> {
    let csv_error = |source| AnthropometryError::Csv {
        file: file.to_owned(),
        cause: source,
    };
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(true)
        .from_reader(text);
    let headers = reader.byte_headers().map_err(csv_error)?.clone();
    let find = |column: &'static str| {
        headers
            .iter()
            .position(|h| h.trim_ascii().eq_ignore_ascii_case(column.as_bytes()))
            .ok_or(AnthropometryError::MissingColumn {
                file: file.to_owned(),
                column,
            })
    };
    let columns = Columns {
        subject_id: find("subjectid")?,
        weight: find("weightkg")?,
        measurements: MEASUREMENT_COLUMNS
            .iter()
            .map(|c| find(c))
            .collect::<Result<_, _>>()?,
    };
    let mut subjects = Vec::new();
    for (row, record) in reader.byte_records().enumerate() {
        let record = record.map_err(csv_error)?;
        // Line 1 is the header; ANSUR has no multi-line fields.
        let line = row as u64 + 2;
        subjects.push(subject_from_record(
            sex, row, file, line, &record, &columns,
        )?);
    }
    Ok(subjects)
}

/// The embedded table of `sex`.
pub fn load_embedded(sex: Sex) -> Result<Vec<AnsurSubject>, AnthropometryError> {
    let text = match sex {
        Sex::Female => FEMALE_CSV,
        Sex::Male => MALE_CSV,
    };
    parse_csv(sex, sex.file_name(), text)
}

/// Reads a table of `sex` from `path` (for instance a newer copy of ANSUR II).
pub fn load_csv(sex: Sex, path: &Path) -> Result<Vec<AnsurSubject>, AnthropometryError> {
    let file = path.display().to_string();
    let text = std::fs::read(path).map_err(|source| AnthropometryError::Io {
        file: file.clone(),
        cause: source,
    })?;
    parse_csv(sex, &file, &text)
}

/// Row `row` (0-based) of the embedded table of `sex`.
pub fn embedded_subject(sex: Sex, row: usize) -> Result<AnsurSubject, AnthropometryError> {
    let mut subjects = load_embedded(sex)?;
    let rows = subjects.len();
    if row >= rows {
        return Err(AnthropometryError::NoSuchRow { sex, row, rows });
    }
    Ok(subjects.swap_remove(row))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embedded_tables_have_every_ansur_row() {
        assert_eq!(load_embedded(Sex::Male).unwrap().len(), 4082);
        assert_eq!(load_embedded(Sex::Female).unwrap().len(), 1986);
    }

    #[test]
    fn first_male_row_parses_by_column_name() {
        let s = embedded_subject(Sex::Male, 0).unwrap();
        assert_eq!(s.subject_id, 10027);
        assert_eq!(s.row, 0);
        assert_eq!(s.stature_mm, 1776.0);
        assert_eq!(s.biacromial_breadth_mm, 401.0);
        assert_eq!(s.bideltoid_breadth_mm, 493.0);
        assert_eq!(s.acromial_height_mm, 1467.0);
        assert_eq!(s.hand_length_mm, 193.0);
        assert_eq!(s.tragion_top_of_head_mm, 140.0);
        assert_eq!(s.trochanterion_height_mm, 919.0);
        assert_eq!(s.weight_kg, 81.5);
        let head = s.head_height_mm();
        assert!((head - (140.0 + 0.83 * 118.0)).abs() < 1e-3, "{head}");
    }

    #[test]
    fn female_table_with_capitalised_id_header_parses() {
        let s = embedded_subject(Sex::Female, 0).unwrap();
        assert_eq!(s.sex, Sex::Female);
        assert!(s.subject_id > 0);
        assert!(s.stature_mm > 1400.0 && s.stature_mm < 1900.0);
    }

    #[test]
    fn head_heights_are_plausible_for_every_subject() {
        for sex in [Sex::Female, Sex::Male] {
            for s in load_embedded(sex).unwrap() {
                let h = s.head_height_mm();
                assert!((180.0..290.0).contains(&h), "{sex} row {}: {h}", s.row);
            }
        }
    }

    #[test]
    fn rejects_a_missing_column_and_names_it() {
        let err = parse_csv(Sex::Male, "x.csv", b"subjectid,stature\n1,1700\n").unwrap_err();
        assert!(err.to_string().contains("x.csv"), "{err}");
        assert!(matches!(err, AnthropometryError::MissingColumn { .. }));
    }

    #[test]
    fn rejects_a_non_numeric_value_with_its_line() {
        let head: Vec<&[u8]> = MALE_CSV.split(|&b| b == b'\n').take(3).collect();
        let text = String::from_utf8(head.join(&b'\n'))
            .unwrap()
            .replacen(",1776,", ",tall,", 1);
        let err = parse_csv(Sex::Male, "m.csv", text.as_bytes()).unwrap_err();
        let msg = err.to_string();
        assert!(msg.contains("m.csv:2") && msg.contains("stature"), "{msg}");
    }

    #[test]
    fn missing_row_is_an_error() {
        let err = embedded_subject(Sex::Female, 1986).unwrap_err();
        assert!(matches!(
            err,
            AnthropometryError::NoSuchRow { rows: 1986, .. }
        ));
    }
}
