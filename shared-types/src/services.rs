//! iceoryx2 service names. Every name hangs off one root (`fitroom` on a kiosk), so a
//! test or a second kiosk on the same machine picks another root and never sees this one.
//!
//! Also the `[ipc]` settings every fitroom process shares ([`IpcConfig`]): the service
//! root, the iceoryx2 file prefix (`global.prefix`, which isolates a test's or a second
//! kiosk's shared memory), the queue sizes and the bounded wait of lossless mode, and the
//! iceoryx2 configuration and the dead-node cleanup built from it are the transport's
//! (`fitroom-transport`).

use std::time::Duration;

use serde::{Deserialize, Serialize};

/// The root of a kiosk's services.
pub const DEFAULT_SERVICE_ROOT: &str = "fitroom";

/// The names of one pipeline's services.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ServiceNames {
    root: String,
}

impl Default for ServiceNames {
    fn default() -> Self {
        Self::new(DEFAULT_SERVICE_ROOT)
    }
}

impl ServiceNames {
    /// Names under `root` (no trailing slash).
    #[must_use]
    pub fn new(root: &str) -> Self {
        Self {
            root: root.trim_end_matches('/').to_owned(),
        }
    }

    #[must_use]
    pub fn root(&self) -> &str {
        &self.root
    }

    /// Depth frames, producer → processor (publish-subscribe, `[u16]` + `FrameHeader`).
    #[must_use]
    pub fn frames(&self) -> String {
        format!("{}/frames", self.root)
    }

    /// Event service that wakes the processor when a frame was sent.
    #[must_use]
    pub fn frames_event(&self) -> String {
        format!("{}/frames/ready", self.root)
    }

    /// Per-frame measurements, processor → consumer.
    #[must_use]
    pub fn measurements(&self) -> String {
        format!("{}/measurements", self.root)
    }

    /// Event service that wakes the consumer when a measurement was sent.
    #[must_use]
    pub fn measurements_event(&self) -> String {
        format!("{}/measurements/ready", self.root)
    }

    /// Contract 3 parameters, consumer → simulator, in the sample's layout 1
    /// ([`crate::parameters::PARAMETERS_LAYOUTS`]): the name and layout a simulator
    /// built against any release since layout 1 was frozen opens.
    #[must_use]
    pub fn simulation_parameters(&self) -> String {
        self.simulation_parameters_layout(1)
    }

    /// Event service that wakes a simulator when parameters were sent (layout 1).
    #[must_use]
    pub fn simulation_parameters_event(&self) -> String {
        self.simulation_parameters_layout_event(1)
    }

    /// The service of layout `layout` of the contract-3 sample: layout 1 on
    /// `<root>/simulation-parameters` (forever), every later layout `N` beside it on
    /// `<root>/simulation-parameters/v<N>` (docs/contracts.md, "Layouts of the
    /// parameters sample"). Layout 0 does not exist and is named as layout 1.
    #[must_use]
    pub fn simulation_parameters_layout(&self, layout: u32) -> String {
        if layout <= 1 {
            format!("{}/simulation-parameters", self.root)
        } else {
            format!("{}/simulation-parameters/v{layout}", self.root)
        }
    }

    /// The event service that wakes the readers of layout `layout`'s service.
    #[must_use]
    pub fn simulation_parameters_layout_event(&self, layout: u32) -> String {
        format!("{}/ready", self.simulation_parameters_layout(layout))
    }

    /// Acknowledgements of frames, processor → producer (publish-subscribe `u64`: the
    /// `frame_id` the processor last took from its queue). Lossless mode sends a frame only
    /// while the processor's queue has room, so the producer waits on an event instead of
    /// spinning inside iceoryx2's blocking send.
    #[must_use]
    pub fn frames_consumed(&self) -> String {
        format!("{}/frames/consumed", self.root)
    }

    /// Event service that wakes the producer when the processor acknowledged a frame.
    #[must_use]
    pub fn frames_consumed_event(&self) -> String {
        format!("{}/frames/consumed/ready", self.root)
    }

    /// Acknowledgements of measurements, consumer → processor (as [`Self::frames_consumed`]).
    #[must_use]
    pub fn measurements_consumed(&self) -> String {
        format!("{}/measurements/consumed", self.root)
    }

    /// Event service that wakes the processor when the consumer acknowledged a measurement.
    #[must_use]
    pub fn measurements_consumed_event(&self) -> String {
        format!("{}/measurements/consumed/ready", self.root)
    }

    /// The status service of `role` (`launcher`, `producer`, `processor`, `consumer`):
    /// publish-subscribe [`crate::status::StatusSample`], one JSON document of the role's
    /// counters a second, history 1 (docs/contracts.md, Status services).
    #[must_use]
    pub fn status(&self, role: &str) -> String {
        format!("{}/status/{role}", self.root)
    }

    /// Event service that wakes the readers of `role`'s status service.
    #[must_use]
    pub fn status_event(&self, role: &str) -> String {
        format!("{}/status/{role}/ready", self.root)
    }

