//! The one owner of fitroom's wire facts, shared by the producer, processor, consumer
//! and any simulator: the skeleton and coordinates (contract 1), the shared-memory frame
//! layout, the per-frame measurement, the simulator parameters (contract 3), service
//! names and format versions.
//!
//! It depends on nothing heavy, so a simulator links only this crate and iceoryx2.

pub mod camera;
pub mod config_file;
pub mod frame;
pub mod joints;
pub mod measurement;
pub mod parameters;
pub mod services;
pub mod status;
pub mod versions;

pub use camera::{CameraIntrinsics, SensorPreset};
pub use frame::{
    FRAME_FLAG_END_OF_STREAM, FRAME_FLAG_FLOOR, FRAME_FLAG_GRAVITY, FloorPlane, FrameHeader,
    FrameView, JointSample, PayloadSizeError, frame_payload_len, split_frame, split_frame_mut,
};
pub use joints::{BONE_COUNT, Bone, JOINT_COUNT, Joint};
pub use measurement::{
    FloorSource, FrameMeasurement, LAYOUT1_MEASURE_COUNT, MEASURE_COUNT,
    MEASUREMENT_FLAG_END_OF_STREAM, MEASUREMENT_FLAGS_FROM_TURN, Measure, NoSphereReason,
    NotMeasuredReason, RadiusBound, RejectReason, Sphere, SphereMeasurement,
};
pub use parameters::{
    CapsuleParameters, SimulationParameters, SimulationParametersJson, SimulationParametersV2,
    SphereParameters, ZScale,
};
pub use services::{DEFAULT_SERVICE_ROOT, ServiceNames};
pub use versions::{PARAMETERS_FORMAT, PARAMETERS_VERSION, RECORDING_FORMAT, RECORDING_VERSION};
