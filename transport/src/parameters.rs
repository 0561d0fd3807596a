//! The consumer's end of contract 3: one writer per layout of the sample, all fed from
//! one value of the newest layout.
//!
//! iceoryx2 opens a service only for a payload of exactly the type name and size it was
//! created with, so a simulator built against one release keeps working with every later
//! one only if the layout it declares is published for ever. Each layout therefore has a
//! service of its own (`<root>/simulation-parameters` for layout 1, `…/v<N>` for layout
//! `N`: `fitroom_shared_types::ServiceNames::simulation_parameters_layout`), and every
//! layout begins with the previous one byte for byte (docs/contracts.md, "Layouts of the
//! parameters sample"): the sample of layout `k` is the first `size_of` bytes of the
//! newest sample. [`ParametersWriter::publish`] sends that prefix on each layout's
//! service, oldest first, and wakes each one's readers.

use std::fmt::Debug;
use std::marker::PhantomData;

use bytemuck::Pod;
use fitroom_shared_types::SimulationParametersV2;
use iceoryx2::prelude::ZeroCopySend;

use crate::Service;
use crate::error::TransportError;
use crate::hops::{Hop, SIMULATION_PARAMETERS, SIMULATION_PARAMETERS_V2};
use crate::node::Transport;
use crate::ports::{HopWriter, KnownReaders, Publish};

/// One layout's writer, whatever its payload type.
trait LayoutPort<S: Service> {
    fn service_name(&self) -> &str;
    /// Sends the layout's prefix of `newest` (the bytes of a newest-layout sample).
    fn send_prefix(&self, newest: &[u8]) -> anyhow::Result<()>;
    fn welcome_late_readers(&self, known: &mut KnownReaders) -> bool;
}

impl<S: Service, L: Pod + Debug + ZeroCopySend> LayoutPort<S> for HopWriter<S, L, ()> {
    fn service_name(&self) -> &str {
        HopWriter::service_name(self)
    }

    fn send_prefix(&self, newest: &[u8]) -> anyhow::Result<()> {
        let Some(prefix) = newest.get(..size_of::<L>()) else {
            anyhow::bail!(
                "cannot publish on `{}`: its layout ({} bytes) is longer than the newest \
                 layout's sample ({} bytes)",
                HopWriter::service_name(self),
                size_of::<L>(),
                newest.len()
            );
        };
        let sample: L = bytemuck::pod_read_unaligned(prefix);
        self.write(sample, |_| Ok(Publish::Send)).map(|_| ())
    }

    fn welcome_late_readers(&self, known: &mut KnownReaders) -> bool {
        HopWriter::welcome_late_readers(self, known)
    }
}

/// The consumer's writers of contract 3: one per layout of the sample, `N` the newest.
pub struct ParametersWriter<S: Service, N = SimulationParametersV2> {
    layouts: Vec<(Box<dyn LayoutPort<S>>, KnownReaders)>,
    newest: PhantomData<fn(&N)>,
}

impl<S: Service, N> Debug for ParametersWriter<S, N> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ParametersWriter")
            .field("services", &self.service_names())
            .finish_non_exhaustive()
    }
}

impl<S: Service, N> ParametersWriter<S, N> {
    /// The layouts' data services, oldest first.
    #[must_use]
    pub fn service_names(&self) -> Vec<&str> {
        self.layouts
            .iter()
            .map(|(port, _)| port.service_name())
            .collect()
    }
}

impl<S: Service + 'static> ParametersWriter<S, SimulationParametersV2> {
    /// Every layout this release publishes ([`crate::hops::PARAMETERS_LAYOUT_HOPS`]):
    /// layout 1 and layout 2, the newest.
    pub fn open(transport: &Transport<S>) -> Result<Self, TransportError> {
        Self::without_layouts()
            .with_layout(transport, SIMULATION_PARAMETERS)?
            .with_layout(transport, SIMULATION_PARAMETERS_V2)
    }
}

impl<S: Service + 'static, N: Pod> ParametersWriter<S, N> {
    /// No layout yet: add each with [`Self::with_layout`], oldest first.
    #[must_use]
    pub fn without_layouts() -> Self {
        Self {
            layouts: Vec::new(),
            newest: PhantomData,
        }
    }

    /// Also publishes layout `L` on `hop`'s service: `L` must be a prefix of `N` (the
    /// same fields at the same offsets, then `N`'s additions), so it may be no larger.
    pub fn with_layout<L: Pod + Debug + ZeroCopySend>(
        mut self,
        transport: &Transport<S>,
        hop: Hop<L, ()>,
    ) -> Result<Self, TransportError> {
        let service = (hop.decl.service)(transport.names());
        if size_of::<L>() > size_of::<N>() || align_of::<L>() > align_of::<N>() {
            return Err(TransportError::hop(
                "cannot publish a layout on",
                &service,
                format!(
                    "its payload ({} bytes, alignment {}) is not a prefix of the newest \
                     layout ({} bytes, alignment {})",
                    size_of::<L>(),
                    align_of::<L>(),
                    size_of::<N>(),
                    align_of::<N>()
                ),
            ));
        }
        let writer = transport.writer(hop, 0)?;
        self.layouts
            .push((Box::new(writer), KnownReaders::default()));
        Ok(self)
    }

    /// Sends `newest` on the newest layout's service and its prefix on every older one's,
    /// oldest first, waking each one's readers. A failure on one layout does not keep the
    /// others from their sample; the first failure is returned.
    pub fn publish(&self, newest: &N) -> anyhow::Result<()> {
        let bytes = bytemuck::bytes_of(newest);
        let mut first_error = None;
        for (port, _) in &self.layouts {
            if let Err(e) = port.send_prefix(bytes) {
                first_error.get_or_insert(e);
            }
        }
        first_error.map_or(Ok(()), Err)
    }

    /// A reader that subscribed to any layout since the last call gets that layout's
    /// history and a wake-up ([`HopWriter::welcome_late_readers`]); whether one did.
    pub fn welcome_late_readers(&mut self) -> bool {
        let mut joined = false;
        for (port, known) in &mut self.layouts {
            joined |= port.welcome_late_readers(known);
        }
        joined
    }
}
