//! The report's PNG plots: estimated vs true height with the identity line,
//! Bland–Altman plots of height and shoulder width, of the chest, waist and hip girths
//! (both body families in one plot each, each with its own bias and limits of
//! agreement), and error against distance and against frames per window.
//!
//! Drawn with `plotters`' bitmap backend into a buffer and encoded with `image`; text is
//! rasterised by `ab_glyph` from DejaVu Sans embedded by the `dejavu` crate (registered by
//! `fitroom_world::preview::register_font`, which the previews use too), so no system
//! font library or font file is needed.

use std::path::Path;

use anyhow::{Context, anyhow};
use fitroom_shared_types::Measure;
use fitroom_world::anthropometry::Sex;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use crate::quantities::Quantity;
use crate::report::Summary;
use crate::runner::Record;
use crate::stats::mean_sd;

const SIZE: (u32, u32) = (900, 650);
const FONT: &str = fitroom_world::preview::FONT;
const FEMALE: RGBColor = RGBColor(200, 40, 90);
const MALE: RGBColor = RGBColor(30, 90, 200);
const THIRD: RGBColor = RGBColor(20, 140, 60);
/// The realistic meshes' colour beside [`MALE`]'s blue for the primitive bodies.
const MESH: RGBColor = RGBColor(220, 110, 10);

/// The embedded DejaVu Sans as plotters' [`FONT`]: registered where the previews register
/// it too (`fitroom_world::preview::register_font`), one copy of the font and its set-up.
fn register_font() -> anyhow::Result<()> {
    fitroom_world::preview::register_font().map_err(|e| anyhow!("{e}"))
}

/// Draws into an RGB buffer with `draw` and writes it as PNG to `path`.
fn png(
    path: &Path,
    draw: impl FnOnce(&DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>) -> anyhow::Result<()>,
) -> anyhow::Result<()> {
    let (w, h) = SIZE;
    let mut buffer = vec![0u8; w as usize * h as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut buffer, SIZE).into_drawing_area();
        root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
        draw(&root)?;
        root.present().map_err(|e| anyhow!("{e}"))?;
    }
    let image = image::RgbImage::from_raw(w, h, buffer)
        .ok_or_else(|| anyhow!("plot buffer has the wrong size"))?;
    image
        .save_with_format(path, image::ImageFormat::Png)
        .with_context(|| format!("writing {}", path.display()))
}

fn e(err: impl std::fmt::Display) -> anyhow::Error {
    anyhow!("drawing a plot: {err}")
}

/// (estimate, truth, sex) of `quantity` under condition `c`.
fn pairs(records: &[Record], c: usize, quantity: Quantity) -> Vec<(f64, f64, Sex)> {
    records
        .iter()
        .filter(|r| r.condition == c && r.quantity == quantity)
        .filter_map(|r| Some((r.estimate?, r.truth?, r.subject.sex)))
        .collect()
}

fn range(values: impl Iterator<Item = f64>, pad: f64) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    if lo.is_finite() && hi.is_finite() {
        let span = (hi - lo).max(1.0);
        (lo - pad * span, hi + pad * span)
    } else {
        (0.0, 1.0)
    }
}

/// A chart of `png`'s drawing area with f64 axes, as every plot here builds it.
type Chart<'a, 'b> =
    ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// The chart's legend box at `position`.
fn legend<'a, 'b: 'a>(
    chart: &mut Chart<'a, 'b>,
    position: SeriesLabelPosition,
) -> anyhow::Result<()> {
    chart
        .configure_series_labels()
        .position(position)
        .label_font((FONT, 16))
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .draw()
        .map_err(e)
}

/// The (x, y, sex) points in the sex's colour with a legend entry per sex: one function
/// so that every scatter plot shows women and men alike.
fn scatter_by_sex(chart: &mut Chart<'_, '_>, points: &[(f64, f64, Sex)]) -> anyhow::Result<()> {
    for (sex, colour) in [(Sex::Female, FEMALE), (Sex::Male, MALE)] {
        chart
            .draw_series(
                points
                    .iter()
                    .filter(|p| p.2 == sex)
                    .map(|p| Circle::new((p.0, p.1), 3, colour.mix(0.7).filled())),
            )
            .map_err(e)?
            .label(sex.name())
            .legend(move |(x, y)| Circle::new((x + 10, y), 4, colour.filled()));
    }
    Ok(())
}

