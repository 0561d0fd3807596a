//! The two ends of a hop. A [`HopWriter`] bundles the publisher with the notifier that
//! wakes the readers and, when the hop is acknowledged (lossless mode), the subscriber
//! and listener of the readers' acknowledgements. A [`HopReader`] bundles the subscriber
//! with its listener and, when acknowledged, the acknowledgement publisher and notifier.

use std::fmt::Debug;
use std::time::Duration;

use fitroom_shared_types::services::{IpcConfig, ServiceNames};
use iceoryx2::node::Node;
use iceoryx2::port::ReceiveError;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::{Publisher, PublisherCreateError};
use iceoryx2::port::subscriber::{Subscriber, SubscriberCreateError};
use iceoryx2::port::update_connections::UpdateConnections as _;
use iceoryx2::port::{BackpressureAction, BackpressureInfo};
use iceoryx2::prelude::{
    AllocationStrategy, BackpressureStrategy, IceoryxSend, ServiceName, ZeroCopySend,
};
use iceoryx2::service::builder::publish_subscribe::{
    Builder as PubSubBuilder, PublishSubscribeOpenError, PublishSubscribeOpenOrCreateError,
};
use iceoryx2::service::port_factory::PortFactory as _;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory;

use crate::Service;
use crate::error::TransportError;
use crate::holders::{PortKind, holders, slots_taken_hint};
use crate::hops::{ACK_QUEUE, Hop, HopDecl, HopSettings};

/// A user header type a hop can carry.
pub trait HopHeader: Debug + ZeroCopySend + Copy + 'static {}
impl<T: Debug + ZeroCopySend + Copy + 'static> HopHeader for T {}

/// A payload type a hop can carry: a fixed-size `#[repr(C)]` value, or the frames'
/// `[u16]` slice. iceoryx2 opens the two kinds through different builder methods; this
/// trait is where that difference lives.
pub trait HopPayload: Debug + IceoryxSend + 'static {
    #[doc(hidden)]
    fn open_or_create<S: Service, H: HopHeader>(
        builder: PubSubBuilder<Self, H, S>,
    ) -> Result<PortFactory<S, Self, H>, PublishSubscribeOpenOrCreateError>;
    #[doc(hidden)]
    fn open_existing<S: Service, H: HopHeader>(
        builder: PubSubBuilder<Self, H, S>,
    ) -> Result<PortFactory<S, Self, H>, PublishSubscribeOpenError>;
    #[doc(hidden)]
    fn receive<S: Service, H: HopHeader, R>(
        subscriber: &Subscriber<S, Self, H>,
        read: impl FnOnce(&H, &Self) -> R,
    ) -> Result<Option<R>, ReceiveError>;
    #[doc(hidden)]
    fn publisher<S: Service, H: HopHeader>(
        factory: &PortFactory<S, Self, H>,
        settings: &HopSettings,
        bounded_wait: Option<Duration>,
        initial_len: usize,
    ) -> Result<Publisher<S, Self, H>, PublisherCreateError>;
}

/// A writer that waits for a full reader gives up after `timeout` (the lossless-mode
/// trap of upstream iceoryx2 #314: one stuck reader must not freeze the writer).
fn bounded(timeout: Duration) -> impl Fn(&BackpressureInfo) -> BackpressureAction + 'static {
    move |info: &BackpressureInfo| {
        if info.elapsed_time < timeout {
            BackpressureAction::Retry
        } else {
            BackpressureAction::DiscardData
        }
    }
}

/// iceoryx2 implements these three identically for both payload kinds, but in two
/// separate `impl` blocks, so they are spelled once here and expanded in both.
macro_rules! same_for_both_payload_kinds {
    () => {
        fn open_or_create<S: Service, H: HopHeader>(
            builder: PubSubBuilder<Self, H, S>,
        ) -> Result<PortFactory<S, Self, H>, PublishSubscribeOpenOrCreateError> {
            builder.open_or_create()
        }
        fn open_existing<S: Service, H: HopHeader>(
            builder: PubSubBuilder<Self, H, S>,
        ) -> Result<PortFactory<S, Self, H>, PublishSubscribeOpenError> {
            builder.open()
        }
        fn receive<S: Service, H: HopHeader, R>(
            subscriber: &Subscriber<S, Self, H>,
            read: impl FnOnce(&H, &Self) -> R,
        ) -> Result<Option<R>, ReceiveError> {
            Ok(subscriber
                .receive()?
                .map(|sample| read(sample.user_header(), sample.payload())))
        }
    };
}

