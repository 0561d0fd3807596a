//! Derives the fit bodies of the built-in catalogue's EN 13402-3 sizes from ANSUR II, so
//! the numbers in `consumer/src/garments.rs` and `config/garments.toml` can be reproduced.
//!
//! For every built-in garment sized by body ranges and every size of it, the people of the
//! size's cut (`data/anthropometry/ansur2-male.csv` for men's, `-female.csv` for women's)
//! whose primary dimensions all lie in the size's ranges (`[from, to)`, cm) are the size's
//! members: chest girth is ANSUR II's `chestcircumference`, waist girth
//! `waistcircumference`, hip girth `buttockcircumference`. The size's fit body is their
//! median `biacromialbreadth`, median `stature` and median `chestdepth` (the mean of the
//! two middle values for an even count, rounded to whole mm), its secondary height range
//! their 10th to 90th percentile of `stature` (nearest rank, rounded to whole cm). A size
//! with fewer than 10 members is reported: the catalogue leaves such sizes out.
//!
//! The garments chosen by fit body (no primary dimension: `tshirt`, `dress`,
//! `trousers`) have S / M / L fit bodies on the 10th / 50th / 90th percentile (nearest
//! rank) of the cut's `biacromialbreadth`, `stature` and `chestdepth`, each on its own;
//! they are printed and checked too. (`chestdepth` is ANSUR II's horizontal depth of
//! the trunk at the nipple level of men, the bust point of women, in mm.)
//!
//! ```text
//! cargo run --release -p fitroom-consumer --example derive_fit_bodies            # print
//! cargo run --release -p fitroom-consumer --example derive_fit_bodies -- --check # compare
//! ```
//!
//! `--check` exits with status 1 when a built-in size differs from what the data gives.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use fitroom_consumer::{BodyDimension, Cut, GarmentCatalogue, GarmentSize};

/// Fewest members a size needs for a fit body worth the name.
const MIN_MEMBERS: usize = 10;

/// One ANSUR II table: its header and rows of integer values (mm), by column name.
struct Table {
    header: Vec<String>,
    rows: Vec<Vec<String>>,
}

impl Table {
    fn read(path: &Path) -> Result<Self, String> {
        let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
        // The tables are Latin-1 in a few text columns; the numeric ones are ASCII.
        let text = String::from_utf8_lossy(&bytes);
        let mut lines = text.lines();
        let header = lines
            .next()
            .ok_or_else(|| format!("{}: empty", path.display()))?
            .split(',')
            .map(|h| h.trim().to_ascii_lowercase())
            .collect();
        let rows = lines
            .filter(|l| !l.trim().is_empty())
            .map(|l| l.split(',').map(|v| v.trim().to_owned()).collect())
            .collect();
        Ok(Self { header, rows })
    }

    /// Column `name` of every row, mm.
    fn column(&self, name: &str) -> Result<Vec<f64>, String> {
        let i = self
            .header
            .iter()
            .position(|h| h == name)
            .ok_or_else(|| format!("no column {name}"))?;
        self.rows
            .iter()
            .map(|r| {
                r.get(i)
                    .and_then(|v| v.parse::<f64>().ok())
                    .ok_or_else(|| format!("column {name}: not a number in a row"))
            })
            .collect()
    }
}

/// The ANSUR II column of a primary or secondary dimension.
fn column_of(d: BodyDimension) -> &'static str {
    match d {
        BodyDimension::Height => "stature",
        BodyDimension::ChestGirth => "chestcircumference",
        BodyDimension::WaistGirth => "waistcircumference",
        BodyDimension::HipGirth => "buttockcircumference",
        BodyDimension::ShoulderWidth => "biacromialbreadth",
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n == 0 {
        return f64::NAN;
    }
    let m = if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    };
    m.round()
}

/// Nearest-rank percentile `p` (0..1).
fn percentile(mut v: Vec<f64>, p: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        return f64::NAN;
    }
    let rank = ((p * v.len() as f64).ceil() as usize).clamp(1, v.len());
    v[rank - 1]
}

/// What the data gives for one size.
struct Derived {
    members: usize,
    shoulder_width_mm: f32,
    height_mm: f32,
    height_cm: [f32; 2],
    chest_depth_mm: f32,
}

