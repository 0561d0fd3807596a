//! The shared-memory side of `fitroom view` (thin shell): the status services, read as
//! `fitroom status` reads them, and the kiosk's contract-3 service, followed as a
//! simulator would (`ReaderRole::Simulator`: opens only what exists, never acknowledges,
//! so the kiosk's settings stand). Everything here only reads.

use std::time::{Duration, Instant};

use fitroom_shared_types::SimulationParametersV2;
use fitroom_shared_types::services::IpcConfig;
use fitroom_transport::status::unix_ms_now;
use fitroom_transport::{HopReader, Ipc, ReaderRole, SIMULATION_PARAMETERS_V2};

use crate::status::{KioskStatus, StatusReader, assemble};

/// How often a missing parameters service is looked for again.
const REOPEN_EVERY: Duration = Duration::from_secs(1);

/// After this long without a writer the parameters service is let go and opened anew
/// (the kiosk stopped; a new one creates it again).
const NO_WRITER_REOPEN: Duration = Duration::from_secs(3);

/// The kiosk as `fitroom view` reads it.
pub(crate) struct KioskFollower {
    ipc: IpcConfig,
    status: StatusReader,
    parameters: Option<HopReader<Ipc, SimulationParametersV2, ()>>,
    last_open_attempt: Option<Instant>,
    without_writer_since: Option<Instant>,
    last_key: Option<(u64, u64, u32)>,
}

impl KioskFollower {
    pub(crate) fn open(ipc: &IpcConfig) -> anyhow::Result<Self> {
        Ok(Self {
            ipc: ipc.clone(),
            status: StatusReader::open(ipc)?,
            parameters: None,
            last_open_attempt: None,
            without_writer_since: None,
            last_key: None,
        })
    }

    /// The processes' state now, from the status services' last documents.
    pub(crate) fn status(&mut self) -> KioskStatus {
        self.status.poll();
        assemble(
            &self.ipc.service_root,
            &self.ipc.iceoryx2_prefix,
            &self.status.texts,
            unix_ms_now(),
        )
    }

    /// The newest window that arrived since the last call, as contract-3 JSON; `None`
    /// when none did.
    pub(crate) fn newest_window(&mut self) -> Option<SimulationParametersV2> {
        self.reopen_if_due();
        let reader = self.parameters.as_ref()?;
        let mut newest = None;
        loop {
            match reader.take(|(), p: &SimulationParametersV2| *p) {
                Ok(Some(p)) => {
                    // The history of a service opened anew repeats the last window.
                    let key = (p.emitted_monotonic_ns, p.session, p.window);
                    if self.last_key != Some(key) {
                        self.last_key = Some(key);
                        newest = Some(p);
                    }
                }
                Ok(None) => break,
                Err(e) => {
                    tracing::warn!("{e}");
                    break;
                }
            }
        }
        newest
    }

    fn reopen_if_due(&mut self) {
        let transport = self.status.transport();
        if let Some(reader) = &self.parameters {
            let writers = transport
                .ports_of(SIMULATION_PARAMETERS_V2)
                .ok()
                .flatten()
                .map_or(0, |p| p.writers);
            if writers > 0 {
                self.without_writer_since = None;
            } else if self
                .without_writer_since
                .get_or_insert_with(Instant::now)
                .elapsed()
                >= NO_WRITER_REOPEN
            {
                tracing::info!(
                    service = reader.service_name(),
                    "the kiosk's parameters have no writer: waiting for the kiosk"
                );
                self.parameters = None;
                self.without_writer_since = None;
            }
            return;
        }
        if self
            .last_open_attempt
            .is_some_and(|t| t.elapsed() < REOPEN_EVERY)
        {
            return;
        }
        self.last_open_attempt = Some(Instant::now());
        match transport.reader(SIMULATION_PARAMETERS_V2, ReaderRole::Simulator) {
            Ok(reader) => {
                tracing::info!(service = reader.service_name(), "following the kiosk");
                self.parameters = Some(reader);
            }
            Err(e) if e.is_missing_service() => {}
            Err(e) => tracing::warn!("{e}; trying again every {REOPEN_EVERY:?}"),
        }
    }
}
