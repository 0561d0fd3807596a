//! What the launcher's commands share about the pipeline's `[ipc]` and its children's
//! lifetime. It lives below the command line ([`crate::cli`]) and the commands
//! ([`crate::kiosk`], [`crate::status`], the replay, the demo), so each command can use it
//! without importing the dispatcher that calls it.

use std::time::Duration;

use fitroom_shared_types::services::IpcConfig;
use fitroom_transport::cli::IpcArgs;

use crate::config::FitroomConfig;

/// The effective `[ipc]` of a configuration with the command line applied.
pub(crate) fn effective_ipc(
    config: &FitroomConfig,
    overrides: &IpcArgs,
) -> anyhow::Result<IpcConfig> {
    overrides.apply(config.ipc.clone())
}

/// How long the children get to stop after SIGTERM before SIGKILL.
pub(crate) const SHUTDOWN_GRACE: Duration = Duration::from_millis(900);
