//! `fitroom record`: writes a contract-2 recording of the synthetic sensor, with
//! `truth.json`, reproducible to the byte for a given seed.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::Context;
use fitroom_producer::recording::RecordingWriter;
use fitroom_producer::source::FrameSource;
use fitroom_shared_types::{FrameHeader, SensorPreset};
use fitroom_world::anthropometry::Sex;
use fitroom_world::body::{BodyFamily, Clothing, Pose};
use fitroom_world::faults::SensorFaults;
use fitroom_world::preview::{self, PreviewFrame};
use fitroom_world::synthetic::{SyntheticConfig, SyntheticSensor};

/// On or off.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Switch {
    On,
    Off,
}

/// Record the synthetic depth sensor: one real ANSUR II person in front of a pinhole
/// depth camera, written as a contract-2 recording with its ground truth.
#[derive(Clone, Debug, clap::Args)]
pub struct RecordArgs {
    /// Directory to create the recording in (camera.json, frames.jsonl, depth/,
    /// labels/, truth.json). Must not already hold a recording.
    #[arg(long)]
    pub out: PathBuf,
    /// Which ANSUR II table the subject comes from.
    #[arg(long, value_enum, default_value_t = Sex::Male)]
    pub sex: Sex,
    /// 0-based row of the subject in that table (4,082 men, 1,986 women).
    #[arg(long, default_value_t = 0)]
    pub row: usize,
    /// Which body: `primitive` (analytic solids built from every dimension of the ANSUR II
    /// row) or `mesh` (MakeHuman's realistic body fitted to the row's sex, stature, mass
    /// and muscularity, its truth measured on the mesh; a-pose only).
    #[arg(long, value_enum, default_value_t = BodyFamily::Primitive)]
    pub body: BodyFamily,
    /// Pose of the arms: a-pose (40°, calibration), t-pose, arms-down (hands on thighs).
    #[arg(long, value_enum, default_value_t = Pose::APose)]
    pub pose: Pose,
    /// Sensor preset: kinect-v1 (640×480), azure-nfov (640×576), azure-wfov (1024×1024),
    /// realsense-720p (1280×720), or stress-1080p (1920×1080: a load-test size, not a
    /// contract-1 sensor).
    #[arg(long, default_value_t = SensorPreset::KinectV1)]
    pub preset: SensorPreset,
    /// Distance from the camera to the subject, in mm.
    #[arg(long, default_value_t = 3000.0)]
    pub distance_mm: f32,
    /// Height of the camera above the floor, in mm.
    #[arg(long, default_value_t = 1000.0)]
    pub camera_height_mm: f32,
    /// Downward tilt of the camera from the horizontal, in degrees (a kiosk's sensor on
    /// top of its display: 5-25).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub camera_tilt_deg: f32,
    /// Write the floor plane into every frame (NiTE2-style `floor`: point and upward
    /// normal in camera coordinates), as a recorder of NiTE2's user tracker does.
    #[arg(long)]
    pub floor: bool,
    /// What the subject wears: `none`; an offset surface of loose clothing N mm outside
    /// the skin on the trunk, arms and legs (`20mm`; 0-60); a knee-length skirt flaring
    /// from the hips (`skirt`); or both (`20mm,skirt`). The depth and the user label
    /// cover the cloth; truth.json stays the body's.
    #[arg(long, default_value_t = Clothing::BARE)]
    pub clothing: Clothing,
    /// Number of frames to record (at 30 fps).
    #[arg(long, default_value_t = 30)]
    pub frames: u64,
    /// The sensor's faults (noise, quantisation, edge dropout, flying pixels, label
    /// errors, joint jitter/bias/loss, sway, breathing); off = exact geometry.
    #[arg(long, value_enum, default_value_t = Switch::On)]
    pub noise: Switch,
    /// Seed of every random fault: the same seed writes the same bytes.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Also write preview.png into the recording: the first frame in false colour
    /// (the subject on the turbo map from its own nearest to its farthest depth, 2nd to
    /// 98th percentile: red = near to blue = far, so the body's relief shows; the room in
    /// grey, lighter = nearer; no reading black), the skeleton in white lines, the joints
    /// as magenta dots, the true collision spheres as white circles, and to the right a
    /// legend: the colour bar with its depths in mm.
    #[arg(long)]
    pub preview: bool,
}

impl RecordArgs {
    /// The synthetic sensor these arguments describe.
    #[must_use]
    pub fn sensor_config(&self) -> SyntheticConfig {
        SyntheticConfig {
            preset: self.preset,
            subject_distance_mm: self.distance_mm,
            camera_height_mm: self.camera_height_mm,
            camera_tilt_deg: self.camera_tilt_deg,
            wall_distance_mm: self.distance_mm + 1500.0,
            report_floor: self.floor,
            clothing: self.clothing,
            body: self.body,
            sex: self.sex,
            row: self.row,
            pose: self.pose,
            seed: self.seed,
            faults: match self.noise {
                Switch::On => SensorFaults::default(),
                Switch::Off => SensorFaults::none(),
            },
            frame_limit: Some(self.frames),
            ..SyntheticConfig::default()
        }
    }
}

/// Writes the recording `args` describe.
pub fn run(args: &RecordArgs) -> anyhow::Result<()> {
    let config = args.sensor_config();
    let fps = config.fps;
    let mut sensor = SyntheticSensor::new(config).context("cannot set up the synthetic sensor")?;
    let k = sensor.intrinsics();
    let mut writer = RecordingWriter::create(&args.out, k, 1.0, fps)
        .with_context(|| format!("cannot create a recording in {}", args.out.display()))?;
    if let Some(truth) = sensor.truth() {
        writer
            .write_truth(truth)
            .context("cannot write truth.json")?;
    }
    let mut header = FrameHeader::default();
    let mut depth = vec![0u16; k.pixel_count()];
    let mut labels = vec![0u8; k.pixel_count()];
    let started = Instant::now();
    let mut last_report = started;
    while sensor.next_frame(&mut header, &mut depth, &mut labels)? {
        writer.write_frame(&header, &depth, &labels)?;
        if args.preview && writer.frame_count() == 1 {
            let path = args.out.join("preview.png");
            let radii = sensor.truth().map(|t| t.sphere_radius_mm.0);
            let frame = PreviewFrame {
                intrinsics: k,
                depth: &depth,
                depth_unit_mm: header.depth_unit_mm,
                labels: &labels,
                subject: u8::try_from(header.subject).unwrap_or(0),
                joints: &header.joints,
                sphere_radius_mm: radii.as_ref(),
            };
            preview::write(&path, &frame)?;
            eprintln!("{}", preview_note(&path));
        }
        if last_report.elapsed() >= Duration::from_secs(1) {
            last_report = Instant::now();
            eprintln!(
                "record: {} of {} frames ({:.0} frames/s)",
                writer.frame_count(),
                args.frames,
                writer.frame_count() as f64 / started.elapsed().as_secs_f64()
            );
        }
    }
    let count = writer.finish()?;
    eprintln!(
        "record: wrote {count} frames to {} in {:.1} s",
        args.out.display(),
        started.elapsed().as_secs_f64()
    );
    Ok(())
}

/// What `record --preview` says about the picture it wrote: where, and how to read it.
fn preview_note(path: &std::path::Path) -> String {
    format!(
        "record: wrote {} (frame 1: subject red = near to blue = far over its own depth \
         range, in mm on the legend at the right; room grey, no reading black; skeleton \
         white, joints magenta, true collision spheres white circles)",
        path.display()
    )
}
