//! The PNG plot of a run: capture → per-frame result latency over time (top) and its
//! cumulative distribution (bottom). Drawn with `plotters`' bitmap backend; text is
//! rasterised by `ab_glyph` from DejaVu Sans embedded by the `dejavu` crate (as
//! `fitroom-experiment` does), so no system font library is needed.

use std::path::Path;
use std::sync::OnceLock;

use anyhow::{Context, anyhow};
use hdrhistogram::Histogram;
use plotters::prelude::*;
use plotters::style::FontStyle;

const SIZE: (u32, u32) = (1000, 800);
const FONT: &str = "sans-serif";

fn register_font() -> anyhow::Result<()> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| {
        plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans::regular()).is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err(anyhow!("the embedded DejaVu Sans font does not load"))
    }
}

fn err(e: impl std::fmt::Display) -> anyhow::Error {
    anyhow!("plot: {e}")
}

/// Writes the plot of `series` ((s, µs) points) and `histogram` (ns) to `path`.
pub fn write_plot(
    path: &Path,
    title: &str,
    series: &[(f32, f32)],
    histogram: &Histogram<u64>,
) -> anyhow::Result<()> {
    register_font()?;
    let (w, h) = SIZE;
    let mut buffer = vec![0u8; w as usize * h as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut buffer, SIZE).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let root = root.titled(title, (FONT, 20).into_font()).map_err(err)?;
        let (top, bottom) = root.split_vertically(h / 2 - 20);

        let t_max = series.iter().map(|p| p.0).fold(1.0_f32, f32::max);
        let y_max = if histogram.is_empty() {
            1.0
        } else {
            // Clip the view at p99.9 × 1.5 so one outlier does not flatten the plot.
            (histogram.value_at_quantile(0.999) as f32 / 1e3 * 1.5).max(1.0)
        };
        let mut chart = ChartBuilder::on(&top)
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .caption("capture → per-frame result, per frame", (FONT, 16))
            .build_cartesian_2d(0.0_f32..t_max, 0.0_f32..y_max)
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc("time since start (s)")
            .y_desc("latency (µs)")
            .label_style((FONT, 13))
            .draw()
            .map_err(err)?;
        chart
            .draw_series(
                series
                    .iter()
                    .map(|&(t, l)| Circle::new((t, l.min(y_max)), 1, BLUE.filled())),
            )
            .map_err(err)?;

        let mut cdf: Vec<(f32, f32)> = Vec::new();
        if !histogram.is_empty() {
            for q in 0..=1000 {
                let q = f64::from(q) / 1000.0;
                cdf.push((histogram.value_at_quantile(q) as f32 / 1e3, q as f32));
            }
        }
        let x_max = cdf.iter().map(|p| p.0).fold(1.0_f32, f32::max);
        let mut chart = ChartBuilder::on(&bottom)
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .caption("distribution (cumulative)", (FONT, 16))
            .build_cartesian_2d(0.0_f32..x_max, 0.0_f32..1.0_f32)
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc("capture → per-frame result (µs)")
            .y_desc("fraction of frames")
            .label_style((FONT, 13))
            .draw()
            .map_err(err)?;
        chart
            .draw_series(LineSeries::new(cdf, RED.stroke_width(2)))
            .map_err(err)?;
        root.present().map_err(err)?;
    }
    let image = image::RgbImage::from_raw(w, h, buffer)
        .ok_or_else(|| anyhow!("plot buffer has the wrong size"))?;
    image
        .save_with_format(path, image::ImageFormat::Png)
        .with_context(|| format!("cannot write the plot {}", path.display()))
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn plot_is_a_png_with_text_and_points() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("latency.png");
        let mut h = Histogram::<u64>::new_with_bounds(1, 3_600_000_000_000, 3).unwrap();
        let series: Vec<(f32, f32)> = (0..300)
            .map(|i| {
                let l = 800.0 + (i % 17) as f32 * 10.0;
                h.record((l * 1e3) as u64).unwrap();
                (i as f32 / 30.0, l)
            })
            .collect();
        write_plot(&path, "test", &series, &h).unwrap();
        let img = image::open(&path).unwrap().to_rgb8();
        assert_eq!(img.dimensions(), SIZE);
        let blue = img.pixels().filter(|p| p.0 == [0, 0, 255]).count();
        assert!(blue > 100, "{blue} blue pixels");
    }
}
