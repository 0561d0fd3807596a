//! What the launcher's commands share about the pipeline's `[ipc]` and its children's
//! lifetime. It sits below the command line (`cli.rs`) and the commands (the kiosk, the
//! status view, the replay, the demo), so a command uses it without importing the
//! dispatcher that calls it; it imports only the configuration.

use std::time::Duration;

use fitroom_shared_types::services::IpcConfig;
use fitroom_transport::cli::IpcArgs;

use crate::config::FitroomConfig;

/// The effective `[ipc]` of a configuration with the command line applied.
pub(crate) fn effective_ipc(
    config: &FitroomConfig,
    overrides: &IpcArgs,
) -> anyhow::Result<IpcConfig> {
    let ipc = overrides.apply(config.ipc.clone())?;
    crate::instance_lock::check_lock_name(&ipc)?;
    Ok(ipc)
}

/// How long the children get to stop after SIGTERM before SIGKILL.
pub(crate) const SHUTDOWN_GRACE: Duration = Duration::from_millis(900);
