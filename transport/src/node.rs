//! A process's iceoryx2 node: the `[ipc]` prefix applied, the remains of dead fitroom
//! nodes removed, and the hops opened from their declarations.

use fitroom_shared_types::services::{IpcConfig, IpcConfigError, ServiceNames};
use iceoryx2::config::Config as Iceoryx2Config;
use iceoryx2::node::{Node, NodeBuilder, NodeState, NodeView};
use iceoryx2::prelude::{CallbackProgression, FileName, NodeName, SemanticString, ServiceName};

use crate::error::TransportError;
use crate::hops::Hop;
use crate::ports::{HopPayload, HopPorts, HopReader, HopWriter, ReaderRole};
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
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct DeadNodeCleanup {
    /// Dead nodes whose stale resources were removed.
    pub removed: usize,
    /// Dead nodes whose resources could not be removed (permissions, another cleaner).
    pub failed: usize,
    /// Nodes that are alive.
    pub alive: usize,
    /// Why the failed ones failed (iceoryx2's error names, each once).
    pub causes: Vec<String>,
    /// The zero-byte segments of interrupted creations removed first.
    pub unsized_segments: Vec<std::path::PathBuf>,
}

/// Removes the stale shared memory and files of every dead node under `ipc`'s prefix
/// whose name starts with `name_prefix` (iceoryx2's dead-node cleanup), so a kiosk that
/// lost power, or a child that was killed, leaves nothing behind. Live nodes are counted,
/// not touched. The prefix's unsized segments go first ([`remove_unsized_segments`]),
/// whoever left them: the cleanup would wait on them forever.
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
    let mut report = DeadNodeCleanup {
        // First: iceoryx2's cleanup opens the dead nodes' segments, and waits forever on
        // one left at zero bytes.
        unsized_segments: remove_unsized_segments(ipc)?,
        ..DeadNodeCleanup::default()
    };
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
                        // Another cleaner (one that was itself interrupted, or another
                        // process right now) got there first; iceoryx2's own blocking
                        // cleanup counts this as done too.
                        Err(iceoryx2::node::NodeCleanupFailure::ResourcesAlreadyCleanedUp) => {}
                        Err(e) => {
                            report.failed += 1;
                            let cause = format!("{e:?}");
                            if !report.causes.contains(&cause) {
                                report.causes.push(cause);
                            }
                        }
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
fn clean_up_dead_fitroom_nodes<S: Service>(ipc: &IpcConfig) -> usize {
    match remove_dead_nodes_of::<S>(ipc, NODE_NAME_PREFIX) {
        Ok(r) if r.failed > 0 => {
            tracing::warn!(
                removed = r.removed,
                failed = r.failed,
                causes = ?r.causes,
                "could not remove the stale resources of every dead node"
            );
            r.removed
        }
        Ok(r) if r.removed > 0 => {
            tracing::info!(
                removed = r.removed,
                "removed the stale resources of dead nodes"
            );
            r.removed
        }
        Ok(_) => 0,
        Err(e) => {
            tracing::warn!("{e}");
            0
        }
    }
}