fn estimated_vs_true(path: &Path, data: &[(f64, f64, Sex)], title: &str) -> anyhow::Result<()> {
    png(path, |root| {
        let (lo, hi) = range(data.iter().flat_map(|d| [d.0, d.1]), 0.05);
        let mut chart = ChartBuilder::on(root)
            .caption(title, (FONT, 24))
            .margin(20)
            .x_label_area_size(55)
            .y_label_area_size(75)
            .build_cartesian_2d(lo..hi, lo..hi)
            .map_err(e)?;
        chart
            .configure_mesh()
            .x_desc("true stature (mm)")
            .y_desc("estimated height (mm)")
            .x_label_formatter(&|v| format!("{v:.0}"))
            .y_label_formatter(&|v| format!("{v:.0}"))
            .label_style((FONT, 16))
            .axis_desc_style((FONT, 18))
            .draw()
            .map_err(e)?;
        chart
            .draw_series(LineSeries::new([(lo, lo), (hi, hi)], BLACK.stroke_width(1)))
            .map_err(e)?
            .label("estimate = truth")
            .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], BLACK));
        // Truth along x, the estimate up.
        let points: Vec<(f64, f64, Sex)> = data.iter().map(|d| (d.1, d.0, d.2)).collect();
        scatter_by_sex(&mut chart, &points)?;
        legend(&mut chart, SeriesLabelPosition::UpperLeft)?;
        Ok(())
    })
}

/// A Bland–Altman plot's axes (mean of estimate and truth along x, their difference up,
/// in mm) over `x` and `y`, with the zero line drawn.
fn bland_altman_axes<'a, 'b>(
    root: &'a DrawingArea<BitMapBackend<'b>, plotters::coord::Shift>,
    title: &str,
    what: &str,
    (x0, x1): (f64, f64),
    (y0, y1): (f64, f64),
) -> anyhow::Result<Chart<'a, 'b>> {
    let mut chart = ChartBuilder::on(root)
        .caption(title, (FONT, 24))
        .margin(20)
        .x_label_area_size(55)
        .y_label_area_size(75)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc(format!("mean of estimate and truth, {what} (mm)"))
        .y_desc("estimate − truth (mm)")
        .x_label_formatter(&|v| format!("{v:.0}"))
        .y_label_formatter(&|v| format!("{v:.0}"))
        .label_style((FONT, 16))
        .axis_desc_style((FONT, 18))
        .draw()
        .map_err(e)?;
    chart
        .draw_series(LineSeries::new(
            [(x0, 0.0), (x1, 0.0)],
            BLACK.stroke_width(1),
        ))
        .map_err(e)?;
    Ok(chart)
}

fn bland_altman(
    path: &Path,
    data: &[(f64, f64, Sex)],
    title: &str,
    what: &str,
) -> anyhow::Result<()> {
    let points: Vec<(f64, f64, Sex)> = data
        .iter()
        .map(|&(est, truth, sex)| ((est + truth) / 2.0, est - truth, sex))
        .collect();
    let diffs: Vec<f64> = points.iter().map(|p| p.1).collect();
    let (bias, sd) = mean_sd(&diffs);
    let (lo_a, hi_a) = (bias - 1.96 * sd, bias + 1.96 * sd);
    png(path, |root| {
        let (x0, x1) = range(points.iter().map(|p| p.0), 0.05);
        let (y0, y1) = range(points.iter().map(|p| p.1).chain([lo_a, hi_a, 0.0]), 0.1);
        // Room above the upper limit of agreement for the legend (four rows at the top
        // right), so it hides no point and no line.
        let y1 = y1 + 0.45 * (y1 - y0);
        let mut chart = bland_altman_axes(root, title, what, (x0, x1), (y0, y1))?;
        chart
            .draw_series(LineSeries::new(
                [(x0, bias), (x1, bias)],
                THIRD.stroke_width(2),
            ))
            .map_err(e)?
            .label(format!("bias {bias:+.1} mm"))
            .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], THIRD.stroke_width(2)));
        let grey = RGBColor(120, 120, 120);
        for limit in [lo_a, hi_a] {
            chart
                .draw_series(LineSeries::new(
                    [(x0, limit), (x1, limit)],
                    grey.stroke_width(2),
                ))
                .map_err(e)?;
        }
        chart
            .draw_series(std::iter::once(PathElement::new(
                [(x0, hi_a), (x0, hi_a)],
                grey.stroke_width(2),
            )))
            .map_err(e)?
            .label(format!(
                "limits of agreement {lo_a:+.1} / {hi_a:+.1} mm (bias ± 1.96 SD)"
            ))
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], grey.stroke_width(2)));
        scatter_by_sex(&mut chart, &points)?;
        legend(&mut chart, SeriesLabelPosition::UpperRight)?;
        Ok(())
    })
}

