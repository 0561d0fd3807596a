//! The status services' payload: each pipeline process (and the launcher) publishes its
//! counters once a second as one UTF-8 JSON document in a fixed-capacity `#[repr(C)]`
//! sample on `<root>/status/<role>` (history 1, so a reader that joins late gets the last
//! document). The document's schema is the transport's (`fitroom_transport::status`) and
//! docs/contracts.md's; this is only the envelope.

#[cfg(feature = "iceoryx2")]
use iceoryx2::prelude::ZeroCopySend;

/// Bytes of JSON a status sample holds at most.
pub const STATUS_JSON_CAPACITY: usize = 8192;

/// The roles that publish a status service, in the order `fitroom status` shows them.
pub const STATUS_ROLES: [&str; 4] = ["launcher", "producer", "processor", "consumer"];

/// One status document: `len` bytes of UTF-8 JSON at the start of `json`, the rest zero.
#[repr(C)]
#[derive(Clone, Copy)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(ZeroCopySend),
    type_name("fitroom::StatusSample::v1")
)]
pub struct StatusSample {
    pub len: u32,
    pub _pad: u32,
    pub json: [u8; STATUS_JSON_CAPACITY],
}

impl std::fmt::Debug for StatusSample {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("StatusSample")
            .field("len", &self.len)
            .finish_non_exhaustive()
    }
}

impl Default for StatusSample {
    fn default() -> Self {
        Self {
            len: 0,
            _pad: 0,
            json: [0; STATUS_JSON_CAPACITY],
        }
    }
}

/// A document longer than [`STATUS_JSON_CAPACITY`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[error("a status document of {0} bytes does not fit the status sample's {STATUS_JSON_CAPACITY}")]
pub struct StatusTooLong(pub usize);

impl StatusSample {
    /// Writes `json` into this sample (the rest of the buffer is zeroed).
    pub fn set(&mut self, json: &str) -> Result<(), StatusTooLong> {
        let bytes = json.as_bytes();
        if bytes.len() > STATUS_JSON_CAPACITY {
            return Err(StatusTooLong(bytes.len()));
        }
        self.json[..bytes.len()].copy_from_slice(bytes);
        self.json[bytes.len()..].fill(0);
        // STATUS_JSON_CAPACITY fits a u32.
        self.len = u32::try_from(bytes.len()).unwrap_or(u32::MAX);
        Ok(())
    }

    /// The JSON text; `None` when `len` is out of range or the bytes are not UTF-8.
    #[must_use]
    pub fn text(&self) -> Option<&str> {
        let len = usize::try_from(self.len).ok()?;
        std::str::from_utf8(self.json.get(..len)?).ok()
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    /// The layout docs/contracts.md ("Status services") gives.
    #[test]
    fn the_sample_is_laid_out_as_the_contracts_say() {
        assert_eq!(std::mem::size_of::<StatusSample>(), 8200);
        assert_eq!(std::mem::align_of::<StatusSample>(), 4);
        assert_eq!(std::mem::offset_of!(StatusSample, _pad), 4);
        assert_eq!(std::mem::offset_of!(StatusSample, json), 8);
    }

    #[test]
    fn a_document_round_trips_and_one_too_long_is_refused() {
        let mut s = StatusSample::default();
        s.set("{\"role\":\"processor\"}").unwrap();
        assert_eq!(s.text(), Some("{\"role\":\"processor\"}"));
        s.set("{}").unwrap();
        assert_eq!(s.text(), Some("{}"));
        assert!(s.json[2..].iter().all(|b| *b == 0));
        let long = "x".repeat(STATUS_JSON_CAPACITY + 1);
        assert_eq!(s.set(&long), Err(StatusTooLong(STATUS_JSON_CAPACITY + 1)));
        s.len = u32::MAX;
        assert_eq!(s.text(), None);
    }
}
