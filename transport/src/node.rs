//! A process's iceoryx2 node: the `[ipc]` prefix applied, the remains of dead fitroom
//! nodes removed, and the hops opened from their declarations.

use fitroom_shared_types::services::{IpcConfig, IpcConfigError, ServiceNames};
use iceoryx2::config::Config as Iceoryx2Config;
use iceoryx2::node::{Node, NodeBuilder, NodeState, NodeView};
use iceoryx2::prelude::{CallbackProgression, FileName, NodeName, SemanticString, ServiceName};

use crate::error::TransportError;
use crate::hops::Hop;
use crate::ports::{HopPayload, HopReader, HopWriter, ReaderRole};
use crate::{Ipc, Service};

/// The name every fitroom node starts with (dead-node cleanup touches only these).
const NODE_NAME_PREFIX: &str = "fitroom";

/// Checks `[ipc]` completely: [`IpcConfig::validate`] and the names iceoryx2 will form
/// from it.
pub fn validate_ipc(ipc: &IpcConfig) -> Result<(), IpcConfigError> {
    ipc.validate()?;
    let longest = ipc.service_names().measurements_consumed_event();
    if ServiceName::new(&longest).is_err() {
        return Err(IpcConfigError::Invalid {
            key: "service-root",
            problem: "is not a valid iceoryx2 service name".to_owned(),
        });
    }
    iceoryx2_config(ipc).map(|_| ())
}

/// The iceoryx2 configuration: iceoryx2's defaults with `ipc.iceoryx2-prefix` applied.
pub fn iceoryx2_config(ipc: &IpcConfig) -> Result<Iceoryx2Config, IpcConfigError> {
    let mut config = Iceoryx2Config::default();
    if !ipc.iceoryx2_prefix.is_empty() {
        config.global.prefix =
            FileName::new(ipc.iceoryx2_prefix.as_bytes()).map_err(|e| IpcConfigError::Invalid {
                key: "iceoryx2-prefix",
                problem: format!("not a valid file name ({e:?})"),
            })?;
    }
    Ok(config)
}

/// What [`remove_dead_nodes`] did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DeadNodeCleanup {
    /// Dead nodes whose stale resources were removed.
    pub removed: usize,
    /// Dead nodes whose resources could not be removed (permissions, another cleaner).
    pub failed: usize,
    /// Nodes that are alive.
    pub alive: usize,
}

/// Removes the stale shared memory and files of every dead node under `ipc`'s prefix
/// whose name starts with `name_prefix` (iceoryx2's dead-node cleanup), so a kiosk that
/// lost power, or a child that was killed, leaves nothing behind. Live nodes are counted,
/// not touched.
pub fn remove_dead_nodes(
    ipc: &IpcConfig,
    name_prefix: &str,
) -> Result<DeadNodeCleanup, TransportError> {
    remove_dead_nodes_of::<Ipc>(ipc, name_prefix)
}

fn remove_dead_nodes_of<S: Service>(
    ipc: &IpcConfig,
    name_prefix: &str,
) -> Result<DeadNodeCleanup, TransportError> {
    let config = iceoryx2_config(ipc)?;
    let mut report = DeadNodeCleanup::default();
    Node::<S>::list(&config, |state| {
        match state {
            NodeState::Alive(_) => report.alive += 1,
            NodeState::Dead(view) => {
                let ours = view
                    .details()
                    .as_ref()
                    .is_none_or(|d| d.name().as_str().starts_with(name_prefix));
                if ours {
                    match view.try_remove_stale_resources() {
                        Ok(()) => report.removed += 1,
                        Err(_) => report.failed += 1,
                    }
                }
            }
            NodeState::Inaccessible(_) | NodeState::Undefined(_) => {}
        }
        CallbackProgression::Continue
    })
    .map_err(|e| TransportError::node("cannot list the iceoryx2 nodes", e))?;
    Ok(report)
}

/// Removes the dead fitroom nodes' remains and logs what it did.
fn clean_up_dead_fitroom_nodes<S: Service>(ipc: &IpcConfig) {
    match remove_dead_nodes_of::<S>(ipc, NODE_NAME_PREFIX) {
        Ok(r) if r.removed + r.failed > 0 => tracing::info!(
            removed = r.removed,
            failed = r.failed,
            "removed the stale resources of dead nodes"
        ),
        Ok(_) => {}
        Err(e) => tracing::warn!("{e}"),
    }
}