impl<T: Debug + ZeroCopySend + 'static> HopPayload for T {
    same_for_both_payload_kinds!();
    fn publisher<S: Service, H: HopHeader>(
        factory: &PortFactory<S, Self, H>,
        _settings: &HopSettings,
        bounded_wait: Option<Duration>,
        _initial_len: usize,
    ) -> Result<Publisher<S, Self, H>, PublisherCreateError> {
        let builder = factory.publisher_builder();
        match bounded_wait {
            Some(timeout) => builder
                .max_loaned_samples(1)
                .backpressure_strategy(BackpressureStrategy::DiscardData)
                .set_backpressure_handler(bounded(timeout))
                .create(),
            None => builder.create(),
        }
    }
}

impl<T: Debug + ZeroCopySend + 'static> HopPayload for [T] {
    same_for_both_payload_kinds!();
    fn publisher<S: Service, H: HopHeader>(
        factory: &PortFactory<S, Self, H>,
        _settings: &HopSettings,
        bounded_wait: Option<Duration>,
        initial_len: usize,
    ) -> Result<Publisher<S, Self, H>, PublisherCreateError> {
        // PowerOfTwo: a larger sensor resolution grows the segment instead of failing.
        let builder = factory
            .publisher_builder()
            .initial_max_slice_len(initial_len.max(1))
            .allocation_strategy(AllocationStrategy::PowerOfTwo);
        match bounded_wait {
            Some(timeout) => builder
                .max_loaned_samples(1)
                .backpressure_strategy(BackpressureStrategy::DiscardData)
                .set_backpressure_handler(bounded(timeout))
                .create(),
            None => builder.create(),
        }
    }
}

/// The error of a port that could not be created on `factory`'s service; when every slot
/// of `full`'s kind is taken, it names who holds them.
fn port_error<S: Service, P: HopPayload + ?Sized, H: HopHeader>(
    node: &Node<S>,
    factory: &PortFactory<S, P, H>,
    what: &'static str,
    service: &str,
    cause: impl Debug,
    full: Option<PortKind>,
) -> TransportError {
    let mut error = TransportError::hop(what, service, cause);
    if let (Some(kind), TransportError::Hop { hint, .. }) = (full, &mut error) {
        let config = factory.static_config();
        let limit = match kind {
            PortKind::Publishers => config.max_publishers(),
            PortKind::Subscribers => config.max_subscribers(),
        };
        *hint = slots_taken_hint(limit, kind, &holders(node.config(), factory, kind));
    }
    error
}

fn service_name(name: &str) -> Result<ServiceName, TransportError> {
    ServiceName::new(name).map_err(|e| TransportError::hop("invalid service name", name, e))
}