/// Removes (and logs) the remains of the dead fitroom nodes under `ipc`'s prefix;
/// returns how many were removed.
pub fn clean_up_dead_nodes(ipc: &IpcConfig) -> usize {
    clean_up_dead_fitroom_nodes::<Ipc>(ipc)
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

/// Removes the services of `ipc`'s pipeline that a process left half-created (killed
/// while it created them): iceoryx2 reports those as `HangsInCreation` (or corrupted) to
/// every later open, start after start, and dead-node cleanup does not remove them. Each
/// of the pipeline's services is probed with iceoryx2's own open; a broken one is removed
/// with iceoryx2's forced service removal. Returns the names removed.
///
/// Only the launcher calls this, while it holds the pipeline's single-instance lock:
/// before it starts its processes, and before it restarts one while the others run. A
/// service that a live process is creating right now is not taken for a broken one:
/// iceoryx2 reports `HangsInCreation` only after waiting its creation timeout (1 s by
/// default) for the creator to finish, so a probe of it waits at most that long; and
/// a service that never finished its creation has no port any process could be using.
pub fn remove_broken_services(ipc: &IpcConfig) -> Result<Vec<String>, TransportError> {
    use iceoryx2::service::builder::event::EventOpenError;
    use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenError;
    use iceoryx2::service::internal::ServiceInternal as _;
    use iceoryx2::service::messaging_pattern::MessagingPattern;

    let config = iceoryx2_config(ipc)?;
    let names = ipc.service_names();
    let node = NodeBuilder::new()
        .name(
            &NodeName::new("fitroom-launcher-check")
                .map_err(|e| TransportError::node("invalid iceoryx2 node name", e))?,
        )
        .config(&config)
        .create::<Ipc>()
        .map_err(|e| TransportError::node("cannot create the iceoryx2 node", e))?;
    let services = pipeline_services(&names);
    // The hang is reported before any type or setting is compared, so a probe with any
    // payload type tells a half-created service from a healthy one.
    let broken = |name: &ServiceName, pattern: MessagingPattern| -> bool {
        let probe = match pattern {
            MessagingPattern::Event => match node.service_builder(name).event().open() {
                Ok(_) => Ok(()),
                Err(e) => Err(matches!(
                    e,
                    EventOpenError::HangsInCreation | EventOpenError::ServiceInCorruptedState
                )),
            },
            _ => match node.service_builder(name).publish_subscribe::<u64>().open() {
                Ok(_) => Ok(()),
                Err(e) => Err(matches!(
                    e,
                    PublishSubscribeOpenError::HangsInCreation
                        | PublishSubscribeOpenError::ServiceInCorruptedState
                )),
            },
        };
        matches!(probe, Err(true))
    };
    // A round finalises and force-removes every service that hangs; a removal can leave
    // another service of the pipeline (or the same one, rebuilt from leftovers) hanging,
    // so rounds repeat until a probe finds none, a few at most.
    let mut removed: Vec<String> = Vec::new();
    for _round in 0..4 {
        // An unsized segment would make the probe itself wait forever.
        remove_unsized_segments(ipc)?;
        let mut found = false;
        for (name, pattern) in &services {
            let service_name = ServiceName::new(name)
                .map_err(|e| TransportError::hop("invalid service name", name, e))?;
            if !broken(&service_name, *pattern) {
                continue;
            }
            found = true;
            finalize_static_config(&config, &service_name, *pattern);
            // SAFETY: no fitroom process of this pipeline runs (see the function's
            // contract), and a half-created service has no port anyone could be using.
            if let Err(e) =
                unsafe { Ipc::__internal_force_remove_service(&service_name, &config, *pattern) }
            {
                return Err(TransportError::hop(
                    "cannot remove the half-created service",
                    name,
                    e,
                ));
            }
            if !removed.contains(name) {
                tracing::warn!(service = name.as_str(), "removed a half-created service");
                removed.push(name.clone());
            }
        }
        if !found {
            break;
        }
        // The dead nodes' ports of the removed services go too.
        let _ = clean_up_dead_fitroom_nodes::<Ipc>(ipc);
    }
    Ok(removed)
}

/// Every service of the pipeline, with its messaging pattern.
fn pipeline_services(
    names: &ServiceNames,
) -> Vec<(
    String,
    iceoryx2::service::messaging_pattern::MessagingPattern,
)> {
    use iceoryx2::service::messaging_pattern::MessagingPattern;
    let mut services = Vec::new();
    let parameters = crate::PARAMETERS_LAYOUT_HOPS;
    for decl in [crate::FRAMES.decl, crate::MEASUREMENTS.decl]
        .into_iter()
        .chain(parameters)
        .chain([
            // A child killed while it created its status service would leave that one
            // half-created or unsized just the same.
            crate::STATUS_LAUNCHER.decl,
            crate::STATUS_PRODUCER.decl,
            crate::STATUS_PROCESSOR.decl,
            crate::STATUS_CONSUMER.decl,
        ])
    {
        services.push(((decl.service)(names), MessagingPattern::PublishSubscribe));
        services.push(((decl.ready)(names), MessagingPattern::Event));
        if let Some((data, ready)) = decl.consumed {
            services.push((data(names), MessagingPattern::PublishSubscribe));
            services.push((ready(names), MessagingPattern::Event));
        }
    }
    services
}

/// The start of the names iceoryx2 gives the static config of service `name` in the
/// service directory: the prefix and the service's hash.
fn static_config_stem(
    config: &Iceoryx2Config,
    name: &ServiceName,
    pattern: iceoryx2::service::messaging_pattern::MessagingPattern,
) -> String {
    let hash = iceoryx2::service::service_hash::ServiceHash::new::<
        <Ipc as iceoryx2::service::Service>::ServiceNameHasher,
    >(name, pattern);
    format!("{}{}", config.global.prefix, hash.as_str())
}

/// Removes the zero-byte segments of `ipc`'s prefix in `/dev/shm` that no process has
/// open, and returns their paths (each removal is logged with the file's path).
///
/// iceoryx2 0.10 creates each segment (`shm_open`) before it sizes it; a process killed
/// in between leaves a segment of zero bytes, and every later open of it — iceoryx2's
/// own dead-node cleanup included — then waits for it forever (its retry for a
/// zero-sized mapping has no deadline): a start, a shutdown and a restart would hang on
/// it without a word. A live creator holds the segment open until it has sized it, so
/// one that nobody holds is abandoned (the race is reasoned out in
/// `unsized_segments.rs`). Only iceoryx2's segment names under the prefix are looked at,
/// whichever program's node left them: the prefix is shared with the programs on it.
pub fn remove_unsized_segments(ipc: &IpcConfig) -> Result<Vec<std::path::PathBuf>, TransportError> {
    let config = iceoryx2_config(ipc)?;
    Ok(crate::unsized_segments::remove_unsized_in(
        std::path::Path::new(crate::unsized_segments::SHM_DIR),
        &config.global.prefix.to_string(),
    ))
}

/// A creation interrupted before iceoryx2 finalised the service's static config leaves
/// that file with its initial permissions (owner read-write), and iceoryx2 then neither
/// reads nor removes it (it counts as "still being created"). Giving it iceoryx2's final
/// permissions (owner read) lets iceoryx2's own forced removal read it and remove the
/// whole service: its dynamic segment, ports and static config.
fn finalize_static_config(
    config: &Iceoryx2Config,
    name: &ServiceName,
    pattern: iceoryx2::service::messaging_pattern::MessagingPattern,
) {
    use std::os::unix::fs::PermissionsExt as _;
    let stem = static_config_stem(config, name, pattern);
    let dir = config.global.service_dir().to_string();
    let Ok(entries) = std::fs::read_dir(&dir) else {
        return;
    };
    for entry in entries.flatten() {
        let file = entry.file_name();
        let file = file.to_string_lossy();
        if !file.starts_with(&stem) {
            continue;
        }
        let path = entry.path();
        if let Ok(meta) = std::fs::symlink_metadata(&path)
            && meta.is_file()
            && meta.permissions().mode() & 0o777 == 0o600
            && let Err(e) = std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o400))
        {
            tracing::warn!("cannot finalise {}: {e}", path.display());
        }
    }
}

