//! The command line of `fitroom loadtest`, and the pure parsers of its values
//! (durations like `10s`, rates like `30` or `max`).

use std::path::PathBuf;
use std::time::Duration;

use fitroom_shared_types::SensorPreset;

/// How fast the synthetic sensor produces frames.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TargetRate {
    /// The sensor's frame period (`source.rate = "live"`, `source.synthetic.fps`).
    Fps(u32),
    /// As fast as the processor acknowledges frames (`source.rate = "max"`, lossless only).
    Max,
}

impl std::fmt::Display for TargetRate {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            TargetRate::Fps(fps) => write!(f, "{fps} fps"),
            TargetRate::Max => f.write_str("max"),
        }
    }
}

/// How frames and measurements are delivered between the processes (`ipc.lossless`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Delivery {
    /// A reader that falls behind loses its oldest samples (drop-oldest, counted).
    #[default]
    Live,
    /// Every frame is delivered in order; writers wait (bounded) for full readers.
    Lossless,
}

/// `fitroom loadtest`: the three real processes driven by the synthetic sensor in its fast
/// (`cycle`) mode, measured from outside.
#[derive(Clone, Debug, clap::Args)]
pub struct LoadtestArgs {
    /// How long to drive the pipeline once the first frame arrived (e.g. `10s`, `2m`,
    /// `600s`, `500ms`; a bare number is seconds). The warm-up is part of it.
    #[arg(long, default_value = "10s", value_parser = parse_duration)]
    pub duration: Duration,
    /// Target frame rate: frames per second (`30`, `60`, `90`, ... up to 240, the synthetic sensor's limit) or `max`
    /// (as fast as the pipeline takes frames; needs `--delivery lossless`).
    #[arg(long, default_value = "30", value_parser = parse_rate)]
    pub rate: TargetRate,
    /// Sensor preset: kinect-v1 (640×480), azure-nfov (640×576), azure-wfov (1024×1024),
    /// realsense-720p (1280×720) or stress-1080p (1920×1080).
    #[arg(long, default_value = "kinect-v1", value_parser = parse_preset)]
    pub preset: SensorPreset,
    /// Delivery between the processes: live (drop-oldest) or lossless.
    #[arg(long, value_enum, default_value_t = Delivery::Live)]
    pub delivery: Delivery,
    /// Samples from the first part of the run are counted but kept out of the latency
    /// histograms, and RSS growth is measured from its end.
    #[arg(long, default_value = "2s", value_parser = parse_duration)]
    pub warmup: Duration,
    /// Writes the report as JSON to this file (`-`: stdout, instead of the table).
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Writes a PNG plot of capture → per-frame result latency over time and its
    /// distribution.
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// Keeps the three processes' logs, their counters (`<role>.json`, each process's
    /// `--stats-json`, which the report is made from), the generated configuration and
    /// the contract-3 lines in this directory (default: a temporary directory, removed).
    #[arg(long)]
    pub keep_dir: Option<PathBuf>,
    /// Seed of the synthetic sensor's faults.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Frames of the pre-rendered motion cycle (`source.synthetic.cycle-frames`).
    #[arg(long, default_value_t = 90)]
    pub cycle_frames: u32,
    /// Threads that behave like a cloth simulator and its renderer on the same cores
    /// (compute and memory traffic over `--background-mib` each, no sleeping), started
    /// before the producer and stopped after the pipeline. 0: none.
    #[arg(long, default_value_t = 0)]
    pub background_load: usize,
    /// Working set of each background thread, MiB.
    #[arg(long, default_value_t = 32, value_parser = clap::value_parser!(u16).range(1..=4096))]
    pub background_mib: u16,
    /// Gives up when no frame reached the processor this long after start (cycle
    /// pre-rendering of large presets takes seconds).
    #[arg(long, default_value = "120s", value_parser = parse_duration)]
    pub startup_timeout: Duration,
    /// The three processes' `[scheduling]` (off unless `--scheduling on`; the other
    /// `--sched-*` options override single keys of its defaults, one at a time for a
    /// comparison).
    #[command(flatten)]
    pub sched: fitroom_transport::cli::SchedArgs,
    /// Runs the same configuration this many times, one after the other, and reports
    /// each run's frames and load average and the median over the runs of every latency
    /// figure and stage (`--json`: every run's report and the medians; `--plot` takes a
    /// single run). 1..=100.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u16).range(1..=100))]
    pub repeat: u16,
}