/// Removes the one management file iceoryx2 keeps per prefix in `/dev/shm` (left there
/// by design). For a test's or a load test's private prefix, once everything of it
/// stopped.
///
/// # Safety
/// No process may still use the prefix of `ipc` (iceoryx2 does not check).
pub unsafe fn remove_prefix_management_file(ipc: &IpcConfig) -> Result<(), TransportError> {
    let config = iceoryx2_config(ipc)?;
    // SAFETY: the caller guarantees that nothing uses this prefix any more.
    unsafe { iceoryx2::testing::remove_global_mgmt_segment::<Ipc>(&config) }
        .map_err(|e| TransportError::node("cannot remove the prefix's management file", e))?;
    Ok(())
}

/// A process's node and the service names of its pipeline.
pub struct Transport<S: Service> {
    node: Node<S>,
    ipc: IpcConfig,
    names: ServiceNames,
}

impl<S: Service> std::fmt::Debug for Transport<S> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Transport")
            .field("service_root", &self.ipc.service_root)
            .field("iceoryx2_prefix", &self.ipc.iceoryx2_prefix)
            .finish_non_exhaustive()
    }
}

impl<S: Service> Transport<S> {
    /// Validates `ipc`, removes the remains of dead fitroom nodes and creates the node
    /// `node_name` (which should start with `fitroom`).
    pub fn open(ipc: &IpcConfig, node_name: &str) -> Result<Self, TransportError> {
        validate_ipc(ipc)?;
        let config = iceoryx2_config(ipc)?;
        clean_up_dead_fitroom_nodes::<S>(ipc);
        let name = NodeName::new(node_name)
            .map_err(|e| TransportError::node("invalid iceoryx2 node name", e))?;
        let node = NodeBuilder::new()
            .name(&name)
            .config(&config)
            .create::<S>()
            .map_err(|e| TransportError::node("cannot create the iceoryx2 node", e))?;
        Ok(Self {
            node,
            ipc: ipc.clone(),
            names: ipc.service_names(),
        })
    }

    #[must_use]
    pub fn ipc(&self) -> &IpcConfig {
        &self.ipc
    }

    #[must_use]
    pub fn names(&self) -> &ServiceNames {
        &self.names
    }

    /// Removes the remains of dead fitroom nodes now (a reader that died while a writer
    /// waited for it).
    pub fn clean_up_dead_nodes(&self) {
        clean_up_dead_fitroom_nodes::<S>(&self.ipc);
    }

    /// The writing end of `hop`; `initial_len` is the slice length a dynamic-slice hop
    /// is first sized for (ignored otherwise).
    pub fn writer<P: HopPayload + ?Sized, H: crate::ports::HopHeader>(
        &self,
        hop: Hop<P, H>,
        initial_len: usize,
    ) -> Result<HopWriter<S, P, H>, TransportError> {
        HopWriter::open(&self.node, &self.names, &self.ipc, hop, initial_len)
    }

    /// The reading end of `hop`: the pipeline's own reader (acknowledges in lossless
    /// mode) or a tap (only opens what exists, never acknowledges).
    pub fn reader<P: HopPayload + ?Sized, H: crate::ports::HopHeader>(
        &self,
        hop: Hop<P, H>,
        role: ReaderRole,
    ) -> Result<HopReader<S, P, H>, TransportError> {
        HopReader::open(&self.node, &self.names, &self.ipc, hop, role)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_prefix_reaches_iceoryx2() {
        let ipc = IpcConfig {
            iceoryx2_prefix: "fitroom_test_".to_owned(),
            ..IpcConfig::default()
        };
        assert_eq!(
            iceoryx2_config(&ipc).unwrap().global.prefix.to_string(),
            "fitroom_test_"
        );
    }

    #[test]
    fn validation_names_the_key() {
        assert!(validate_ipc(&IpcConfig::default()).is_ok());
        let bad = IpcConfig {
            iceoryx2_prefix: "a/b".to_owned(),
            ..IpcConfig::default()
        };
        let err = validate_ipc(&bad).unwrap_err().to_string();
        assert!(err.contains("ipc.iceoryx2-prefix"), "{err}");
    }
}