/// The hop's data service with its declared settings: written once, used by both ends.
///
/// Opening order never matters: when the service exists already, created by another
/// program (a simulator, a capture program) with other settings, it is opened as it is
/// and the returned settings are the service's, for the ports to adapt to
/// ([`adapt_to_service`]); a warning names every setting that differs and what the other
/// program should ask for instead. Only a service of another type cannot be used.
fn data_service<S: Service, P: HopPayload + ?Sized, H: HopHeader>(
    node: &Node<S>,
    name: &str,
    label: &str,
    settings: &HopSettings,
    create: bool,
) -> Result<(PortFactory<S, P, H>, HopSettings), TransportError> {
    use PublishSubscribeOpenError as Open;
    use PublishSubscribeOpenOrCreateError as OpenOrCreate;
    let builder = node
        .service_builder(&service_name(name)?)
        .publish_subscribe::<P>()
        .user_header::<H>()
        .enable_safe_overflow(settings.safe_overflow)
        .subscriber_max_buffer_size(settings.queue)
        .subscriber_max_borrowed_samples(settings.borrowed)
        .history_size(settings.history)
        .max_subscribers(settings.max_subscribers)
        .max_publishers(settings.max_publishers);
    let other_settings = |e: &Open| {
        matches!(
            e,
            Open::DoesNotSupportRequestedMinBufferSize
                | Open::DoesNotSupportRequestedMinHistorySize
                | Open::DoesNotSupportRequestedMinSubscriberBorrowedSamples
                | Open::DoesNotSupportRequestedAmountOfPublishers
                | Open::DoesNotSupportRequestedAmountOfSubscribers
                | Open::IncompatibleOverflowBehavior
        )
    };
    let opened = if create {
        match P::open_or_create(builder) {
            Ok(factory) => Ok(factory),
            Err(OpenOrCreate::PublishSubscribeOpenError(e)) if other_settings(&e) => Err(e),
            Err(e) => return Err(TransportError::hop("cannot open", name, e)),
        }
    } else {
        match P::open_existing(builder) {
            Ok(factory) => Ok(factory),
            Err(e) if other_settings(&e) => Err(e),
            Err(e) => return Err(TransportError::hop("cannot open", name, e)),
        }
    };
    let factory = match opened {
        Ok(factory) => factory,
        Err(_) => {
            // Created by another program with other settings: open it as it is.
            let as_it_is = node
                .service_builder(&service_name(name)?)
                .publish_subscribe::<P>()
                .user_header::<H>();
            let factory = P::open_existing(as_it_is)
                .map_err(|e| TransportError::hop("cannot open", name, e))?;
            let actual = factory.static_config();
            let found = HopSettings {
                queue: actual.subscriber_max_buffer_size(),
                safe_overflow: actual.has_safe_overflow(),
                history: actual.history_size(),
                borrowed: actual.subscriber_max_borrowed_samples(),
                max_publishers: actual.max_publishers(),
                max_subscribers: actual.max_subscribers(),
                acknowledged: settings.acknowledged,
            };
            tracing::warn!(
                "{name} was created by another program with other settings than fitroom's \
                 {label} hop asks for; fitroom uses it as it is. {} That program should open \
                 the service without asking for settings (iceoryx2's open or open_or_create \
                 with only the payload type), or start after the kiosk.",
                differences(settings, &found)
            );
            factory
        }
    };
    let actual = factory.static_config();
    let effective = adapt_to_service(
        settings,
        actual.subscriber_max_buffer_size(),
        actual.history_size(),
        actual.has_safe_overflow(),
    );
    Ok((factory, effective))
}

/// The settings the ports of a hop use on a service that has a subscriber buffer of at
/// most `max_buffer`, a history of `history` and (or not) safe overflow: a reader's queue
/// and history request no larger than the service allows.
#[must_use]
pub(crate) fn adapt_to_service(
    wanted: &HopSettings,
    max_buffer: usize,
    history: usize,
    safe_overflow: bool,
) -> HopSettings {
    let queue = wanted.queue.min(max_buffer).max(1);
    HopSettings {
        queue,
        history: wanted.history.min(history).min(queue),
        safe_overflow,
        ..*wanted
    }
}

/// One sentence per setting in which `found` differs from `wanted`, with its consequence.
#[must_use]
pub(crate) fn differences(wanted: &HopSettings, found: &HopSettings) -> String {
    let mut out = Vec::new();
    if found.queue < wanted.queue {
        out.push(format!(
            "subscriber_max_buffer_size is {} (fitroom asks for {}): its reader queues {} samples.",
            found.queue, wanted.queue, found.queue
        ));
    }
    if found.history < wanted.history {
        out.push(format!(
            "history_size is {} (fitroom asks for {}): a reader that joins late waits for the next sample.",
            found.history, wanted.history
        ));
    }
    if found.safe_overflow != wanted.safe_overflow {
        out.push(if wanted.safe_overflow {
            "enable_safe_overflow is false (fitroom asks for true): its writer drops a sample for a full reader instead of waiting.".to_owned()
        } else {
            "enable_safe_overflow is true (replay asks for false): a slow reader may lose samples.".to_owned()
        });
    }
    if found.borrowed < wanted.borrowed {
        out.push(format!(
            "subscriber_max_borrowed_samples is {} (fitroom asks for {}).",
            found.borrowed, wanted.borrowed
        ));
    }
    if found.max_subscribers != wanted.max_subscribers {
        out.push(format!(
            "max_subscribers is {} (ipc.max-subscribers is {}).",
            found.max_subscribers, wanted.max_subscribers
        ));
    }
    if found.max_publishers != wanted.max_publishers {
        out.push(format!(
            "max_publishers is {} (ipc.max-publishers is {}).",
            found.max_publishers, wanted.max_publishers
        ));
    }
    out.join(" ")
}

/// The acknowledgement channel's data service: one `u64`, the latest id taken.
fn ack_service<S: Service>(
    node: &Node<S>,
    name: &str,
) -> Result<PortFactory<S, u64, ()>, TransportError> {
    node.service_builder(&service_name(name)?)
        .publish_subscribe::<u64>()
        .enable_safe_overflow(true)
        .subscriber_max_buffer_size(ACK_QUEUE)
        .history_size(0)
        .open_or_create()
        .map_err(|e| TransportError::hop("cannot open", name, e))
}