/// Parses `10s`, `1.5s`, `500ms`, `2m`, `1h` or a bare number of seconds.
pub fn parse_duration(text: &str) -> Result<Duration, String> {
    let text = text.trim();
    let split = text
        .find(|c: char| !(c.is_ascii_digit() || c == '.'))
        .unwrap_or(text.len());
    let (number, unit) = text.split_at(split);
    let value: f64 = number
        .parse()
        .map_err(|_| format!("`{text}` is not a duration (examples: 10s, 500ms, 2m)"))?;
    let seconds_per_unit = match unit.trim() {
        "" | "s" => 1.0,
        "ms" => 1e-3,
        "m" | "min" => 60.0,
        "h" => 3600.0,
        other => return Err(format!("`{other}` is not a duration unit (ms, s, m, h)")),
    };
    let seconds = value * seconds_per_unit;
    if !seconds.is_finite() || !(0.0..=7.0 * 86_400.0).contains(&seconds) {
        return Err(format!("`{text}` is out of range (0 to a week)"));
    }
    Ok(Duration::from_secs_f64(seconds))
}

/// Parses `max` or a frame rate in 1..=240 fps (the synthetic sensor's `fps` range; faster runs use `max`).
pub fn parse_rate(text: &str) -> Result<TargetRate, String> {
    let text = text.trim();
    if text.eq_ignore_ascii_case("max") {
        return Ok(TargetRate::Max);
    }
    let fps: u32 = text
        .trim_end_matches("fps")
        .trim()
        .parse()
        .map_err(|_| format!("`{text}` is not a rate (a number of fps, or `max`)"))?;
    if !(1..=240).contains(&fps) {
        return Err(format!(
            "{fps} fps is out of range (1..=240; use `max` for faster)"
        ));
    }
    Ok(TargetRate::Fps(fps))
}

/// Parses a sensor preset name.
pub fn parse_preset(text: &str) -> Result<SensorPreset, String> {
    SensorPreset::from_name(text.trim()).ok_or_else(|| {
        let names: Vec<&str> = SensorPreset::ALL.iter().map(|p| p.name()).collect();
        format!("`{text}` is not a preset ({})", names.join(", "))
    })
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn durations_take_the_usual_units() {
        assert_eq!(parse_duration("10s").unwrap(), Duration::from_secs(10));
        assert_eq!(parse_duration("600").unwrap(), Duration::from_secs(600));
        assert_eq!(parse_duration("500ms").unwrap(), Duration::from_millis(500));
        assert_eq!(parse_duration("2m").unwrap(), Duration::from_secs(120));
        assert_eq!(parse_duration("1.5s").unwrap(), Duration::from_millis(1500));
        assert!(parse_duration("ten").is_err());
        assert!(parse_duration("3 parsecs").is_err());
        assert!(parse_duration("1e9h").is_err());
    }

    #[test]
    fn rates_are_fps_or_max() {
        assert_eq!(parse_rate("30").unwrap(), TargetRate::Fps(30));
        assert_eq!(parse_rate("90fps").unwrap(), TargetRate::Fps(90));
        assert_eq!(parse_rate("MAX").unwrap(), TargetRate::Max);
        assert!(parse_rate("0").is_err());
        assert!(parse_rate("fast").is_err());
    }

    #[test]
    fn presets_are_parsed_by_their_contract_names() {
        assert_eq!(
            parse_preset("stress-1080p").unwrap(),
            SensorPreset::Stress1080p
        );
        let err = parse_preset("kinect").unwrap_err();
        assert!(err.contains("kinect-v1"), "{err}");
    }
}