    #[must_use]
    pub fn status_launcher(&self) -> String {
        self.status("launcher")
    }

    #[must_use]
    pub fn status_launcher_event(&self) -> String {
        self.status_event("launcher")
    }

    #[must_use]
    pub fn status_producer(&self) -> String {
        self.status("producer")
    }

    #[must_use]
    pub fn status_producer_event(&self) -> String {
        self.status_event("producer")
    }

    #[must_use]
    pub fn status_processor(&self) -> String {
        self.status("processor")
    }

    #[must_use]
    pub fn status_processor_event(&self) -> String {
        self.status_event("processor")
    }

    #[must_use]
    pub fn status_consumer(&self) -> String {
        self.status("consumer")
    }

    #[must_use]
    pub fn status_consumer_event(&self) -> String {
        self.status_event("consumer")
    }
}

/// The `[ipc]` section of the configuration: how the three processes find each other and
/// how their queues behave. Every key has a default that suits a single-sensor kiosk.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields, rename_all = "kebab-case")]
pub struct IpcConfig {
    /// Root of every service name ([`ServiceNames`]).
    pub service_root: String,
    /// iceoryx2 `global.prefix`: the prefix of every file in `/dev/shm` and
    /// `/tmp/iceoryx2`. Empty means iceoryx2's default (`iox2_`).
    pub iceoryx2_prefix: String,
    /// `false` (live): a reader that falls behind loses the oldest queued samples, which
    /// are counted; the producer never blocks. `true` (lossless, replay): every frame is
    /// delivered in order, waiting at most `lossless-timeout-ms` for a stalled reader.
    pub lossless: bool,
    /// Frames the processor's queue holds (2–4 keeps latency low).
    pub frame_queue: usize,
    /// Measurements the consumer's queue holds.
    pub measurement_queue: usize,
    /// Lossless mode: how long a writer waits for a full reader before it stops waiting for
    /// it (the frame is then dropped for that reader and counted).
    pub lossless_timeout_ms: u64,
    /// The processor and consumer warn when no input arrived for this long.
    pub silence_warning_ms: u64,
    /// Period of the processor's and consumer's statistics log line.
    pub stats_interval_ms: u64,
    /// Subscribers each data service admits (processor, consumer, simulators, viewers).
    pub max_subscribers: usize,
    /// Writers each data service admits: the pipeline has one per hop, so a second
    /// program that tries to publish frames or measurements into a running kiosk is
    /// refused. Raise it only for a deliberate second writer.
    pub max_publishers: usize,
    /// The launcher's start-up deadline: every process must have opened its hops within
    /// this long, or the launcher says what it waited for and exits non-zero.
    pub startup_deadline_ms: u64,
}

impl Default for IpcConfig {
    fn default() -> Self {
        Self {
            service_root: DEFAULT_SERVICE_ROOT.to_owned(),
            iceoryx2_prefix: String::new(),
            lossless: false,
            frame_queue: 3,
            measurement_queue: 16,
            lossless_timeout_ms: 2000,
            silence_warning_ms: 2000,
            stats_interval_ms: 1000,
            max_subscribers: 4,
            max_publishers: 1,
            startup_deadline_ms: 20_000,
        }
    }
}