fn event_service<S: Service>(
    node: &Node<S>,
    name: &str,
    create: bool,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<S>, TransportError> {
    let builder = node.service_builder(&service_name(name)?).event();
    let result = if create {
        builder.open_or_create().map_err(|e| format!("{e:?}"))
    } else {
        builder.open().map_err(|e| format!("{e:?}"))
    };
    result.map_err(|e| TransportError::hop("cannot open the event service", name, e))
}

fn notifier<S: Service>(
    node: &Node<S>,
    name: &str,
    create: bool,
) -> Result<Notifier<S>, TransportError> {
    event_service(node, name, create)?
        .notifier_builder()
        .create()
        .map_err(|e| TransportError::hop("cannot create a notifier on", name, e))
}

fn listener<S: Service>(
    node: &Node<S>,
    name: &str,
    create: bool,
) -> Result<Listener<S>, TransportError> {
    event_service(node, name, create)?
        .listener_builder()
        .create()
        .map_err(|e| TransportError::hop("cannot create a listener on", name, e))
}

/// Anything the event loop can wait on.
pub trait Attachable<S: Service> {
    #[doc(hidden)]
    fn wake_listener(&self) -> Option<&Listener<S>>;
}

/// Drains a listener's pending notifications (the data is read separately).
pub(crate) fn drain_notifications<S: Service>(listener: &Listener<S>) {
    let _ = listener.try_wait(|_| {});
}

/// The readers a writer last saw (see [`HopWriter::welcome_late_readers`]).
#[derive(Debug, Default)]
pub struct KnownReaders {
    ids: Vec<iceoryx2::identifiers::UniqueSubscriberId>,
}

/// Whether and how the writer sends a sample it filled.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Publish {
    /// Send it and wake the readers.
    Send,
    /// Give the loan back unsent.
    Discard,
}

/// The writing end of a hop.
pub struct HopWriter<S: Service, P: HopPayload + ?Sized, H: HopHeader> {
    decl: HopDecl,
    service_name: String,
    factory: PortFactory<S, P, H>,
    publisher: Publisher<S, P, H>,
    notifier: Notifier<S>,
    /// Acknowledged hops (lossless mode): the readers' acknowledgements.
    acks: Option<(Subscriber<S, u64, ()>, Listener<S>)>,
}

impl<S: Service, P: HopPayload + ?Sized, H: HopHeader> Debug for HopWriter<S, P, H> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("HopWriter")
            .field("service", &self.service_name)
            .field("acknowledged", &self.acks.is_some())
            .finish_non_exhaustive()
    }
}

impl<S: Service, P: HopPayload + ?Sized, H: HopHeader> HopWriter<S, P, H> {
    pub(crate) fn open(
        node: &Node<S>,
        names: &ServiceNames,
        ipc: &IpcConfig,
        hop: Hop<P, H>,
        initial_len: usize,
    ) -> Result<Self, TransportError> {
        let decl = hop.decl;
        let settings = decl.settings(ipc);
        let service_name = (decl.service)(names);
        let (factory, actual) =
            data_service::<S, P, H>(node, &service_name, decl.label, &settings, true)?;
        // On a service without safe overflow, lossless mode waits (bounded) for a full
        // reader; live mode never waits: a service another program created without safe
        // overflow gets a writer that drops the sample for a full reader at once.
        let bounded_wait = (!actual.safe_overflow).then(|| {
            if settings.safe_overflow {
                Duration::ZERO
            } else {
                ipc.lossless_timeout()
            }
        });
        let publisher =
            P::publisher(&factory, &settings, bounded_wait, initial_len).map_err(|e| {
                let full = matches!(e, PublisherCreateError::ExceedsMaxSupportedPublishers);
                port_error(
                    node,
                    &factory,
                    "cannot create the writer of",
                    &service_name,
                    e,
                    full.then_some(PortKind::Publishers),
                )
            })?;
        let notifier = notifier(node, &(decl.ready)(names), true)?;
        let acks = match decl.consumed {
            Some((data, ready)) if settings.acknowledged => {
                let name = data(names);
                let subscriber = ack_service(node, &name)?
                    .subscriber_builder()
                    .buffer_size(ACK_QUEUE)
                    .create()
                    .map_err(|e| TransportError::hop("cannot subscribe to", &name, e))?;
                Some((subscriber, listener(node, &ready(names), true)?))
            }
            _ => None,
        };
        Ok(Self {
            decl,
            service_name,
            factory,
            publisher,
            notifier,
            acks,
        })
    }