/// One body family of a Bland–Altman plot: its label, colour and (estimate, truth) pairs.
type Family = (String, RGBColor, Vec<(f64, f64)>);

/// The differences' bias and limits of agreement (bias ∓ 1.96 SD) of (estimate, truth)
/// pairs.
fn limits(pairs: &[(f64, f64)]) -> (f64, f64, f64) {
    let diffs: Vec<f64> = pairs.iter().map(|&(est, truth)| est - truth).collect();
    let (bias, sd) = mean_sd(&diffs);
    (bias, bias - 1.96 * sd, bias + 1.96 * sd)
}

/// A Bland–Altman plot of several body families: each family's points (mean of estimate
/// and truth along x, estimate − truth up) in its colour, with its bias (solid) and its
/// limits of agreement (thin) in the same colour.
fn bland_altman_families(
    path: &Path,
    families: &[Family],
    title: &str,
    what: &str,
) -> anyhow::Result<()> {
    let all = || families.iter().flat_map(|f| f.2.iter());
    let lines: Vec<(f64, f64, f64)> = families.iter().map(|f| limits(&f.2)).collect();
    png(path, |root| {
        let (x0, x1) = range(all().map(|&(est, truth)| (est + truth) / 2.0), 0.05);
        let (y0, y1) = range(
            all()
                .map(|&(est, truth)| est - truth)
                .chain(lines.iter().flat_map(|l| [l.1, l.2]))
                .chain([0.0]),
            0.1,
        );
        // Room above for the legend (two rows per family at the top right).
        let y1 = y1 + 0.45 * (y1 - y0);
        let mut chart = bland_altman_axes(root, title, what, (x0, x1), (y0, y1))?;
        for ((label, colour, pairs), &(bias, lo, hi)) in families.iter().zip(&lines) {
            let colour = *colour;
            if pairs.is_empty() {
                continue;
            }
            chart
                .draw_series(pairs.iter().map(|&(est, truth)| {
                    Circle::new(
                        ((est + truth) / 2.0, est - truth),
                        3,
                        colour.mix(0.6).filled(),
                    )
                }))
                .map_err(e)?
                .label(format!("{label} (n = {})", pairs.len()))
                .legend(move |(x, y)| Circle::new((x + 10, y), 4, colour.filled()));
            chart
                .draw_series(LineSeries::new(
                    [(x0, bias), (x1, bias)],
                    colour.stroke_width(3),
                ))
                .map_err(e)?
                .label(format!(
                    "bias {bias:+.1} mm, limits {lo:+.1} / {hi:+.1} mm (± 1.96 SD)"
                ))
                .legend(move |(x, y)| {
                    PathElement::new([(x, y), (x + 20, y)], colour.stroke_width(3))
                });
            for limit in [lo, hi] {
                chart
                    .draw_series(LineSeries::new(
                        [(x0, limit), (x1, limit)],
                        colour.mix(0.8).stroke_width(1),
                    ))
                    .map_err(e)?;
            }
        }
        legend(&mut chart, SeriesLabelPosition::UpperRight)?;
        Ok(())
    })
}

/// The Bland–Altman plots of the three girths, one per girth with every body family
/// whose baseline was run; returns (file, caption) pairs.
fn girth_plots(
    dir: &Path,
    records: &[Record],
    summary: &Summary,
) -> anyhow::Result<Vec<(String, String)>> {
    let mut out = Vec::new();
    for (measure, what) in [
        (Measure::ChestGirth, "chest girth"),
        (Measure::WaistGirth, "waist girth"),
        (Measure::HipGirth, "hip girth"),
    ] {
        let families: Vec<Family> = crate::report::FAMILY_BASELINES
            .iter()
            .zip([MALE, MESH])
            .filter_map(|(&(name, family), colour)| {
                let c = summary.condition(name)?;
                let points: Vec<(f64, f64)> = pairs(records, c, Quantity::Body(measure))
                    .into_iter()
                    .map(|(est, truth, _)| (est, truth))
                    .collect();
                (!points.is_empty()).then(|| (family.to_owned(), colour, points))
            })
            .collect();
        if families.is_empty() {
            continue;
        }
        let file = format!("bland_altman_{}.png", measure.key().trim_end_matches("_mm"));
        bland_altman_families(
            &dir.join(&file),
            &families,
            &format!("Bland–Altman: {what} (baseline of each body family)"),
            what,
        )?;
        let names: Vec<&str> = families.iter().map(|f| f.0.as_str()).collect();
        out.push((
            file,
            format!(
                "Bland–Altman plot of {what} ({}): error against size, each family with its bias and 95 % limits of agreement.",
                names.join(", ")
            ),
        ));
    }
    Ok(out)
}

