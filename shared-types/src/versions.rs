//! Format names and versions of everything fitroom writes for other programs.

/// `camera.json`'s `format` (contract 2).
pub const RECORDING_FORMAT: &str = "fitroom-recording";
/// `camera.json`'s `version` (contract 2).
pub const RECORDING_VERSION: u32 = 1;
/// Contract 3's `format`.
pub const PARAMETERS_FORMAT: &str = "fitroom-simulation-parameters";
/// Contract 3's `version`.
pub const PARAMETERS_VERSION: u32 = 1;