    /// The data service's name.
    #[must_use]
    pub fn service_name(&self) -> &str {
        &self.service_name
    }

    /// Readers subscribed to the hop now (the pipeline's own and any taps).
    #[must_use]
    pub fn readers(&self) -> usize {
        self.factory.dynamic_config().number_of_subscribers()
    }

    /// Whether this writer sends only on its reader's credit (lossless mode).
    #[must_use]
    pub fn is_acknowledged(&self) -> bool {
        self.acks.is_some()
    }

    /// Wakes the readers (a failure is logged: the readers still find the sample on their
    /// next wake-up).
    pub fn notify(&self) {
        if let Err(e) = self.notifier.notify() {
            tracing::warn!("cannot wake the readers of {}: {e:?}", self.service_name);
        }
    }

    /// Calls `on_ack` with every acknowledgement received since the last call.
    pub fn drain_acks(&self, mut on_ack: impl FnMut(u64)) {
        let Some((subscriber, listener)) = &self.acks else {
            return;
        };
        drain_notifications(listener);
        loop {
            match subscriber.receive() {
                Ok(Some(sample)) => on_ack(*sample.payload()),
                Ok(None) => break,
                Err(e) => {
                    tracing::warn!(
                        "cannot receive the acknowledgements of {}: {e:?}",
                        self.decl.label
                    );
                    break;
                }
            }
        }
    }

    /// A reader that subscribed since the last call gets the history (delivered when the
    /// publisher updates its connections) and a wake-up to read it. `known` holds the
    /// readers of the last call and is updated; returns whether a new one was welcomed.
    /// Readers are told apart by their iceoryx2 ids, so one that joins in the same second
    /// as another leaves is welcomed too (the count alone would not change).
    pub fn welcome_late_readers(&self, known: &mut KnownReaders) -> bool {
        if let Err(e) = self.publisher.update_connections() {
            tracing::warn!(
                "cannot update the connections of {}: {e:?}",
                self.service_name
            );
        }
        let mut now = Vec::with_capacity(known.ids.len() + 1);
        self.factory.dynamic_config().list_subscribers(|details| {
            now.push(details.subscriber_id);
            iceoryx2::prelude::CallbackProgression::Continue
        });
        let joined = now.iter().any(|id| !known.ids.contains(id));
        known.ids = now;
        if joined {
            self.notify();
        }
        joined
    }
}

impl<S: Service, T: Debug + ZeroCopySend + Copy + 'static, H: HopHeader> HopWriter<S, [T], H> {
    /// Loans a slice of `len` elements in shared memory, lets `fill` write the payload
    /// and the header in place, and sends it (waking the readers) when `fill` says so.
    pub fn write_slice(
        &self,
        len: usize,
        header: H,
        fill: impl FnOnce(&mut H, &mut [T]) -> anyhow::Result<Publish>,
    ) -> anyhow::Result<Publish>
    where
        T: Default,
        H: Default,
    {
        let mut sample = self
            .publisher
            .loan_slice(len)
            .map_err(|e| TransportError::hop("cannot loan a sample of", &self.service_name, e))?;
        let mut h = header;
        let publish = fill(&mut h, sample.payload_mut())?;
        if publish == Publish::Discard {
            return Ok(publish);
        }
        *sample.user_header_mut() = h;
        sample
            .send()
            .map_err(|e| TransportError::hop("cannot send on", &self.service_name, e))?;
        self.notify();
        Ok(Publish::Send)
    }
}

impl<S: Service, P: Debug + ZeroCopySend + 'static> HopWriter<S, P, ()> {
    /// Loans a sample initialised to `init`, lets `fill` complete it in place, and sends
    /// it (waking the readers) when `fill` says so.
    pub fn write(
        &self,
        init: P,
        fill: impl FnOnce(&mut P) -> anyhow::Result<Publish>,
    ) -> anyhow::Result<Publish> {
        let mut sample = self
            .publisher
            .loan_uninit()
            .map_err(|e| TransportError::hop("cannot loan a sample of", &self.service_name, e))?
            .write_payload(init);
        let publish = fill(sample.payload_mut())?;
        if publish == Publish::Discard {
            return Ok(publish);
        }
        sample
            .send()
            .map_err(|e| TransportError::hop("cannot send on", &self.service_name, e))?;
        self.notify();
        Ok(Publish::Send)
    }
}

