//! What failed in the transport, with the hop, the service name and the iceoryx2 error.

/// A transport operation failed.
#[derive(Debug, thiserror::Error)]
pub enum TransportError {
    /// The `[ipc]` settings cannot be used.
    #[error(transparent)]
    Config(#[from] fitroom_shared_types::services::IpcConfigError),
    /// iceoryx2 refused an operation on one hop.
    #[error("{what} `{service}`: {cause}{hint}")]
    Hop {
        what: &'static str,
        service: String,
        cause: String,
        /// What to change, where the error has a known cause ("" otherwise).
        hint: String,
    },
    /// iceoryx2's management file of the prefix cannot be used.
    #[error(
        "the iceoryx2 management file {path} {problem}; remove it once no fitroom process runs on this prefix"
    )]
    PrefixFile { path: String, problem: String },
    /// iceoryx2 refused an operation of the node or its WaitSet.
    #[error("{what}: {cause}")]
    Node { what: &'static str, cause: String },
}

impl TransportError {
    pub(crate) fn hop(what: &'static str, service: &str, cause: impl std::fmt::Debug) -> Self {
        let cause = format!("{cause:?}");
        let hint = hint_for(&cause);
        Self::Hop {
            what,
            service: service.to_owned(),
            cause,
            hint: hint.to_owned(),
        }
    }

    /// The service does not exist (yet, or any more): nobody created it, or everybody
    /// who had it open is gone.
    #[must_use]
    pub fn is_missing_service(&self) -> bool {
        matches!(self, Self::Hop { cause, .. } if cause == "DoesNotExist")
    }

    pub(crate) fn node(what: &'static str, cause: impl std::fmt::Debug) -> Self {
        Self::Node {
            what,
            cause: format!("{cause:?}"),
        }
    }
}

/// A sentence for the open errors whose cause is a setting that differs between the
/// creator of a service and the one opening it.
fn hint_for(cause: &str) -> &'static str {
    match cause {
        "IncompatibleOverflowBehavior" => {
            " (the service was created with the other ipc.lossless; do all processes agree?)"
        }
        "IncompatibleTypes" => {
            " (the service was created for another payload or user-header type: iceoryx2 compares the type names, sizes and alignments of docs/contracts.md's tables, and both sides must use iceoryx2 0.10.0; stop the program that created it with another type, or fix its type)"
        }
        "IncompatibleMessagingPattern" => {
            " (another program created a service of another kind (event, request-response) under this name; it must use publish-subscribe)"
        }
        "ExceedsMaxSupportedSubscribers" => {
            " (every subscriber slot of the service is taken: raise ipc.max-subscribers, or, when another program created the service, let it not ask for max_subscribers)"
        }
        "DoesNotSupportRequestedMinBufferSize" => {
            " (the service was created with a smaller queue than this process asks for: ipc.frame-queue / ipc.measurement-queue differ, or another program created it first)"
        }
        "DoesNotSupportRequestedAmountOfSubscribers" => {
            " (the service was created for fewer subscribers: ipc.max-subscribers differs, or another program created it first)"
        }
        "DoesNotSupportRequestedAmountOfPublishers" => {
            " (the service was created for fewer publishers than this process asks for)"
        }
        "DoesNotSupportRequestedMinHistorySize" => {
            " (the service was created without the history this process needs)"
        }
        "ExceedsMaxSupportedPublishers" => {
            " (another writer is already publishing on this hop: is a second pipeline running on this service root?)"
        }
        "HangsInCreation" => {
            " (a process died while creating this service; its remains must be removed)"
        }
        _ => "",
    }
}