fn derive(table: &Table, primary: &[BodyDimension], size: &GarmentSize) -> Result<Derived, String> {
    let mut keep = vec![true; table.rows.len()];
    for &d in primary {
        let [lo, hi] = size
            .range_cm(d)
            .ok_or_else(|| format!("{} has no range in {}", size.label(), d.name()))?;
        let values = table.column(column_of(d))?;
        for (k, v) in keep.iter_mut().zip(values) {
            *k &= f64::from(lo) * 10.0 <= v && v < f64::from(hi) * 10.0;
        }
    }
    let pick = |name: &str| -> Result<Vec<f64>, String> {
        Ok(table
            .column(name)?
            .into_iter()
            .zip(&keep)
            .filter_map(|(v, &k)| k.then_some(v))
            .collect())
    };
    let stature = pick("stature")?;
    Ok(Derived {
        chest_depth_mm: median(pick("chestdepth")?) as f32,
        members: stature.len(),
        shoulder_width_mm: median(pick("biacromialbreadth")?) as f32,
        height_mm: median(stature.clone()) as f32,
        height_cm: [
            (percentile(stature.clone(), 0.1) / 10.0).round() as f32,
            (percentile(stature, 0.9) / 10.0).round() as f32,
        ],
    })
}

fn run(check: bool) -> Result<bool, String> {
    let data = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../data/anthropometry");
    let men = Table::read(&data.join("ansur2-male.csv"))?;
    let women = Table::read(&data.join("ansur2-female.csv"))?;
    let mut all_match = true;
    for g in GarmentCatalogue::default().garments {
        if g.primary.is_empty() {
            all_match &= check_percentile_sizes(&g, &men, &women, check)?;
            continue;
        }
        println!("// {} ({})", g.id, g.description);
        for size in &g.sizes {
            let table = match size.cut {
                Cut::Men => &men,
                Cut::Women => &women,
            };
            let d = derive(table, &g.primary, size)?;
            println!(
                "    (\"{}\", {:.1}, {:.1}, [{:.1}, {:.1}], {:.1}), // {} {}: {} people",
                size.size,
                d.shoulder_width_mm,
                d.height_mm,
                d.height_cm[0],
                d.height_cm[1],
                d.chest_depth_mm,
                g.id,
                size.label(),
                d.members
            );
            if d.members < MIN_MEMBERS {
                println!(
                    "    // {} has fewer than {MIN_MEMBERS} people",
                    size.label()
                );
                all_match = false;
            }
            let same = d.shoulder_width_mm == size.shoulder_width_mm
                && d.height_mm == size.height_mm
                && Some(d.height_cm) == size.height_cm
                && Some(d.chest_depth_mm) == size.chest_depth_mm;
            if check && !same {
                eprintln!(
                    "{} {}: built in {} / {} / {:?} mm, height {:?} cm; the data gives {} / {} / {} mm, {:?} cm",
                    g.id,
                    size.label(),
                    size.shoulder_width_mm,
                    size.height_mm,
                    size.chest_depth_mm,
                    size.height_cm,
                    d.shoulder_width_mm,
                    d.height_mm,
                    d.chest_depth_mm,
                    d.height_cm
                );
                all_match = false;
            }
        }
    }
    Ok(all_match)
}

/// The percentile of ANSUR II a fit-body size label stands for.
fn percentile_of(label: &str) -> Option<f64> {
    match label {
        "S" => Some(0.1),
        "M" => Some(0.5),
        "L" => Some(0.9),
        _ => None,
    }
}

/// Prints and (with `check`) compares the S / M / L fit bodies of a garment chosen by fit
/// body against the cut's 10th / 50th / 90th percentiles; `Ok(false)` on a difference.
fn check_percentile_sizes(
    g: &fitroom_consumer::Garment,
    men: &Table,
    women: &Table,
    check: bool,
) -> Result<bool, String> {
    println!("// {} ({})", g.id, g.description);
    let mut all_match = true;
    for size in &g.sizes {
        let table = match size.cut {
            Cut::Men => men,
            Cut::Women => women,
        };
        let p = percentile_of(&size.size)
            .ok_or_else(|| format!("{} {}: not S, M or L", g.id, size.label()))?;
        let at =
            |name: &str| -> Result<f32, String> { Ok(percentile(table.column(name)?, p) as f32) };
        let (w, h, d) = (at("biacromialbreadth")?, at("stature")?, at("chestdepth")?);
        println!(
            "    (\"{}\", {w:.1}, {h:.1}, {d:.1}), // {} {}: p{:.0}",
            size.size,
            g.id,
            size.label(),
            p * 100.0
        );
        let same =
            w == size.shoulder_width_mm && h == size.height_mm && Some(d) == size.chest_depth_mm;
        if check && !same {
            eprintln!(
                "{} {}: built in {} / {} / {:?} mm; the data gives {w} / {h} / {d} mm",
                g.id,
                size.label(),
                size.shoulder_width_mm,
                size.height_mm,
                size.chest_depth_mm
            );
            all_match = false;
        }
    }
    Ok(all_match)
}

fn main() -> ExitCode {
    let check = std::env::args().any(|a| a == "--check");
    match run(check) {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => {
            if check {
                eprintln!("derive_fit_bodies: the built-in fit bodies differ from the data");
            }
            ExitCode::FAILURE
        }
        Err(e) => {
            eprintln!("derive_fit_bodies: {e}");
            ExitCode::FAILURE
        }
    }
}