impl<S: Service, P: HopPayload + ?Sized, H: HopHeader> Attachable<S> for HopWriter<S, P, H> {
    fn wake_listener(&self) -> Option<&Listener<S>> {
        self.acks.as_ref().map(|(_, l)| l)
    }
}

/// Which reader of a hop this is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ReaderRole {
    /// The pipeline's own reader: creates the hop if it does not exist yet, and
    /// acknowledges what it takes in lossless mode.
    Pipeline,
    /// An observer (the load test): opens only what exists, never acknowledges, so the
    /// pipeline's own settings and credit stand.
    Tap,
    /// A program that stands for a simulator (`fitroom bridge`): opens only what exists
    /// and asks for nothing but the payload and header types, as docs/contracts.md tells
    /// a simulator to ("What a simulator should ask for"). Its queue is the service's
    /// subscriber buffer (bounded; the writer drops the oldest for it when it is full),
    /// its history the service's. Never acknowledges.
    Simulator,
}

/// The reading end of a hop.
pub struct HopReader<S: Service, P: HopPayload + ?Sized, H: HopHeader> {
    decl: HopDecl,
    service_name: String,
    subscriber: Subscriber<S, P, H>,
    listener: Listener<S>,
    /// Acknowledged hops (lossless mode): the acknowledgement publisher and notifier.
    acks: Option<(Publisher<S, u64, ()>, Notifier<S>)>,
}

impl<S: Service, P: HopPayload + ?Sized, H: HopHeader> Debug for HopReader<S, P, H> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("HopReader")
            .field("service", &self.service_name)
            .field("acknowledges", &self.acks.is_some())
            .finish_non_exhaustive()
    }
}

impl<S: Service, P: HopPayload + ?Sized, H: HopHeader> HopReader<S, P, H> {
    pub(crate) fn open(
        node: &Node<S>,
        names: &ServiceNames,
        ipc: &IpcConfig,
        hop: Hop<P, H>,
        role: ReaderRole,
    ) -> Result<Self, TransportError> {
        let decl = hop.decl;
        let settings = decl.settings(ipc);
        let create = role == ReaderRole::Pipeline;
        let service_name = (decl.service)(names);
        let (factory, subscriber) = if role == ReaderRole::Simulator {
            // Only the types: opening checks nothing else, so whatever the kiosk's `[ipc]`
            // says this reader fits, and it never creates a service with settings of its
            // own. No buffer size or history request: the service's maximum of both.
            let builder = node
                .service_builder(&self::service_name(&service_name)?)
                .publish_subscribe::<P>()
                .user_header::<H>();
            let factory = P::open_existing(builder)
                .map_err(|e| TransportError::hop("cannot open", &service_name, e))?;
            let subscriber = factory.subscriber_builder().create();
            (factory, subscriber)
        } else {
            let (factory, actual) =
                data_service::<S, P, H>(node, &service_name, decl.label, &settings, create)?;
            // A reader that joins late asks for the hop's history (the latest parameters),
            // as much of it and as deep a queue as the service has.
            let subscriber = factory
                .subscriber_builder()
                .buffer_size(actual.queue)
                .history_request(actual.history)
                .create();
            (factory, subscriber)
        };
        let subscriber = subscriber.map_err(|e| {
            let full = matches!(e, SubscriberCreateError::ExceedsMaxSupportedSubscribers);
            port_error(
                node,
                &factory,
                "cannot subscribe to",
                &service_name,
                e,
                full.then_some(PortKind::Subscribers),
            )
        })?;
        let listener = listener(node, &(decl.ready)(names), create)?;
        let acks = match decl.consumed {
            Some((data, ready)) if settings.acknowledged && create => {
                let name = data(names);
                let publisher = ack_service(node, &name)?
                    .publisher_builder()
                    .create()
                    .map_err(|e| TransportError::hop("cannot create the writer of", &name, e))?;
                Some((publisher, notifier(node, &ready(names), true)?))
            }
            _ => None,
        };
        let reader = Self {
            decl,
            service_name,
            subscriber,
            listener,
            acks,
        };
        // A lossless writer that waits for its reader learns that one is here.
        reader.wake_writer();
        Ok(reader)
    }

    /// The data service's name.
    #[must_use]
    pub fn service_name(&self) -> &str {
        &self.service_name
    }

