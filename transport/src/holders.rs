//! Who holds the ports of a service: each port's node, its process id, name and
//! executable (iceoryx2's node and port listings). Used to name the program that holds a
//! slot the pipeline needs (an error that says only `ExceedsMaxSupportedSubscribers`
//! leaves the operator guessing), and by the launcher to spot a writer that is not one of
//! its children.

use std::collections::BTreeMap;
use std::fmt;

use iceoryx2::config::Config as Iceoryx2Config;
use iceoryx2::identifiers::UniqueNodeId;
use iceoryx2::node::{Node, NodeState, NodeView as _};
use iceoryx2::prelude::CallbackProgression;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory;

use crate::Service;
use crate::ports::{HopHeader, HopPayload};

/// One process holding ports of a service.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PortHolder {
    /// Its process id (`None` when iceoryx2 cannot tell).
    pub pid: Option<i32>,
    /// Its iceoryx2 node's name (empty when unnamed or unknown).
    pub node_name: String,
    /// The executable that created the node (empty when unknown).
    pub executable: String,
    /// How many of the service's ports of that kind it holds.
    pub ports: usize,
}

impl fmt::Display for PortHolder {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.pid {
            Some(pid) => write!(f, "pid {pid}")?,
            None => write!(f, "an unknown process")?,
        }
        write!(f, " (node `{}`", self.node_name)?;
        if !self.executable.is_empty() {
            write!(f, ", executable `{}`", self.executable)?;
        }
        write!(
            f,
            "): {} port{}",
            self.ports,
            if self.ports == 1 { "" } else { "s" }
        )
    }
}

/// The kind of port.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PortKind {
    Publishers,
    Subscribers,
}

/// The processes holding `kind` ports of the service `factory` opened, by pid.
pub(crate) fn holders<S: Service, P: HopPayload + ?Sized, H: HopHeader>(
    config: &Iceoryx2Config,
    factory: &PortFactory<S, P, H>,
    kind: PortKind,
) -> Vec<PortHolder> {
    use iceoryx2::service::port_factory::PortFactory as _;
    let mut nodes: Vec<UniqueNodeId> = Vec::new();
    let dynamic = factory.dynamic_config();
    match kind {
        PortKind::Publishers => dynamic.list_publishers(|p| {
            nodes.push(p.node_id);
            CallbackProgression::Continue
        }),
        PortKind::Subscribers => dynamic.list_subscribers(|s| {
            nodes.push(s.node_id);
            CallbackProgression::Continue
        }),
    }
    describe_nodes::<S>(config, &nodes)
}

/// One [`PortHolder`] per process among the nodes `ports` (one entry per port).
fn describe_nodes<S: Service>(config: &Iceoryx2Config, ports: &[UniqueNodeId]) -> Vec<PortHolder> {
    let mut names: BTreeMap<u128, (String, String)> = BTreeMap::new();
    let _ = Node::<S>::list(config, |state| {
        let view_details = match &state {
            NodeState::Alive(view) => Some((view.id().value(), view.details().clone())),
            NodeState::Dead(view) => Some((view.id().value(), view.details().clone())),
            NodeState::Inaccessible(_) | NodeState::Undefined(_) => None,
        };
        if let Some((id, Some(details))) = view_details {
            names.insert(
                id,
                (
                    details.name().as_str().to_owned(),
                    details.executable().to_string(),
                ),
            );
        }
        CallbackProgression::Continue
    });
    let mut by_process: Vec<PortHolder> = Vec::new();
    for node in ports {
        let pid = node.pid::<S>().ok().map(|p| p.value());
        let (node_name, executable) = names.get(&node.value()).cloned().unwrap_or_default();
        match by_process
            .iter_mut()
            .find(|h| h.pid == pid && h.node_name == node_name)
        {
            Some(h) => h.ports += 1,
            None => by_process.push(PortHolder {
                pid,
                node_name,
                executable,
                ports: 1,
            }),
        }
    }
    by_process
}

/// The sentence an error about a full service adds: who holds its `kind` slots.
pub(crate) fn slots_taken_hint(limit: usize, kind: PortKind, holders: &[PortHolder]) -> String {
    let (what, key) = match kind {
        PortKind::Publishers => ("publisher", "ipc.max-publishers"),
        PortKind::Subscribers => ("subscriber", "ipc.max-subscribers"),
    };
    let who = if holders.is_empty() {
        "nobody iceoryx2 can name".to_owned()
    } else {
        holders
            .iter()
            .map(ToString::to_string)
            .collect::<Vec<_>>()
            .join("; ")
    };
    format!(
        " (every {what} slot of the service ({limit}) is taken, held by {who}. A program \
         other than the kiosk's processes that holds one locks the kiosk out: stop it (the \
         kiosk's process is restarted and takes its place back), or raise {key} when the \
         kiosk's own readers need more)"
    )
}