/// The size iceoryx2 0.10 gives its per-prefix management file in `/dev/shm`.
const GLOBAL_MGMT_FILE_BYTES: u64 = 16;

/// How long a management file of the wrong size is watched before it counts as truncated:
/// iceoryx2 creates the file and sizes it straight after, so another process starting on
/// the prefix at that moment (the launcher's children do) sees it empty for microseconds.
/// A truncated file stays the wrong size.
const GLOBAL_MGMT_SETTLE: std::time::Duration = std::time::Duration::from_millis(200);

/// iceoryx2's per-prefix management files (`/dev/shm/<prefix>…node.<version>.global_mgmt`,
/// mode 0666, left there by design): one truncated, or created by another user, makes
/// every process on the prefix block at start-up without a word. Checked before the node
/// is created, so the kiosk says which file is wrong instead of hanging.
pub fn check_prefix_files(ipc: &IpcConfig) -> Result<(), TransportError> {
    use std::os::unix::fs::MetadataExt as _;
    let prefix = if ipc.iceoryx2_prefix.is_empty() {
        "iox2_"
    } else {
        ipc.iceoryx2_prefix.as_str()
    };
    let Ok(entries) = std::fs::read_dir("/dev/shm") else {
        return Ok(());
    };
    // SAFETY: geteuid(2) has no preconditions and cannot fail.
    let me = unsafe { libc::geteuid() };
    for entry in entries.flatten() {
        let name = entry.file_name();
        let name = name.to_string_lossy();
        if !name.starts_with(prefix) || !name.ends_with(".global_mgmt") {
            continue;
        }
        let path = entry.path();
        let Ok(meta) = std::fs::symlink_metadata(&path) else {
            continue;
        };
        let problem = if !meta.file_type().is_file() {
            Some("is not a regular file".to_owned())
        } else if meta.uid() != me {
            Some(format!(
                "belongs to user {} (this process runs as {me}): another user created it",
                meta.uid()
            ))
        } else {
            settled_wrong_size(&path, meta.len()).map(|len| {
                format!(
                    "is {len} bytes instead of {GLOBAL_MGMT_FILE_BYTES} (truncated or not iceoryx2's)"
                )
            })
        };
        if let Some(problem) = problem {
            return Err(TransportError::PrefixFile {
                path: path.display().to_string(),
                problem,
            });
        }
    }
    Ok(())
}