/// The Eclipse Zenoh key on which `fitroom bridge` publishes a kiosk's contract-3 windows
/// (docs/contracts.md, "Contract 3 over Zenoh"): `fitroom/<kiosk_id>/simulation-parameters`.
/// A kiosk id is letters, digits, `-`, `_` and `.` (nothing Zenoh reads as a separator or
/// a wildcard); anything else is refused with a sentence naming the character.
pub fn zenoh_parameters_key(kiosk_id: &str) -> Result<String, String> {
    if kiosk_id.is_empty() {
        return Err("the kiosk id is empty".to_owned());
    }
    if let Some(c) = kiosk_id
        .chars()
        .find(|c| !(c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.')))
    {
        return Err(format!(
            "kiosk id {kiosk_id:?}: {c:?} cannot be part of the Zenoh key \
             fitroom/<kiosk-id>/simulation-parameters (letters, digits, '-', '_' and '.' only)"
        ));
    }
    Ok(format!("fitroom/{kiosk_id}/simulation-parameters"))
}

/// The Zenoh key expression of every kiosk's contract-3 windows.
pub const ZENOH_ALL_PARAMETERS: &str = "fitroom/*/simulation-parameters";

/// An `[ipc]` value that cannot work.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum IpcConfigError {
    #[error("ipc.{key}: {problem}")]
    Invalid { key: &'static str, problem: String },
}

impl IpcConfig {
    /// The service names under `service-root`.
    #[must_use]
    pub fn service_names(&self) -> ServiceNames {
        ServiceNames::new(&self.service_root)
    }

    /// Checks every key, naming the first one that cannot work.
    pub fn validate(&self) -> Result<(), IpcConfigError> {
        let invalid = |key, problem: &str| {
            Err(IpcConfigError::Invalid {
                key,
                problem: problem.to_owned(),
            })
        };
        if self.service_root.trim_matches('/').is_empty() {
            return invalid("service-root", "must not be empty");
        }
        // A file-name prefix: portable file-name characters only (the transport checks
        // the names iceoryx2 forms from it as well).
        let portable = |c: char| c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-');
        if !self.iceoryx2_prefix.is_empty()
            && (!self.iceoryx2_prefix.chars().all(portable) || self.iceoryx2_prefix.len() > 32)
        {
            return invalid(
                "iceoryx2-prefix",
                "must be a file name of at most 32 characters",
            );
        }
        if !(1..=64).contains(&self.frame_queue) {
            return invalid("frame-queue", "must be in 1..=64");
        }
        if !(1..=1024).contains(&self.measurement_queue) {
            return invalid("measurement-queue", "must be in 1..=1024");
        }
        if self.lossless_timeout_ms == 0 {
            return invalid("lossless-timeout-ms", "must be positive");
        }
        if self.silence_warning_ms == 0 {
            return invalid("silence-warning-ms", "must be positive");
        }
        if self.stats_interval_ms == 0 {
            return invalid("stats-interval-ms", "must be positive");
        }
        if !(2..=32).contains(&self.max_subscribers) {
            return invalid("max-subscribers", "must be in 2..=32");
        }
        if !(1..=8).contains(&self.max_publishers) {
            return invalid("max-publishers", "must be in 1..=8");
        }
        if !(100..=600_000).contains(&self.startup_deadline_ms) {
            return invalid("startup-deadline-ms", "must be in 100..=600000");
        }
        Ok(())
    }

    /// The bounded wait of lossless mode.
    #[must_use]
    pub fn lossless_timeout(&self) -> Duration {
        Duration::from_millis(self.lossless_timeout_ms)
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn default_root_gives_the_contract_service_name() {
        let names = ServiceNames::default();
        assert_eq!(
            names.simulation_parameters(),
            "fitroom/simulation-parameters"
        );
        assert_eq!(ServiceNames::new("test-42/").frames(), "test-42/frames");
        // Layout 1 keeps the contract's name forever; later layouts sit beside it.
        assert_eq!(
            names.simulation_parameters_layout(1),
            names.simulation_parameters()
        );
        assert_eq!(
            names.simulation_parameters_layout_event(1),
            "fitroom/simulation-parameters/ready"
        );
        assert_eq!(
            names.simulation_parameters_layout(2),
            "fitroom/simulation-parameters/v2"
        );
        assert_eq!(
            names.simulation_parameters_layout_event(3),
            "fitroom/simulation-parameters/v3/ready"
        );
        assert_eq!(names.status_processor(), "fitroom/status/processor");
        assert_eq!(
            names.status_launcher_event(),
            "fitroom/status/launcher/ready"
        );
    }

    #[test]
    fn default_ipc_config_is_valid_and_rejections_name_the_key() {
        assert_eq!(IpcConfig::default().validate(), Ok(()));
        let bad = IpcConfig {
            frame_queue: 0,
            ..IpcConfig::default()
        };
        assert!(
            bad.validate()
                .unwrap_err()
                .to_string()
                .contains("ipc.frame-queue")
        );
        let bad = IpcConfig {
            iceoryx2_prefix: "a/b".to_owned(),
            ..IpcConfig::default()
        };
        assert!(
            bad.validate()
                .unwrap_err()
                .to_string()
                .contains("ipc.iceoryx2-prefix")
        );
        let bad = IpcConfig {
            service_root: "/".to_owned(),
            ..IpcConfig::default()
        };
        assert!(
            bad.validate()
                .unwrap_err()
                .to_string()
                .contains("ipc.service-root")
        );
    }

    #[test]
    fn ipc_config_rejects_unknown_keys() {
        let err = toml_like_json("{\"frame-queue\": 2, \"colour\": 1}").unwrap_err();
        assert!(err.to_string().contains("colour"), "{err}");
        let ok = toml_like_json("{\"frame-queue\": 2}").unwrap();
        assert_eq!(ok.frame_queue, 2);
        assert_eq!(ok.measurement_queue, IpcConfig::default().measurement_queue);
    }

    #[test]
    fn the_zenoh_key_carries_the_kiosk_id_and_refuses_what_zenoh_would_misread() {
        assert_eq!(
            zenoh_parameters_key("kiosk-7.store_2").unwrap(),
            "fitroom/kiosk-7.store_2/simulation-parameters"
        );
        for bad in ["", "a/b", "*", "k**", "a$b", "a?b", "a#b", "a b", "ü"] {
            assert!(zenoh_parameters_key(bad).is_err(), "{bad:?} was accepted");
        }
        let said = zenoh_parameters_key("a/b").unwrap_err();
        assert!(said.contains("'/'") && said.contains("kiosk id"), "{said}");
        assert_eq!(ZENOH_ALL_PARAMETERS, "fitroom/*/simulation-parameters");
    }

    fn toml_like_json(s: &str) -> Result<IpcConfig, serde_json::Error> {
        serde_json::from_str(s)
    }
}