/// One line of an error-vs-factor plot: label, colour, (x, MAE) points.
type Line = (String, RGBColor, Vec<(f64, f64)>);

fn error_lines(
    path: &Path,
    title: &str,
    x_desc: &str,
    lines: &[Line],
    x_ticks: &[f64],
    log_x: bool,
) -> anyhow::Result<()> {
    png(path, |root| {
        let y1 = lines
            .iter()
            .flat_map(|l| l.2.iter().map(|p| p.1))
            .filter(|v| v.is_finite())
            .fold(1.0f64, f64::max)
            * 1.15;
        let tx = |x: f64| if log_x { x.log10() } else { x };
        let (x0, x1) = range(x_ticks.iter().map(|&x| tx(x)), 0.08);
        let mut chart = ChartBuilder::on(root)
            .caption(title, (FONT, 24))
            .margin(20)
            .x_label_area_size(55)
            .y_label_area_size(75)
            .build_cartesian_2d(x0..x1, 0.0..y1)
            .map_err(e)?;
        let ticks: Vec<f64> = x_ticks.to_vec();
        chart
            .configure_mesh()
            .x_desc(x_desc)
            .y_desc("mean absolute error (mm)")
            .x_labels(0)
            .label_style((FONT, 16))
            .axis_desc_style((FONT, 18))
            .draw()
            .map_err(e)?;
        // Tick labels at the factor's levels only.
        for &t in &ticks {
            let label = if t.fract() == 0.0 {
                format!("{t:.0}")
            } else {
                format!("{t:.1}")
            };
            chart
                .draw_series(std::iter::once(Text::new(
                    label,
                    (tx(t), 0.0),
                    (FONT, 16).into_font().color(&BLACK).pos(
                        plotters::style::text_anchor::Pos::new(
                            plotters::style::text_anchor::HPos::Center,
                            plotters::style::text_anchor::VPos::Top,
                        ),
                    ),
                )))
                .map_err(e)?;
        }
        for (label, colour, points) in lines {
            let colour = *colour;
            let pts: Vec<(f64, f64)> = points
                .iter()
                .filter(|p| p.1.is_finite())
                .map(|&(x, y)| (tx(x), y))
                .collect();
            chart
                .draw_series(LineSeries::new(pts.clone(), colour.stroke_width(3)))
                .map_err(e)?
                .label(label.clone())
                .legend(move |(x, y)| {
                    PathElement::new([(x, y), (x + 20, y)], colour.stroke_width(3))
                });
            chart
                .draw_series(pts.iter().map(|&p| Circle::new(p, 5, colour.filled())))
                .map_err(e)?;
        }
        legend(&mut chart, SeriesLabelPosition::UpperRight)?;
        Ok(())
    })
}