    /// Takes the oldest queued sample and hands its header and payload, in place in
    /// shared memory, to `read`; the sample goes back to the writer when `read` returns.
    /// `Ok(None)`: nothing is queued.
    pub fn take<R>(&self, read: impl FnOnce(&H, &P) -> R) -> Result<Option<R>, TransportError> {
        P::receive(&self.subscriber, read)
            .map_err(|e| TransportError::hop("cannot receive from", &self.service_name, e))
    }

    /// Whether a sample is queued (what a poll before the next frame asks; an error
    /// counts as nothing queued, and [`Self::take`] reports it).
    #[must_use]
    pub fn has_samples(&self) -> bool {
        self.subscriber.has_samples().unwrap_or(false)
    }

    /// Lossless mode: tells the writer that the sample `id` was taken (its credit). A
    /// no-op for a live hop or a tap.
    pub fn acknowledge(&self, id: u64) {
        let Some((publisher, notifier)) = &self.acks else {
            return;
        };
        if let Err(e) = publisher.send_copy(id) {
            tracing::warn!("cannot acknowledge {} {id}: {e:?}", self.decl.label);
        }
        if let Err(e) = notifier.notify() {
            tracing::warn!("cannot wake the writer of {}: {e:?}", self.decl.label);
        }
    }

    fn wake_writer(&self) {
        if let Some((_, notifier)) = &self.acks
            && let Err(e) = notifier.notify()
        {
            tracing::warn!("cannot wake the writer of {}: {e:?}", self.decl.label);
        }
    }
}

impl<S: Service, P: HopPayload + ?Sized, H: HopHeader> Attachable<S> for HopReader<S, P, H> {
    fn wake_listener(&self) -> Option<&Listener<S>> {
        Some(&self.listener)
    }
}

/// How many writers and readers a hop has now ([`crate::Transport::ports_of`]; the
/// kiosk's readiness probe). Declared here, beside [`ports_of`] that fills it, so this
/// module needs nothing of the node's.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct HopPorts {
    pub writers: usize,
    pub readers: usize,
}

/// How many writers and readers `hop` has (see [`crate::Transport::ports_of`]); `None`
/// while its service does not exist.
pub(crate) fn ports_of<S: Service, P: HopPayload + ?Sized, H: HopHeader>(
    node: &Node<S>,
    names: &ServiceNames,
    hop: Hop<P, H>,
) -> Result<Option<HopPorts>, TransportError> {
    use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenError as E;
    let name = (hop.decl.service)(names);
    let builder = node
        .service_builder(&service_name(&name)?)
        .publish_subscribe::<P>()
        .user_header::<H>();
    match P::open_existing(builder) {
        Ok(factory) => {
            let dynamic = factory.dynamic_config();
            Ok(Some(HopPorts {
                writers: dynamic.number_of_publishers(),
                readers: dynamic.number_of_subscribers(),
            }))
        }
        Err(E::DoesNotExist) => Ok(None),
        Err(e) => Err(TransportError::hop("cannot open", &name, e)),
    }
}

/// The processes holding `kind` ports of `hop`'s service (see
/// [`crate::Transport::holders_of`]); `None` while the service does not exist.
pub(crate) fn holders_of<S: Service, P: HopPayload + ?Sized, H: HopHeader>(
    node: &Node<S>,
    names: &ServiceNames,
    hop: Hop<P, H>,
    kind: PortKind,
) -> Result<Option<Vec<crate::PortHolder>>, TransportError> {
    use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenError as E;
    let name = (hop.decl.service)(names);
    let builder = node
        .service_builder(&service_name(&name)?)
        .publish_subscribe::<P>()
        .user_header::<H>();
    match P::open_existing(builder) {
        Ok(factory) => Ok(Some(holders(node.config(), &factory, kind))),
        Err(E::DoesNotExist) => Ok(None),
        Err(e) => Err(TransportError::hop("cannot open", &name, e)),
    }
}

#[cfg(test)]
mod tests {
    use fitroom_shared_types::services::IpcConfig;

    use super::*;
    use crate::{Local, SIMULATION_PARAMETERS, Transport};

    fn isolated(name: &str) -> IpcConfig {
        IpcConfig {
            service_root: format!("fitroom-{name}-{}", std::process::id()),
            iceoryx2_prefix: format!("fitroom{name}{}_", std::process::id()),
            ..IpcConfig::default()
        }
    }

    fn parameters(session: u64) -> fitroom_shared_types::SimulationParameters {
        // SAFETY: the type is plain old data (`Pod`): all zero bytes is a valid value.
        let mut p: fitroom_shared_types::SimulationParameters = unsafe { std::mem::zeroed() };
        p.session = session;
        p
    }