/// The size of the management file at `path` (now `len` bytes) if it is still not
/// [`GLOBAL_MGMT_FILE_BYTES`] after [`GLOBAL_MGMT_SETTLE`]; `None` once it is (or the file
/// went).
fn settled_wrong_size(path: &std::path::Path, mut len: u64) -> Option<u64> {
    let deadline = std::time::Instant::now() + GLOBAL_MGMT_SETTLE;
    while len != GLOBAL_MGMT_FILE_BYTES {
        if std::time::Instant::now() >= deadline {
            return Some(len);
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
        len = std::fs::symlink_metadata(path).ok()?.len();
    }
    None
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
        Self::open_node(ipc, node_name, true)
    }

    /// Like [`Self::open`], but leaves dead nodes alone: an observer (`fitroom status`)
    /// that must not race the launcher's own clean-up of a child that just died.
    pub fn open_observer(ipc: &IpcConfig, node_name: &str) -> Result<Self, TransportError> {
        Self::open_node(ipc, node_name, false)
    }

    fn open_node(ipc: &IpcConfig, node_name: &str, clean_up: bool) -> Result<Self, TransportError> {
        validate_ipc(ipc)?;
        check_prefix_files(ipc)?;
        let config = iceoryx2_config(ipc)?;
        if clean_up {
            let _ = clean_up_dead_fitroom_nodes::<S>(ipc);
        }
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
        let _ = clean_up_dead_fitroom_nodes::<S>(&self.ipc);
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

    /// How many writers and readers `hop` has now (`None`: nobody created it yet). Opens
    /// the service without asking for any setting, so it never disturbs the pipeline; an
    /// error says why the service cannot be opened (e.g. a half-created one).
    pub fn ports_of<P: HopPayload + ?Sized, H: crate::ports::HopHeader>(
        &self,
        hop: Hop<P, H>,
    ) -> Result<Option<HopPorts>, TransportError> {
        crate::ports::ports_of(&self.node, &self.names, hop)
    }

    /// The processes holding `kind` ports of `hop`'s service now, with their pids and
    /// node names (`None`: nobody created it yet); opens it as [`Self::ports_of`] does.
    pub fn holders_of<P: HopPayload + ?Sized, H: crate::ports::HopHeader>(
        &self,
        hop: Hop<P, H>,
        kind: crate::PortKind,
    ) -> Result<Option<Vec<crate::PortHolder>>, TransportError> {
        crate::ports::holders_of(&self.node, &self.names, hop, kind)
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
    fn a_management_file_being_sized_is_waited_for_and_a_truncated_one_is_refused() {
        // A process starting on the prefix while another creates its management file
        // (created empty, sized at once) saw it empty and refused to start: a flake of
        // the kiosk tests under load.
        let prefix = format!("fitroomt{}mgmt_", std::process::id());
        let path =
            std::path::PathBuf::from(format!("/dev/shm/{prefix}test_node.0_10_0.global_mgmt"));
        let ipc = IpcConfig {
            iceoryx2_prefix: prefix.clone(),
            ..IpcConfig::default()
        };
        std::fs::write(&path, b"").unwrap();
        let sizer = {
            let path = path.clone();
            std::thread::spawn(move || {
                std::thread::sleep(std::time::Duration::from_millis(20));
                std::fs::write(&path, [0u8; 16]).unwrap();
            })
        };
        let being_sized = check_prefix_files(&ipc);
        sizer.join().unwrap();
        std::fs::write(&path, [0u8; 3]).unwrap();
        let truncated = check_prefix_files(&ipc);
        std::fs::remove_file(&path).unwrap();
        assert!(being_sized.is_ok(), "{being_sized:?}");
        let err = truncated.unwrap_err().to_string();
        assert!(err.contains("3 bytes instead of 16"), "{err}");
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

    /// Every segment iceoryx2 creates for a service and its ports is named as
    /// `unsized_segments.rs` expects (so its zero-byte leftovers are found), and a sized one is
    /// never taken for abandoned.
    #[test]
    fn real_segments_are_recognised_and_sized_ones_left_alone() {
        let ipc = IpcConfig {
            service_root: format!("segtest{}", std::process::id()),
            iceoryx2_prefix: format!("fitroom_segtest{}_", std::process::id()),
            ..IpcConfig::default()
        };
        let config = iceoryx2_config(&ipc).unwrap();
        let names = ipc.service_names();
        let segments = || -> Vec<String> {
            std::fs::read_dir(crate::unsized_segments::SHM_DIR)
                .unwrap()
                .flatten()
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|f| f.starts_with(&ipc.iceoryx2_prefix) && !f.ends_with(".global_mgmt"))
                .collect()
        };
        {
            let node = NodeBuilder::new().config(&config).create::<Ipc>().unwrap();
            let event = node
                .service_builder(&ServiceName::new(&names.frames_event()).unwrap())
                .event()
                .create()
                .unwrap();
            let _listener = event.listener_builder().create().unwrap();
            let _notifier = event.notifier_builder().create().unwrap();
            let data = node
                .service_builder(&ServiceName::new(&names.frames()).unwrap())
                .publish_subscribe::<u64>()
                .create()
                .unwrap();
            let _subscriber = data.subscriber_builder().create().unwrap();
            let _publisher = data.publisher_builder().create().unwrap();
            let found = segments();
            for kind in [".dynamic", ".data", ".connection", ".event_mgmt"] {
                assert!(
                    found.iter().any(|f| f.ends_with(kind)),
                    "no {kind} segment: {found:?}"
                );
            }
            for file in &found {
                assert!(
                    crate::unsized_segments::is_segment_of(file, &ipc.iceoryx2_prefix),
                    "{file} is not recognised as a segment"
                );
            }
            let removed = remove_unsized_segments(&ipc).unwrap();
            assert!(removed.is_empty(), "{removed:?}");
        }
        assert!(segments().is_empty(), "{:?}", segments());
        // SAFETY: the node and services above are gone and the prefix is this test's own.
        unsafe { remove_prefix_management_file(&ipc) }.unwrap();
    }
}
