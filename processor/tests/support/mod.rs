//! Frames for the processor's integration tests and benchmarks: a real ANSUR II person
//! built by `fitroom_world::body`, rendered noise-free by its pinhole renderer, with
//! the joints where the synthetic middleware puts them.

#![allow(dead_code, clippy::unwrap_used)]

use bytemuck::Zeroable;
use fitroom_shared_types::{
    CameraIntrinsics, FrameHeader, FrameView, JOINT_COUNT, JointSample, SensorPreset,
    frame_payload_len, split_frame_mut,
};
use fitroom_world::anthropometry::{AnsurSubject, Sex, embedded_subject};
use fitroom_world::body::{Body, Pose};
use fitroom_world::geometry::Vec3;
use fitroom_world::render::{Renderer, Scene};
use nalgebra::Matrix3;

/// One rendered frame and the body that made it (in camera coordinates).
pub struct RenderedFrame {
    pub header: FrameHeader,
    pub payload: Vec<u16>,
    pub body: Body,
    pub subject: AnsurSubject,
}

impl RenderedFrame {
    pub fn view(&self) -> FrameView<'_> {
        FrameView::new(&self.header, &self.payload).unwrap()
    }

    pub fn intrinsics(&self) -> CameraIntrinsics {
        self.header.intrinsics
    }
}

pub const CAMERA_HEIGHT_MM: f32 = 1000.0;

/// Renders row `row` of the ANSUR II table of `sex` in `pose`, `distance_mm` in front of
/// a `preset` camera 1 m above the floor.
pub fn render(
    sex: Sex,
    row: usize,
    pose: Pose,
    preset: SensorPreset,
    distance_mm: f32,
) -> RenderedFrame {
    let subject = embedded_subject(sex, row).unwrap();
    let abduction_deg = pose.arm_abduction_deg(&subject);
    render_with_abduction(subject, abduction_deg, preset, distance_mm)
}

/// Like [`render`], with the arms `abduction_deg` from the body.
pub fn render_with_abduction(
    subject: AnsurSubject,
    abduction_deg: f32,
    preset: SensorPreset,
    distance_mm: f32,
) -> RenderedFrame {
    let intrinsics = preset.intrinsics();
    let scene = Scene {
        intrinsics,
        camera_height_mm: CAMERA_HEIGHT_MM,
        camera_tilt_deg: 0.0,
        subject_distance_mm: distance_mm,
        wall_distance_mm: distance_mm + 1500.0,
    };
    let body = Body::build_with_abduction(&subject, abduction_deg, 0.0).transformed(
        &Matrix3::identity(),
        Vec3::new(0.0, -CAMERA_HEIGHT_MM, distance_mm),
    );
    let renderer = Renderer::new(scene);
    let mut payload = vec![0u16; frame_payload_len(intrinsics.width, intrinsics.height)];
    {
        let (depth, labels) =
            split_frame_mut(&mut payload, intrinsics.width, intrinsics.height).unwrap();
        renderer.render(&body, 1, depth, labels);
    }
    let mut header = FrameHeader::zeroed();
    header.intrinsics = intrinsics;
    header.depth_unit_mm = 1.0;
    header.subject = 1;
    header.frame_id = 7;
    header.timestamp_us = 233_333;
    header.source_id = 2;
    let mut joints = [JointSample::default(); JOINT_COUNT];
    for (j, p) in joints.iter_mut().zip(&body.joints) {
        *j = JointSample {
            position_mm: [p.x, p.y, p.z],
            confidence: 1.0,
        };
    }
    header.joints = joints;
    RenderedFrame {
        header,
        payload,
        body,
        subject,
    }
}

/// A typical adult man in A-pose, 3 m in front of `preset`.
pub fn typical(preset: SensorPreset) -> RenderedFrame {
    render(Sex::Male, 0, Pose::APose, preset, 3000.0)
}

/// The frames `fitroom loadtest` sends: the synthetic sensor in its `cycle` mode with its
/// defaults (Kinect v1 640×480, a man 3 m away, Kinect-class noise, quantisation, edge
/// faults and joint errors; seed 1), one header and payload per frame of the cycle (90).
pub fn sensor_cycle() -> Vec<(FrameHeader, Vec<u16>)> {
    use fitroom_world::synthetic::{RenderMode, SyntheticConfig, SyntheticSensor};
    let config = SyntheticConfig {
        mode: RenderMode::Cycle,
        ..SyntheticConfig::default()
    };
    let k = config.preset.intrinsics();
    let mut sensor = SyntheticSensor::new(config.clone()).unwrap();
    (0..u64::from(config.cycle_frames))
        .map(|f| {
            let mut header = FrameHeader::zeroed();
            let mut payload = vec![0u16; frame_payload_len(k.width, k.height)];
            let (depth, labels) = split_frame_mut(&mut payload, k.width, k.height).unwrap();
            assert!(sensor.render_frame(f, &mut header, depth, labels).unwrap());
            (header, payload)
        })
        .collect()
}

/// Frame `frame` of the synthetic sensor `config` describes (Kinect v1), and the sensor
/// (for its truth and its later frames).
pub fn synthetic_frame(
    config: fitroom_world::synthetic::SyntheticConfig,
    frame: u64,
) -> (
    FrameHeader,
    Vec<u16>,
    fitroom_world::synthetic::SyntheticSensor,
) {
    let mut sensor = fitroom_world::synthetic::SyntheticSensor::new(config).unwrap();
    let k = SensorPreset::KinectV1.intrinsics();
    let mut payload = vec![0u16; frame_payload_len(k.width, k.height)];
    let mut header = FrameHeader::zeroed();
    {
        let (depth, labels) = split_frame_mut(&mut payload, k.width, k.height).unwrap();
        assert!(
            sensor
                .render_frame(frame, &mut header, depth, labels)
                .unwrap()
        );
    }
    (header, payload, sensor)
}