    #[test]
    fn a_simulator_that_created_the_parameters_service_first_with_its_own_settings_is_served() {
        use iceoryx2::prelude::{NodeBuilder, ServiceName};
        let ipc = isolated("first");
        let config = crate::iceoryx2_config(&ipc).unwrap();
        let simulator = NodeBuilder::new()
            .config(&config)
            .create::<Local>()
            .unwrap();
        let names = ipc.service_names();
        // Fewer subscribers and a smaller queue than the kiosk asks for, no history and
        // no safe overflow: every setting the kiosk's writer would have refused.
        let service = simulator
            .service_builder(&ServiceName::new(&names.simulation_parameters()).unwrap())
            .publish_subscribe::<fitroom_shared_types::SimulationParameters>()
            .max_subscribers(2)
            .max_publishers(1)
            .subscriber_max_buffer_size(1)
            .history_size(0)
            .enable_safe_overflow(false)
            .create()
            .unwrap();
        let subscriber = service.subscriber_builder().create().unwrap();

        let kiosk_ipc = IpcConfig {
            max_subscribers: 8,
            ..ipc.clone()
        };
        let transport = Transport::<Local>::open(&kiosk_ipc, "fitroom-test").unwrap();
        let writer = transport.writer(SIMULATION_PARAMETERS, 0).unwrap();
        // The simulator does not read: its one-sample queue fills, and the writer drops
        // the next samples for it instead of waiting (a wait would never end here).
        for session in 1..=3 {
            writer
                .write(parameters(session), |_| Ok(Publish::Send))
                .unwrap();
        }
        let received = subscriber.receive().unwrap().unwrap();
        assert_eq!(received.payload().session, 1);
        drop(received);
        assert!(subscriber.receive().unwrap().is_none());
        // The kiosk's own reader adapts too (a tap here: the parameters have no pipeline
        // reader); the service admits no third subscriber, so a tap is refused with a
        // message that names the setting.
        let second = transport.reader(SIMULATION_PARAMETERS, ReaderRole::Tap);
        assert!(second.is_ok(), "{:?}", second.err());
        let third = transport.reader(SIMULATION_PARAMETERS, ReaderRole::Tap);
        let message = third.err().map(|e| e.to_string()).unwrap_or_default();
        assert!(message.contains("max-subscribers"), "{message}");
    }

    #[test]
    fn readers_ask_for_no_more_queue_or_history_than_the_service_has() {
        let wanted = SIMULATION_PARAMETERS.decl.settings(&IpcConfig::default());
        let on_defaults = adapt_to_service(&wanted, 2, 0, true);
        assert_eq!((on_defaults.queue, on_defaults.history), (2, 0));
        let roomy = adapt_to_service(&wanted, 64, 8, true);
        assert_eq!((roomy.queue, roomy.history), (wanted.queue, wanted.history));
        let found = HopSettings {
            queue: 2,
            history: 0,
            max_subscribers: 2,
            ..wanted
        };
        let said = differences(&wanted, &found);
        assert!(
            said.contains("subscriber_max_buffer_size is 2")
                && said.contains("history_size is 0")
                && said.contains("max_subscribers is 2"),
            "{said}"
        );
        assert_eq!(differences(&wanted, &wanted), "");
    }

    #[test]
    fn a_reader_that_replaces_another_between_two_checks_is_welcomed() {
        let ipc = IpcConfig {
            service_root: format!("fitroom-welcome-{}", std::process::id()),
            iceoryx2_prefix: format!("fitroomwl{}_", std::process::id()),
            ..IpcConfig::default()
        };
        let transport = Transport::<Local>::open(&ipc, "fitroom-test").unwrap();
        let writer = transport.writer(SIMULATION_PARAMETERS, 0).unwrap();
        let mut known = KnownReaders::default();
        assert!(!writer.welcome_late_readers(&mut known), "nobody joined");
        let first = transport
            .reader(SIMULATION_PARAMETERS, ReaderRole::Tap)
            .unwrap();
        assert!(writer.welcome_late_readers(&mut known), "the first joined");
        assert!(!writer.welcome_late_readers(&mut known), "nobody new");
        // One leaves and another joins before the next check: the count stays 1.
        drop(first);
        let _second = transport
            .reader(SIMULATION_PARAMETERS, ReaderRole::Tap)
            .unwrap();
        assert!(
            writer.welcome_late_readers(&mut known),
            "the replacement was not welcomed"
        );
    }
}