/// Draws every plot the run's conditions allow into `dir`; returns (file, caption) pairs.
pub fn draw_all(
    dir: &Path,
    records: &[Record],
    summary: &Summary,
) -> anyhow::Result<Vec<(String, String)>> {
    register_font()?;
    let mut out = Vec::new();
    let height = Quantity::Body(Measure::Height);
    let width = Quantity::Body(Measure::ShoulderWidth);
    if let Some(base) = summary.condition("baseline") {
        let h = pairs(records, base, height);
        if !h.is_empty() {
            let file = "height_estimated_vs_true.png";
            estimated_vs_true(&dir.join(file), &h, "Estimated vs true height (baseline)")?;
            out.push((
                file.to_owned(),
                format!(
                    "Estimated vs true height of {} people at the baseline; on the line the estimate is exact.",
                    h.len()
                ),
            ));
            let file = "bland_altman_height.png";
            bland_altman(
                &dir.join(file),
                &h,
                "Bland–Altman: height (baseline)",
                "height",
            )?;
            out.push((
                file.to_owned(),
                "Bland–Altman plot of height: error against size, with the bias and the 95 % limits of agreement.".to_owned(),
            ));
        }
        let w = pairs(records, base, width);
        if !w.is_empty() {
            let file = "bland_altman_shoulder_width.png";
            bland_altman(
                &dir.join(file),
                &w,
                "Bland–Altman: shoulder width (baseline)",
                "shoulder width",
            )?;
            out.push((
                file.to_owned(),
                "Bland–Altman plot of shoulder width (biacromial breadth).".to_owned(),
            ));
        }
    }
    out.extend(girth_plots(dir, records, summary)?);
    let series = |levels: &[(&str, f64)]| -> Vec<Line> {
        let mae = |name: &str, q: Quantity| summary.get(name, q).map_or(f64::NAN, |s| s.mae);
        vec![
            (
                "height".to_owned(),
                MALE,
                levels.iter().map(|&(n, x)| (x, mae(n, height))).collect(),
            ),
            (
                "shoulder width".to_owned(),
                FEMALE,
                levels.iter().map(|&(n, x)| (x, mae(n, width))).collect(),
            ),
            (
                "sphere radius (15 joints)".to_owned(),
                THIRD,
                levels
                    .iter()
                    .map(|&(n, x)| (x, summary.spheres_pooled(n).map_or(f64::NAN, |p| p.mae)))
                    .collect(),
            ),
        ]
    };
    let present = |levels: &[(&'static str, f64)]| -> Vec<(&'static str, f64)> {
        levels
            .iter()
            .copied()
            .filter(|(n, _)| summary.condition(n).is_some())
            .collect()
    };
    let distance = present(&[
        ("distance-2.5m", 2.5),
        ("baseline", 3.0),
        ("distance-3.5m", 3.5),
    ]);
    if distance.len() > 1 {
        let file = "error_vs_distance.png";
        let ticks: Vec<f64> = distance.iter().map(|d| d.1).collect();
        error_lines(
            &dir.join(file),
            "Error against distance (kinect-v1, all faults)",
            "camera to shopper (m)",
            &series(&distance),
            &ticks,
            false,
        )?;
        out.push((
            file.to_owned(),
            "Mean absolute error of height, shoulder width and sphere radius at 2.5, 3.0 and 3.5 m.".to_owned(),
        ));
    }
    let frames = present(&[("frames-1", 1.0), ("frames-10", 10.0), ("baseline", 30.0)]);
    if frames.len() > 1 {
        let file = "error_vs_frames.png";
        let ticks: Vec<f64> = frames.iter().map(|d| d.1).collect();
        error_lines(
            &dir.join(file),
            "What temporal averaging buys (trimmed mean)",
            "frames per window (log scale)",
            &series(&frames),
            &ticks,
            true,
        )?;
        out.push((
            file.to_owned(),
            "Mean absolute error against the number of frames averaged per window.".to_owned(),
        ));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::conditions::{all_conditions, baseline};
    use crate::subjects::SubjectRef;

    fn record(condition: usize, row: usize, estimate: f64, truth: f64) -> Record {
        Record {
            subject: SubjectRef {
                sex: if row.is_multiple_of(2) {
                    Sex::Female
                } else {
                    Sex::Male
                },
                row,
            },
            subject_id: row as u32,
            condition,
            quantity: Quantity::Body(Measure::ChestGirth),
            estimate: Some(estimate),
            truth: Some(truth),
            frames_used: 30,
            frames_rejected: 0,
            frames_rendered: 30,
        }
    }

    #[test]
    fn limits_of_agreement_are_bias_and_1_96_sd() {
        let (bias, lo, hi) = limits(&[(1010.0, 1000.0), (990.0, 1000.0), (1005.0, 1000.0)]);
        let (m, sd) = mean_sd(&[10.0, -10.0, 5.0]);
        assert!((bias - m).abs() < 1e-12);
        assert!((hi - (m + 1.96 * sd)).abs() < 1e-9 && (lo - (m - 1.96 * sd)).abs() < 1e-9);
    }

    #[test]
    fn girth_plots_draw_a_png_per_girth_measured_with_every_family_run() {
        let mesh = all_conditions()
            .into_iter()
            .find(|c| c.name == "mesh-baseline")
            .unwrap();
        let conditions = [baseline(), mesh];
        let records: Vec<Record> = (0..6)
            .flat_map(|row| {
                let t = 900.0 + 20.0 * row as f64;
                [record(0, row, t + 3.0, t), record(1, row, t - 4.0, t)]
            })
            .collect();
        let summary = Summary::of(&records, &conditions);
        let dir = tempfile::tempdir().unwrap();
        register_font().unwrap();
        let plots = girth_plots(dir.path(), &records, &summary).unwrap();
        // Only the chest girth was measured.
        assert_eq!(plots.len(), 1, "{plots:?}");
        assert_eq!(plots[0].0, "bland_altman_chest_girth.png");
        assert!(
            plots[0].1.contains("primitive bodies, realistic meshes"),
            "{}",
            plots[0].1
        );
        let img = image::open(dir.path().join(&plots[0].0)).unwrap();
        assert_eq!((img.width(), img.height()), SIZE);
    }
}
