//! iceoryx2 service names. Every name hangs off one root (`fitroom` on a kiosk), so a
//! test or a second kiosk on the same machine picks another root and never sees this one.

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

    /// Contract 3 parameters, consumer → simulator.
    #[must_use]
    pub fn simulation_parameters(&self) -> String {
        format!("{}/simulation-parameters", self.root)
    }

    /// Event service that wakes a simulator when parameters were sent.
    #[must_use]
    pub fn simulation_parameters_event(&self) -> String {
        format!("{}/simulation-parameters/ready", self.root)
    }
}

#[cfg(test)]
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
    }
}
