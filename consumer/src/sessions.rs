//! Shopper sessions: which frames form a subject's one-second windows (Alg. 4) and when
//! contract 3 is emitted — a pure state machine over the processor's
//! [`FrameMeasurement`]s, with no clock but their sensor timestamps.
//!
//! The rules, in the order [`SessionTracker::push_events`] applies them:
//!
//! - **Sessions are per `(source_id, subject)`**, numbered from 1, increasing for the
//!   life of the tracker. A session **starts** at its subject's first *used* frame: a
//!   subject whose every frame is rejected never gets one.
//! - **End of stream** (`is_end_of_stream()`) ends every session *of that source*
//!   ([`EndReason::EndOfStream`]): on a single-sensor kiosk that is all of them, and one
//!   replay ending does not cut another sensor's shopper short. The source's timestamp
//!   history is forgotten, so a replay may start again from 0.
//! - **Timestamps** are checked per source. A jump of more than `session.max-gap-ms`
//!   either way means the stream was interrupted or restarted: the source's sessions end
//!   ([`EndReason::TimestampGap`]) and the frame is handled as the first of a new stream.
//!   A smaller step that is not forwards is rejected as [`Rejection::OutOfOrder`].
//! - **Leaving**: a frame of the source in which an open session's subject is absent —
//!   rejected with `NoTrackedSubject` / `NoSubjectPixels`, labelled subject 0, or naming
//!   another subject (the middleware now tracks someone else) — counts one absent frame;
//!   any other frame of the subject resets the count. `session.leave-after-frames`
//!   consecutive absent frames end the session ([`EndReason::Left`]). A shopper who comes
//!   back later gets a new session number.
//! - **Windows tumble**: a session emits one [`SimulationParametersV2`] per completed
//!   window of `window.frames` used frames, for as long as the shopper stays (a kiosk
//!   wants updates); the session number stays, the window counter of
//!   [`SessionEvent::Window`] increases from 1. A window's `frames_rejected` counts the
//!   rejected frames of its subject (or of subject 0 on its source) since the previous
//!   window of the session completed. Its bounds are the timestamps of its first and last
//!   used frames.
//! - **Partial windows are never emitted**: a session that ends, or a window that
//!   outgrows `window.max-span-ms`, drops its partial window and counts its frames as
//!   discarded.
//! - **Every frame is accounted for** in [`TrackerStats`]: `frames_in = end_of_stream +
//!   frames_used + frames_rejected`, and `frames_used = frames_emitted + frames_discarded +`
//!   [`SessionTracker::frames_pending`]. A value the processor marked measured but that is
//!   not finite and positive is ignored (and counted), and a frame left with nothing to
//!   average is rejected as [`Rejection::NothingMeasured`]. Nothing panics on any input.
//! - **Nothing beyond a sensor's range is averaged**: a measurement carrying a finite
//!   value the window would use that lies beyond [`MAX_RANGE_MM`] (20 m) — a measure, a
//!   fitted radius, or a sphere centre farther from the camera (a lost joint's centre is
//!   never used) — is rejected whole as [`Rejection::OutOfRange`]. The processor never
//!   sends one; a measurement injected on the measurements hop may.
//!
//! [`MAX_RANGE_MM`]: fitroom_shared_types::measurement::MAX_RANGE_MM
//! - **Memory is bounded**: at most `session.max-open-sessions` sessions (a new subject
//!   beyond that ends the one seen least recently, [`EndReason::Evicted`]) and
//!   [`MAX_SOURCES`] sources are tracked; window buffers are reused, so a steady stream
//!   allocates only in the `Vec` that [`SessionTracker::push`] returns on emission.

use bytemuck::Zeroable;
use fitroom_shared_types::measurement::{point_in_range, value_in_range};
use fitroom_shared_types::parameters::{GARMENT_CUT_NONE, GARMENT_ID_LEN, GARMENT_SIZE_LEN};
use fitroom_shared_types::{
    CapsuleParameters, FloorPlane, FrameMeasurement, JOINT_COUNT, Joint, LAYOUT1_MEASURE_COUNT,
    Measure, NoSphereReason, PARAMETERS_VERSION, RejectReason, SimulationParameters,
    SimulationParametersJson, SimulationParametersV2, SphereParameters,
};

use crate::config::{ConfigError, ConsumerConfig};
use crate::garments::{BodyDimension, Garment, ReferenceBody};
use crate::scale::{ZScale, scale_factors};
use crate::temporal_averaging::{FrameSample, PushOutcome, WindowAverager, WindowEstimate};

/// Most sources whose timestamps are tracked at once; a new source beyond it forgets the
/// one seen least recently (ending its sessions).
pub const MAX_SOURCES: usize = 64;

/// Why the consumer did not use a frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Rejection {
    /// The processor rejected the frame.
    Processor(RejectReason),
    /// The processor rejected the frame with a code this build does not know.
    UnknownCode,
    /// Marked measured, but labelled subject 0 (nobody tracked).
    NoSubject,
    /// Not later than the previous frame of its source (and within the gap).
    OutOfOrder,
    /// Marked measured, but no measure and no sphere is usable.
    NothingMeasured,
    /// Marked measured, but a measure, a radius or a sphere centre lies beyond
    /// [`MAX_RANGE_MM`] (20 m): the measurement did not come from a working processor.
    ///
    /// [`MAX_RANGE_MM`]: fitroom_shared_types::measurement::MAX_RANGE_MM
    OutOfRange,
}

const PROCESSOR_REASONS: usize = RejectReason::ALL.len();

impl Rejection {
    /// Number of distinct rejections ([`Rejection::index`] is below it).
    pub const COUNT: usize = PROCESSOR_REASONS + 5;

    /// A dense index, for counters.
    #[must_use]
    pub fn index(self) -> usize {
        match self {
            Rejection::Processor(r) => RejectReason::ALL
                .iter()
                .position(|&x| x == r)
                .unwrap_or(PROCESSOR_REASONS),
            Rejection::UnknownCode => PROCESSOR_REASONS,
            Rejection::NoSubject => PROCESSOR_REASONS + 1,
            Rejection::OutOfOrder => PROCESSOR_REASONS + 2,
            Rejection::NothingMeasured => PROCESSOR_REASONS + 3,
            Rejection::OutOfRange => PROCESSOR_REASONS + 4,
        }
    }

    /// The rejection with dense index `index`.
    #[must_use]
    pub fn from_index(index: usize) -> Option<Self> {
        if let Some(&r) = RejectReason::ALL.get(index) {
            return Some(Rejection::Processor(r));
        }
        match index.checked_sub(PROCESSOR_REASONS)? {
            0 => Some(Rejection::UnknownCode),
            1 => Some(Rejection::NoSubject),
            2 => Some(Rejection::OutOfOrder),
            3 => Some(Rejection::NothingMeasured),
            4 => Some(Rejection::OutOfRange),
            _ => None,
        }
    }

    /// A snake_case label, for counters and logs.
    #[must_use]
    pub fn label(self) -> &'static str {
        match self {
            Rejection::Processor(r) => r.label(),
            Rejection::UnknownCode => "unknown_reject_code",
            Rejection::NoSubject => "measured_without_subject",
            Rejection::OutOfOrder => "out_of_order",
            Rejection::NothingMeasured => "nothing_measured",
            Rejection::OutOfRange => "value_out_of_range",
        }
    }

    /// True when the rejection says the subject is not in the frame.
    fn is_absence(self) -> bool {
        matches!(
            self,
            Rejection::Processor(RejectReason::NoTrackedSubject | RejectReason::NoSubjectPixels)
                | Rejection::NoSubject
        )
    }

    fn of(m: &FrameMeasurement) -> Option<Self> {
        if m.rejected != 0 {
            return Some(
                u8::try_from(m.rejected)
                    .ok()
                    .and_then(RejectReason::from_code)
                    .map_or(Rejection::UnknownCode, Rejection::Processor),
            );
        }
        if m.subject == 0 {
            return Some(Rejection::NoSubject);
        }
        has_value_out_of_range(m).then_some(Rejection::OutOfRange)
    }
}

/// True when `m` carries a finite value that the window would use and that lies beyond
/// `MAX_RANGE_MM`: a measure marked measured, a fitted sphere's radius or centre, or
/// the centre of an unfitted sphere whose joint was not lost. Non-finite values are not
/// looked at here: [`FrameSample::from_measurement`] ignores them (and counts them).
fn has_value_out_of_range(m: &FrameMeasurement) -> bool {
    let beyond = |v: f32| v.is_finite() && !value_in_range(v);
    let centre_beyond = |c: [f32; 3]| c.iter().all(|v| v.is_finite()) && !point_in_range(c);
    let measure_beyond = Measure::ALL
        .iter()
        .any(|&measure| m.measure(measure).is_ok_and(beyond));
    measure_beyond
        || Joint::ALL.iter().any(|&joint| match m.sphere(joint) {
            Ok(sphere) => beyond(sphere.radius_mm) || centre_beyond(sphere.center_mm),
            Err(NoSphereReason::JointLost) => false,
            Err(_) => centre_beyond(m.spheres[joint.index()].center_mm),
        })
}

impl std::fmt::Display for Rejection {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Rejection::Processor(r) => write!(f, "{r}"),
            Rejection::UnknownCode => f.write_str("the processor's reject code is unknown"),
            Rejection::NoSubject => f.write_str("measured, but no subject is labelled"),
            Rejection::OutOfOrder => f.write_str("not later than the previous frame"),
            Rejection::NothingMeasured => f.write_str("no measure or sphere is usable"),
            Rejection::OutOfRange => f.write_str("a measured value lies beyond 20 m"),
        }
    }
}

/// Why a session ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum EndReason {
    /// `session.leave-after-frames` consecutive frames without the subject.
    Left,
    /// The source's timestamps jumped by more than `session.max-gap-ms`.
    TimestampGap,
    /// The source sent end-of-stream.
    EndOfStream,
    /// Too many open sessions or sources; this one was seen least recently.
    Evicted,
    /// [`SessionTracker::end_all`] (the consumer is shutting down).
    Shutdown,
}

impl EndReason {
    pub const ALL: [EndReason; 5] = [
        EndReason::Left,
        EndReason::TimestampGap,
        EndReason::EndOfStream,
        EndReason::Evicted,
        EndReason::Shutdown,
    ];

    /// A snake_case label, for counters and logs.
    #[must_use]
    pub fn label(self) -> &'static str {
        match self {
            EndReason::Left => "left",
            EndReason::TimestampGap => "timestamp_gap",
            EndReason::EndOfStream => "end_of_stream",
            EndReason::Evicted => "evicted",
            EndReason::Shutdown => "shutdown",
        }
    }
}

/// What a measurement changed.
// The window variant is large, but events are moved into a Vec the caller reuses, so
// the size costs a copy once a second, not an allocation.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SessionEvent {
    Started {
        session: u64,
        source_id: u32,
        subject: u32,
        /// Sensor time of the session's first used frame.
        timestamp_us: u64,
    },
    /// A window completed: contract 3, with `emitted_monotonic_ns` left 0 for the IPC
    /// loop to set.
    Window {
        /// 1 for the session's first window, increasing.
        window: u32,
        parameters: SimulationParametersV2,
    },
    Ended {
        session: u64,
        source_id: u32,
        subject: u32,
        reason: EndReason,
        /// Windows the session emitted.
        windows_emitted: u32,
        /// Used frames of the session that no emitted window holds.
        frames_discarded: u32,
    },
}

/// Counts over the tracker's life; see the invariants in the [module docs](self).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct TrackerStats {
    /// Every measurement pushed.
    pub frames_in: u64,
    /// End-of-stream markers (neither used nor rejected).
    pub end_of_stream: u64,
    /// Frames that joined a session's window.
    pub frames_used: u64,
    /// Frames not used, for any reason.
    pub frames_rejected: u64,
    /// Indexed by [`Rejection::index`].
    pub rejected: [u64; Rejection::COUNT],
    /// Values the processor marked measured that were not finite and positive.
    pub values_ignored: u64,
    pub sessions_started: u64,
    /// Indexed like [`EndReason::ALL`].
    pub sessions_ended: [u64; EndReason::ALL.len()],
    pub windows_emitted: u64,
    /// Used frames in emitted windows.
    pub frames_emitted: u64,
    /// Partial windows dropped.
    pub windows_discarded: u64,
    /// Used frames in dropped partial windows.
    pub frames_discarded: u64,
}

impl TrackerStats {
    /// Frames rejected for `rejection`.
    #[must_use]
    pub fn rejected(&self, rejection: Rejection) -> u64 {
        self.rejected[rejection.index()]
    }

    /// Every rejection with its count, in index order.
    pub fn rejections(&self) -> impl Iterator<Item = (Rejection, u64)> + '_ {
        self.rejected
            .iter()
            .enumerate()
            .filter_map(|(i, &n)| Rejection::from_index(i).map(|r| (r, n)))
    }

    /// Sessions ended for `reason`.
    #[must_use]
    pub fn ended(&self, reason: EndReason) -> u64 {
        self.sessions_ended[reason as usize]
    }

    /// Sessions ended, for any reason.
    #[must_use]
    pub fn sessions_ended_total(&self) -> u64 {
        self.sessions_ended.iter().sum()
    }
}

#[derive(Debug)]
struct Session {
    number: u64,
    source_id: u32,
    subject: u32,
    window: WindowAverager,
    windows_emitted: u32,
    frames_discarded: u32,
    /// Rejected frames since the current window began.
    window_rejected: u32,
    absent_frames: u32,
    /// Tracker tick of the subject's last frame, for eviction.
    last_seen: u64,
    /// The floor of the session's last used frame that had one, and its source code.
    floor: Option<(FloorPlane, u32)>,
}

#[derive(Debug)]
struct Source {
    source_id: u32,
    last_timestamp_us: u64,
    last_seen: u64,
}

enum Continuity {
    InOrder,
    OutOfOrder,
    /// The first frame of the source, or the first after a gap.
    NewStream {
        gap: bool,
    },
}

/// The consumer's state: open sessions and their windows (Alg. 4), per source.
#[derive(Debug)]
pub struct SessionTracker {
    config: ConsumerConfig,
    /// The garment shown, with its sizes (a size is recommended per window).
    garment: Garment,
    garment_id: [u8; GARMENT_ID_LEN],
    avatar: ReferenceBody,
    sessions: Vec<Session>,
    sources: Vec<Source>,
    spare_windows: Vec<WindowAverager>,
    events: Vec<SessionEvent>,
    next_session: u64,
    tick: u64,
    stats: TrackerStats,
}

impl SessionTracker {
    /// The garment shown (the one whose size each window recommends).
    #[must_use]
    pub fn garment(&self) -> &Garment {
        &self.garment
    }

    /// A tracker with no session open; fails when `config` does not validate.
    pub fn new(config: ConsumerConfig) -> Result<Self, ConfigError> {
        config.validate()?;
        let garment = config
            .garments
            .get(&config.garment)
            .cloned()
            .ok_or_else(|| ConfigError::Invalid {
                key: "garment".to_owned(),
                problem: format!("\"{}\" is not in the catalogue", config.garment),
            })?;
        let mut id: SimulationParameters = Zeroable::zeroed();
        id.set_garment_id(&config.garment);
        let max_sessions = config.session.max_open_sessions as usize;
        Ok(Self {
            garment,
            garment_id: id.garment_id,
            avatar: config.avatar.reference(),
            sessions: Vec::with_capacity(max_sessions),
            sources: Vec::new(),
            spare_windows: Vec::with_capacity(max_sessions),
            events: Vec::new(),
            next_session: 1,
            tick: 0,
            stats: TrackerStats::default(),
            config,
        })
    }

    #[must_use]
    pub fn config(&self) -> &ConsumerConfig {
        &self.config
    }

    /// Numbers the sessions to come after `last` (the last session an earlier instance of
    /// this consumer emitted), so that a restarted consumer never gives a new shopper the
    /// number of an earlier one.
    pub fn continue_after_session(&mut self, last: u64) {
        self.next_session = self.next_session.max(last.saturating_add(1));
    }

    #[must_use]
    pub fn stats(&self) -> &TrackerStats {
        &self.stats
    }

    /// Sessions open now.
    #[must_use]
    pub fn open_sessions(&self) -> usize {
        self.sessions.len()
    }

    /// Used frames waiting in the open sessions' partial windows.
    #[must_use]
    pub fn frames_pending(&self) -> u64 {
        self.sessions.iter().map(|s| s.window.len() as u64).sum()
    }

    /// Feeds one measurement; returns the parameters of every window it completed
    /// (usually none, at most one).
    pub fn push(&mut self, m: &FrameMeasurement) -> Vec<SimulationParametersV2> {
        let mut events = std::mem::take(&mut self.events);
        events.clear();
        self.push_events(m, &mut events);
        let parameters = events
            .drain(..)
            .filter_map(|e| match e {
                SessionEvent::Window { parameters, .. } => Some(parameters),
                _ => None,
            })
            .collect();
        self.events = events;
        parameters
    }

    /// Feeds one measurement; appends what it changed to `events`, in order (a session
    /// that ends before another starts is reported first).
    pub fn push_events(&mut self, m: &FrameMeasurement, events: &mut Vec<SessionEvent>) {
        self.tick += 1;
        self.stats.frames_in += 1;
        if m.is_end_of_stream() {
            self.stats.end_of_stream += 1;
            self.end_sessions(
                |s| s.source_id == m.source_id,
                EndReason::EndOfStream,
                events,
            );
            self.sources.retain(|s| s.source_id != m.source_id);
            return;
        }
        match self.continuity(m, events) {
            Continuity::OutOfOrder => {
                self.reject(m, Rejection::OutOfOrder);
                return;
            }
            Continuity::NewStream { gap: true } => {
                self.end_sessions(
                    |s| s.source_id == m.source_id,
                    EndReason::TimestampGap,
                    events,
                );
            }
            Continuity::InOrder | Continuity::NewStream { gap: false } => {}
        }

        let outcome = match Rejection::of(m) {
            Some(r) => Err(r),
            None => {
                let (sample, ignored) = FrameSample::from_measurement(m);
                self.stats.values_ignored += u64::from(ignored);
                if sample.is_empty() {
                    Err(Rejection::NothingMeasured)
                } else {
                    Ok(sample)
                }
            }
        };

        let present = match outcome {
            Err(r) if r.is_absence() => None,
            _ => Some(m.subject),
        };
        let leave_after = self.config.session.leave_after_frames;
        let tick = self.tick;
        for s in self
            .sessions
            .iter_mut()
            .filter(|s| s.source_id == m.source_id)
        {
            if present == Some(s.subject) {
                s.absent_frames = 0;
                s.last_seen = tick;
            } else {
                s.absent_frames = s.absent_frames.saturating_add(1);
            }
        }
        self.end_sessions(
            |s| s.source_id == m.source_id && s.absent_frames >= leave_after,
            EndReason::Left,
            events,
        );

        match outcome {
            Err(rejection) => self.reject(m, rejection),
            Ok(sample) => self.use_sample(m, sample, events),
        }
    }

    /// Ends every open session, dropping partial windows (e.g. at shutdown).
    pub fn end_all(&mut self, events: &mut Vec<SessionEvent>) {
        self.end_sessions(|_| true, EndReason::Shutdown, events);
    }

    fn continuity(&mut self, m: &FrameMeasurement, events: &mut Vec<SessionEvent>) -> Continuity {
        let tick = self.tick;
        let max_gap_us = self.config.session.max_gap_ms.saturating_mul(1000);
        if let Some(source) = self.sources.iter_mut().find(|s| s.source_id == m.source_id) {
            source.last_seen = tick;
            let last = source.last_timestamp_us;
            if m.timestamp_us.abs_diff(last) > max_gap_us {
                source.last_timestamp_us = m.timestamp_us;
                return Continuity::NewStream { gap: true };
            }
            if m.timestamp_us <= last {
                return Continuity::OutOfOrder;
            }
            source.last_timestamp_us = m.timestamp_us;
            return Continuity::InOrder;
        }
        if self.sources.len() >= MAX_SOURCES
            && let Some(oldest) = self
                .sources
                .iter()
                .enumerate()
                .min_by_key(|(_, s)| s.last_seen)
                .map(|(i, _)| i)
        {
            let gone = self.sources.remove(oldest).source_id;
            self.end_sessions(|s| s.source_id == gone, EndReason::Evicted, events);
        }
        self.sources.push(Source {
            source_id: m.source_id,
            last_timestamp_us: m.timestamp_us,
            last_seen: tick,
        });
        Continuity::NewStream { gap: false }
    }

    fn reject(&mut self, m: &FrameMeasurement, rejection: Rejection) {
        self.stats.frames_rejected += 1;
        self.stats.rejected[rejection.index()] += 1;
        for s in self
            .sessions
            .iter_mut()
            .filter(|s| s.source_id == m.source_id && (m.subject == 0 || s.subject == m.subject))
        {
            s.window_rejected = s.window_rejected.saturating_add(1);
        }
    }

    fn use_sample(
        &mut self,
        m: &FrameMeasurement,
        sample: FrameSample,
        events: &mut Vec<SessionEvent>,
    ) {
        let index = match self
            .sessions
            .iter()
            .position(|s| s.source_id == m.source_id && s.subject == m.subject)
        {
            Some(i) => i,
            None => self.start_session(m, events),
        };
        let Some(session) = self.sessions.get_mut(index) else {
            return;
        };
        session.last_seen = self.tick;
        if m.floor_source != 0
            && m.floor
                .point_mm
                .iter()
                .chain(&m.floor.normal)
                .all(|c| c.is_finite())
        {
            session.floor = Some((m.floor, m.floor_source));
        }
        match session.window.push(sample) {
            PushOutcome::OutOfOrder => {
                // The source check lets only later frames through; kept for safety.
                self.reject(m, Rejection::OutOfOrder);
                return;
            }
            PushOutcome::Added => {}
            PushOutcome::Restarted { discarded_frames } => {
                session.frames_discarded =
                    session.frames_discarded.saturating_add(discarded_frames);
                session.window_rejected = 0;
                self.stats.windows_discarded += 1;
                self.stats.frames_discarded += u64::from(discarded_frames);
            }
            PushOutcome::Completed => {
                if let Some(estimate) = session.window.estimate() {
                    session.windows_emitted = session.windows_emitted.saturating_add(1);
                    let parameters = parameters_of(
                        session,
                        &estimate,
                        self.avatar,
                        &self.garment,
                        self.garment_id,
                        self.config.z_scale,
                    );
                    session.window.clear();
                    session.window_rejected = 0;
                    events.push(SessionEvent::Window {
                        window: session.windows_emitted,
                        parameters,
                    });
                    self.stats.windows_emitted += 1;
                    self.stats.frames_emitted += u64::from(estimate.frames_used);
                }
            }
        }
        self.stats.frames_used += 1;
    }

    /// Opens a session for `m`'s subject; returns its index.
    fn start_session(&mut self, m: &FrameMeasurement, events: &mut Vec<SessionEvent>) -> usize {
        if self.sessions.len() >= self.config.session.max_open_sessions as usize
            && let Some(oldest) = self.sessions.iter().map(|s| s.last_seen).min()
        {
            self.end_sessions(|s| s.last_seen == oldest, EndReason::Evicted, events);
        }
        let window = self.spare_windows.pop().unwrap_or_else(|| {
            WindowAverager::new(
                self.config.window.frames as usize,
                self.config.window.max_span_ms.saturating_mul(1000),
                self.config.averaging,
            )
        });
        let number = self.next_session;
        self.next_session += 1;
        self.stats.sessions_started += 1;
        events.push(SessionEvent::Started {
            session: number,
            source_id: m.source_id,
            subject: m.subject,
            timestamp_us: m.timestamp_us,
        });
        self.sessions.push(Session {
            number,
            source_id: m.source_id,
            subject: m.subject,
            window,
            windows_emitted: 0,
            frames_discarded: 0,
            window_rejected: 0,
            absent_frames: 0,
            last_seen: self.tick,
            floor: None,
        });
        self.sessions.len() - 1
    }

    fn end_sessions(
        &mut self,
        ends: impl Fn(&Session) -> bool,
        reason: EndReason,
        events: &mut Vec<SessionEvent>,
    ) {
        let mut i = 0;
        while i < self.sessions.len() {
            if !ends(&self.sessions[i]) {
                i += 1;
                continue;
            }
            let mut s = self.sessions.remove(i);
            // Completed windows are emitted and cleared at once: what is left is partial.
            let discarded = s.window.clear();
            if discarded > 0 {
                self.stats.windows_discarded += 1;
                self.stats.frames_discarded += discarded as u64;
            }
            let discarded = u32::try_from(discarded).unwrap_or(u32::MAX);
            self.stats.sessions_ended[reason as usize] += 1;
            events.push(SessionEvent::Ended {
                session: s.number,
                source_id: s.source_id,
                subject: s.subject,
                reason,
                windows_emitted: s.windows_emitted,
                frames_discarded: s.frames_discarded.saturating_add(discarded),
            });
            if self.spare_windows.len() < self.config.session.max_open_sessions as usize {
                self.spare_windows.push(s.window);
            }
        }
    }
}

/// Contract 3 for one completed window of `session`, its `z` scale factors by `z_rule`
/// (the consumer's `z-scale`).
fn parameters_of(
    session: &Session,
    e: &WindowEstimate,
    avatar: ReferenceBody,
    garment: &Garment,
    garment_id: [u8; GARMENT_ID_LEN],
    z_rule: ZScale,
) -> SimulationParametersV2 {
    let width_mm = e.body(Measure::ShoulderWidth).value;
    let height_mm = e.body(Measure::Height).value;
    let chest_depth_mm = e.body(Measure::ChestDepth).value;
    // The size the shopper should try, by the garment's size system (its primary
    // dimensions' ranges, or its sizes' fit bodies); the garment is scaled against that
    // size's fit body.
    let choice = garment.recommend_by(|d| e.body(measure_of(d)).value);
    let mut garment_size = [0u8; GARMENT_SIZE_LEN];
    let mut garment_cut = GARMENT_CUT_NONE;
    if let Some(size) = choice.index.and_then(|i| garment.sizes.get(i)) {
        let label = size.size.as_bytes();
        let n = label.len().min(GARMENT_SIZE_LEN);
        garment_size[..n].copy_from_slice(&label[..n]);
        garment_cut = size.cut.code();
    }
    let avatar_scale = scale_factors(width_mm, height_mm, chest_depth_mm, avatar, z_rule);
    let garment_scale = scale_factors(
        width_mm,
        height_mm,
        chest_depth_mm,
        choice.reference,
        z_rule,
    );
    let mut spheres = [SphereParameters::default(); JOINT_COUNT];
    for (out, s) in spheres.iter_mut().zip(&e.spheres) {
        *out = SphereParameters {
            center_mm: s.center_mm,
            radius_mm: s.radius_mm,
            radius_stddev_mm: s.radius_stddev_mm,
            frames_used: s.frames_used,
        };
    }
    let mut parameters = SimulationParametersV2::from_layout1(SimulationParameters {
        session: session.number,
        first_timestamp_us: e.first_timestamp_us,
        last_timestamp_us: e.last_timestamp_us,
        last_capture_monotonic_ns: e.last_capture_monotonic_ns,
        emitted_monotonic_ns: 0,
        version: PARAMETERS_VERSION,
        subject: session.subject,
        source_id: session.source_id,
        frames_used: e.frames_used,
        frames_rejected: session.window_rejected,
        window: session.windows_emitted,
        body_mm: [f32::NAN; LAYOUT1_MEASURE_COUNT],
        body_stddev_mm: [f32::NAN; LAYOUT1_MEASURE_COUNT],
        spheres,
        avatar_scale: avatar_scale.to_array(),
        garment_scale: garment_scale.to_array(),
        garment_id,
        capsules: CapsuleParameters::of_spheres(&spheres),
        garment_size,
        garment_cut,
        garment_size_margin: choice.margin,
        floor_point_mm: session.floor.map_or([f32::NAN; 3], |(f, _)| f.point_mm),
        floor_normal: session.floor.map_or([f32::NAN; 3], |(f, _)| f.normal),
        floor_source: session.floor.map_or(0, |(_, source)| source),
        _pad_floor: 0,
    });
    for (m, v) in Measure::ALL.into_iter().zip(&e.body) {
        parameters.set_body(m, v.value, v.stddev);
    }
    for (m, &turn) in Measure::ALL.into_iter().zip(&e.from_turn) {
        if turn {
            parameters.set_from_turn(m);
        }
    }
    // Contract 3 has one `z_scale` for both meshes: it names the rule the GARMENT's `z`
    // came from, as the garment is what the shopper is fitted with (its size's fit body
    // is the reference that may lack a chest depth); the avatar's `z` uses the same
    // configured rule and, with the built-in references, falls back exactly when the
    // window has no chest depth, which is when the garment's does too.
    parameters.z_scale = garment_scale.z_from.code();
    if let Some(d) = choice.dimension {
        parameters.garment_size_margin_mm = choice.margin_mm;
        parameters.garment_size_dimension = measure_of(d).index() as u32 + 1;
    }
    parameters
}

/// What a shop assistant says of a window's size (`t-shirt, men's L (chest 104 cm)`,
/// [`Garment::shop_words`]), from the window as contract 3 carries it: its size label and
/// cut, whether the size was chosen by a primary dimension, and its measures.
#[must_use]
pub fn size_words(garment: &Garment, parameters: &SimulationParametersV2) -> String {
    words_of(
        garment,
        &parameters.garment_size(),
        parameters.garment_cut,
        parameters.size_dimension(),
        |m| parameters.body_mm(m),
    )
}

/// [`size_words`] from a contract-3 JSON line (as `fitroom demo` and `fitroom replay`
/// read them).
#[must_use]
pub fn size_words_of_json(garment: &Garment, json: &SimulationParametersJson) -> String {
    let (label, cut, dimension) = json
        .scale
        .size
        .as_ref()
        .map_or((String::new(), 0, None), |s| {
            let cut = match s.cut.as_str() {
                "men" => crate::garments::Cut::Men.code(),
                "women" => crate::garments::Cut::Women.code(),
                _ => 0,
            };
            (
                s.size.clone(),
                cut,
                s.dimension.as_deref().and_then(Measure::from_key),
            )
        });
    words_of(garment, &label, cut, dimension, |m| {
        json.body.get(m).unwrap_or(f32::NAN)
    })
}

fn words_of(
    garment: &Garment,
    label: &str,
    cut: u32,
    dimension: Option<Measure>,
    body: impl Fn(Measure) -> f32,
) -> String {
    let index = garment
        .sizes
        .iter()
        .position(|s| s.size == label && s.cut.code() == cut);
    let choice = crate::garments::SizeChoice {
        index,
        reference: index.map_or_else(|| garment.reference(), |i| garment.sizes[i].reference()),
        margin: f32::NAN,
        margin_mm: f32::NAN,
        dimension: dimension
            .and_then(|m| BodyDimension::ALL.into_iter().find(|&d| measure_of(d) == m)),
    };
    garment.shop_words(&choice, |d| body(measure_of(d)))
}

/// The measure a garment's size dimension reads.
#[must_use]
pub fn measure_of(dimension: BodyDimension) -> Measure {
    match dimension {
        BodyDimension::Height => Measure::Height,
        BodyDimension::ChestGirth => Measure::ChestGirth,
        BodyDimension::WaistGirth => Measure::WaistGirth,
        BodyDimension::HipGirth => Measure::HipGirth,
        BodyDimension::ShoulderWidth => Measure::ShoulderWidth,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use fitroom_shared_types::{
        FloorSource, Joint, MEASUREMENT_FLAG_END_OF_STREAM, NotMeasuredReason, RadiusBound, Sphere,
        SphereMeasurement,
    };

    /// Sensor time of frame `i` at 30 fps.
    fn ts(i: u64) -> u64 {
        i * 1_000_000 / 30
    }

    /// A measured frame: height cycles 1755, 1756, 1757 mm; shoulders 415 mm; a head sphere.
    fn measured(i: u64, subject: u32) -> FrameMeasurement {
        let mut m = FrameMeasurement::empty(i, ts(i), subject);
        m.capture_monotonic_ns = 1_000_000_000 + i;
        m.set_measure(Measure::Height, Ok(1755.0 + (i % 3) as f32));
        m.set_measure(Measure::ShoulderWidth, Ok(415.0));
        m.set_measure(Measure::HipWidth, Err(NotMeasuredReason::LimbOverBody));
        m.spheres[Joint::Head.index()] = SphereMeasurement::fitted(Sphere {
            center_mm: [10.0, 700.0, 3000.0],
            radius_mm: 90.0,
            bound: RadiusBound::PlusU,
        });
        m
    }

    fn rejected(i: u64, subject: u32, reason: RejectReason) -> FrameMeasurement {
        let mut m = FrameMeasurement::empty(i, ts(i), subject);
        m.reject(reason);
        m
    }

    fn end_of_stream(i: u64) -> FrameMeasurement {
        let mut m = FrameMeasurement::empty(i, ts(i), 0);
        m.flags = MEASUREMENT_FLAG_END_OF_STREAM;
        m
    }

    /// A tracker showing the fit-body t-shirt (`tshirt`: sizes by shoulder width and
    /// height), whose choices these tests pin.
    fn tracker(frames: u32) -> SessionTracker {
        let mut config = ConsumerConfig::default();
        config.window.frames = frames;
        "tshirt".clone_into(&mut config.garment);
        SessionTracker::new(config).unwrap()
    }

    fn feed(
        t: &mut SessionTracker,
        ms: impl IntoIterator<Item = FrameMeasurement>,
    ) -> Vec<SessionEvent> {
        let mut events = Vec::new();
        for m in ms {
            t.push_events(&m, &mut events);
        }
        events
    }

    fn windows(events: &[SessionEvent]) -> Vec<(u32, SimulationParametersV2)> {
        events
            .iter()
            .filter_map(|e| match e {
                SessionEvent::Window { window, parameters } => Some((*window, *parameters)),
                _ => None,
            })
            .collect()
    }

    fn ends(events: &[SessionEvent]) -> Vec<(u64, EndReason, u32)> {
        events
            .iter()
            .filter_map(|e| match e {
                SessionEvent::Ended {
                    session,
                    reason,
                    frames_discarded,
                    ..
                } => Some((*session, *reason, *frames_discarded)),
                _ => None,
            })
            .collect()
    }

    fn starts(events: &[SessionEvent]) -> Vec<(u64, u32, u32)> {
        events
            .iter()
            .filter_map(|e| match e {
                SessionEvent::Started {
                    session,
                    source_id,
                    subject,
                    ..
                } => Some((*session, *source_id, *subject)),
                _ => None,
            })
            .collect()
    }

    /// The accounting invariants of the module docs.
    fn assert_accounted(t: &SessionTracker) {
        let s = t.stats();
        assert_eq!(
            s.frames_in,
            s.end_of_stream + s.frames_used + s.frames_rejected
        );
        assert_eq!(s.frames_rejected, s.rejected.iter().sum::<u64>());
        assert_eq!(
            s.frames_used,
            s.frames_emitted + s.frames_discarded + t.frames_pending()
        );
        assert_eq!(
            s.sessions_started,
            s.sessions_ended_total() + t.open_sessions() as u64
        );
    }

    #[test]
    fn a_window_reports_the_floor_of_its_last_frame_and_none_without_one() {
        let events = feed(&mut tracker(30), (0..30).map(|i| measured(i, 1)));
        let (_, p) = windows(&events)[0];
        assert_eq!(p.floor_source, 0);
        assert!(p.floor_normal.iter().all(|c| c.is_nan()));
        assert_eq!(p.to_json().floor, None);
        let with_floor = (0..30).map(|i| {
            let mut m = measured(i, 1);
            m.floor_source = u32::from(FloorSource::Estimated.code());
            m.floor = FloorPlane {
                point_mm: [0.0, -1000.0 - i as f32, 0.0],
                normal: [0.0, 1.0, 0.0],
            };
            m
        });
        let events = feed(&mut tracker(30), with_floor);
        let (_, p) = windows(&events)[0];
        assert_eq!(p.floor_source, 3);
        assert_eq!(p.floor_point_mm, [0.0, -1029.0, 0.0], "the last frame's");
        let json = p.to_json_line();
        assert!(
            json.contains(r#""floor":{"point_mm":[0.0,-1029.0,0.0],"normal":[0.0,1.0,0.0],"source":"estimated"}"#),
            "{json}"
        );
    }

    #[test]
    fn z_scale_depth_scales_z_by_the_chest_depth_and_says_where_z_came_from() {
        let mut config = ConsumerConfig::default();
        config.window.frames = 30;
        "tshirt".clone_into(&mut config.garment);
        config.z_scale = ZScale::Depth;
        let mut t = SessionTracker::new(config.clone()).unwrap();
        // A 415 / 1756 mm shopper 265 mm deep: the t-shirt's men's M (fit body 253 mm
        // deep, like the default avatar) is scaled in z by 265 / 253.
        let deep = (0..30).map(|i| {
            let mut m = measured(i, 1);
            m.set_measure(Measure::ChestDepth, Ok(265.0));
            m
        });
        let (_, p) = windows(&feed(&mut t, deep))[0];
        assert_eq!(p.garment_size(), "M");
        assert_eq!(p.garment_scale[2], 265.0 / 253.0);
        assert_eq!(p.avatar_scale[2], 265.0 / 253.0);
        assert_eq!(p.garment_scale[0], 1.0);
        assert_eq!(p.z_scale, fitroom_shared_types::parameters::Z_SCALE_DEPTH);
        assert_eq!(p.to_json().scale.z, Some(ZScale::Depth));
        // No chest depth measured: z falls back to x, and the window says x.
        let mut t = SessionTracker::new(config.clone()).unwrap();
        let (_, p) = windows(&feed(&mut t, (0..30).map(|i| measured(i, 1))))[0];
        assert_eq!(p.garment_scale[2], p.garment_scale[0]);
        assert_eq!(p.z_scale, fitroom_shared_types::parameters::Z_SCALE_X);
        // The paper's rule ignores a measured depth.
        config.z_scale = ZScale::X;
        let mut t = SessionTracker::new(config).unwrap();
        let deep = (0..30).map(|i| {
            let mut m = measured(i, 1);
            m.set_measure(Measure::ChestDepth, Ok(265.0));
            m
        });
        let (_, p) = windows(&feed(&mut t, deep))[0];
        assert_eq!(p.garment_scale[2], 1.0);
        assert_eq!(p.z_scale, fitroom_shared_types::parameters::Z_SCALE_X);
    }

    #[test]
    fn the_default_garment_is_sized_by_the_measured_chest_girth_and_says_so() {
        let mut config = ConsumerConfig::default();
        config.window.frames = 30;
        let garment = config.garments.get(&config.garment).cloned().unwrap();
        let mut t = SessionTracker::new(config).unwrap();
        // A 1756 mm shopper with a 1000 mm chest: EN 13402-3's men's M is 94–102 cm.
        let events = feed(
            &mut t,
            (0..30).map(|i| {
                let mut m = measured(i, 1);
                m.set_measure(Measure::ChestGirth, Ok(1000.0));
                m.set_measure(Measure::WaistGirth, Ok(850.0));
                m
            }),
        );
        let w = windows(&events);
        let p = &w[0].1;
        assert_eq!(p.garment_id(), "tshirt-men-women");
        assert_eq!((p.garment_size().as_str(), p.garment_cut), ("M", 1));
        assert_eq!(p.size_dimension(), Some(Measure::ChestGirth));
        // 1000 mm lies 20 mm inside M's range, from its upper bound (L beyond it).
        assert!(
            (p.garment_size_margin_mm - 20.0).abs() < 1e-3,
            "{}",
            p.garment_size_margin_mm
        );
        assert_eq!(p.body(Measure::ChestGirth), Some(1000.0));
        let json = p.to_json();
        let size = json.scale.size.unwrap();
        assert_eq!(size.dimension.as_deref(), Some("chest_girth_mm"));
        assert_eq!(size_words(&garment, p), "t-shirt, men's M (chest 100 cm)");
        // Without a chest girth the size falls back to the fit bodies' rule.
        let mut t = tracker(30);
        let w = windows(&feed(&mut t, (0..30).map(|i| measured(i, 1))));
        assert_eq!(w[0].1.size_dimension(), None);
        assert!(w[0].1.garment_size_margin_mm.is_nan());
    }

    #[test]
    fn thirty_frames_emit_exactly_one_complete_window_with_its_bounds() {
        let mut t = tracker(30);
        let mut emitted_at = Vec::new();
        for i in 0..30 {
            if !t.push(&measured(i, 1)).is_empty() {
                emitted_at.push(i);
            }
        }
        assert_eq!(emitted_at, [29]);
        let mut t = tracker(30);
        let events = feed(&mut t, (0..30).map(|i| measured(i, 1)));
        assert_eq!(starts(&events), [(1, 0, 1)]);
        let w = windows(&events);
        assert_eq!(w.len(), 1);
        let (window, p) = w[0];
        assert_eq!(window, 1);
        assert_eq!(p.version, PARAMETERS_VERSION);
        assert_eq!((p.session, p.subject, p.source_id), (1, 1, 0));
        assert_eq!((p.first_timestamp_us, p.last_timestamp_us), (0, 966_666));
        assert_eq!(p.last_capture_monotonic_ns, 1_000_000_029);
        assert_eq!(p.emitted_monotonic_ns, 0);
        assert_eq!((p.frames_used, p.frames_rejected), (30, 0));
        // Ten frames each of 1755, 1756, 1757.
        assert_eq!(p.body(Measure::Height), Some(1756.0));
        let stddev = p.body_stddev_mm[Measure::Height.index()];
        assert!((stddev - (2.0_f32 / 3.0).sqrt()).abs() < 1e-5, "{stddev}");
        assert_eq!(p.body(Measure::ShoulderWidth), Some(415.0));
        assert_eq!(p.body_stddev_mm[Measure::ShoulderWidth.index()], 0.0);
        assert_eq!(p.body(Measure::HipWidth), None);
        assert!(p.body_stddev_mm[Measure::HipWidth.index()].is_nan());
        let head = p.spheres[Joint::Head.index()];
        assert_eq!(head.center_mm, [10.0, 700.0, 3000.0]);
        assert_eq!(
            (head.radius_mm, head.radius_stddev_mm, head.frames_used),
            (90.0, 0.0, 30)
        );
        let neck = p.spheres[Joint::Neck.index()];
        assert!(neck.radius_mm.is_nan() && neck.frames_used == 0);
        // The capsules come from the averaged spheres: the neck has none, so neither the
        // neck's nor the spine's capsule is there.
        assert_eq!(
            bytemuck::bytes_of(&p.capsules),
            bytemuck::bytes_of(&CapsuleParameters::of_spheres(&p.spheres))
        );
        assert!(!p.capsules[fitroom_shared_types::Bone::Neck.index()].is_present());
        assert!(!p.capsules[fitroom_shared_types::Bone::Spine.index()].is_present());
        // A 415 / 1756 mm body: the t-shirt's men's M (fit body 415 / 1755 mm, like the
        // default avatar) is recommended and scaled against.
        let expected_scale = [1.0, 1756.0 / 1755.0, 1.0];
        assert_eq!(p.garment_scale, expected_scale);
        assert_eq!(p.avatar_scale, expected_scale);
        assert_eq!(p.garment_id(), "tshirt");
        assert_eq!(p.garment_size(), "M");
        assert_eq!(
            p.garment_cut,
            fitroom_shared_types::parameters::GARMENT_CUT_MEN
        );
        // The next nearest size is women's L (389 / 1713 mm), about 0.071 further in scale.
        let margin = p.garment_size_margin;
        assert!((0.05..0.1).contains(&margin), "{margin}");
        let json = p.to_json();
        assert_eq!(json.body.get(Measure::HipWidth), None);
        assert_eq!(json.spheres[Joint::Neck.index()].radius_mm, None);
        assert_eq!(t.stats().windows_emitted, 1);
        assert_accounted(&t);
    }

    #[test]
    fn a_partial_window_is_never_emitted() {
        let mut t = tracker(30);
        let mut events = feed(&mut t, (0..29).map(|i| measured(i, 1)));
        assert!(windows(&events).is_empty());
        assert_eq!(t.frames_pending(), 29);
        events = feed(&mut t, [end_of_stream(29)]);
        assert!(windows(&events).is_empty());
        assert_eq!(ends(&events), [(1, EndReason::EndOfStream, 29)]);
        let s = t.stats();
        assert_eq!((s.windows_discarded, s.frames_discarded), (1, 29));
        assert_eq!(s.end_of_stream, 1);
        assert_eq!(t.open_sessions(), 0);
        assert_accounted(&t);
    }

    #[test]
    fn a_staying_shopper_gets_a_window_per_second_in_one_session() {
        let mut t = tracker(30);
        let events = feed(&mut t, (0..75).map(|i| measured(i, 1)));
        let w = windows(&events);
        assert_eq!(w.len(), 2);
        assert_eq!((w[0].0, w[1].0), (1, 2));
        assert!(w.iter().all(|(_, p)| p.session == 1 && p.frames_used == 30));
        assert_eq!(w[1].1.first_timestamp_us, ts(30));
        assert_eq!(w[1].1.last_timestamp_us, ts(59));
        assert_eq!(t.frames_pending(), 15);
        assert_accounted(&t);
    }

    #[test]
    fn leaving_and_rejoining_starts_a_new_session() {
        let mut t = tracker(30);
        let mut frames: Vec<FrameMeasurement> = (0..30).map(|i| measured(i, 1)).collect();
        // Nine absent frames are a flicker, not a departure ...
        frames.extend((30..39).map(|i| rejected(i, 0, RejectReason::NoTrackedSubject)));
        frames.extend((39..44).map(|i| measured(i, 1)));
        // ... ten are.
        frames.extend((44..54).map(|i| rejected(i, 1, RejectReason::NoSubjectPixels)));
        frames.extend((54..84).map(|i| measured(i, 1)));
        let events = feed(&mut t, frames);
        assert_eq!(starts(&events), [(1, 0, 1), (2, 0, 1)]);
        assert_eq!(ends(&events), [(1, EndReason::Left, 5)]);
        let w = windows(&events);
        assert_eq!(w.len(), 2);
        assert_eq!((w[0].1.session, w[1].1.session), (1, 2));
        assert_eq!(w[1].1.first_timestamp_us, ts(54));
        assert_eq!(w[1].0, 1);
        assert_eq!(w[1].1.frames_rejected, 0);
        assert_accounted(&t);
    }

    #[test]
    fn rejected_frames_are_counted_by_reason_and_per_window() {
        let mut t = tracker(30);
        let mut frames = Vec::new();
        let mut i = 0;
        for k in 0..30 {
            frames.push(measured(i, 1));
            i += 1;
            if k % 10 == 3 {
                frames.push(rejected(i, 1, RejectReason::NonFiniteJoint));
                i += 1;
            }
            if k == 20 {
                frames.push(rejected(i, 0, RejectReason::NoTrackedSubject));
                frames.push(rejected(i + 1, 1, RejectReason::InvalidDepthUnit));
                i += 2;
            }
        }
        // Another subject's rejected frame does not count in subject 1's window.
        frames.insert(5, rejected(1000, 2, RejectReason::FrameTooLarge));
        frames[5].timestamp_us = frames[4].timestamp_us + 1;
        let events = feed(&mut t, frames);
        let w = windows(&events);
        assert_eq!(w.len(), 1);
        assert_eq!((w[0].1.frames_used, w[0].1.frames_rejected), (30, 5));
        let s = t.stats();
        let by = |r| s.rejected(Rejection::Processor(r));
        assert_eq!(by(RejectReason::NonFiniteJoint), 3);
        assert_eq!(by(RejectReason::NoTrackedSubject), 1);
        assert_eq!(by(RejectReason::InvalidDepthUnit), 1);
        assert_eq!(by(RejectReason::FrameTooLarge), 1);
        assert_eq!(s.frames_rejected, 6);
        assert_eq!(s.frames_used, 30);
        let listed: u64 = s.rejections().map(|(_, n)| n).sum();
        assert_eq!(listed, 6);
        assert_accounted(&t);
    }

    #[test]
    fn a_new_subject_label_starts_a_session_and_the_old_one_leaves() {
        let mut t = tracker(30);
        let frames = (0..15)
            .map(|i| measured(i, 1))
            .chain((15..50).map(|i| measured(i, 2)));
        let events = feed(&mut t, frames);
        assert_eq!(starts(&events), [(1, 0, 1), (2, 0, 2)]);
        assert_eq!(ends(&events), [(1, EndReason::Left, 15)]);
        let w = windows(&events);
        assert_eq!(w.len(), 1);
        assert_eq!((w[0].1.session, w[0].1.subject), (2, 2));
        assert_accounted(&t);
    }

    #[test]
    fn sessions_are_per_source_and_end_of_stream_ends_only_its_source() {
        let mut t = tracker(30);
        let mut frames = Vec::new();
        for i in 0..40 {
            for source_id in [0, 1] {
                let mut m = measured(i, 1);
                m.source_id = source_id;
                frames.push(m);
            }
        }
        let mut events = feed(&mut t, frames);
        assert_eq!(starts(&events), [(1, 0, 1), (2, 1, 1)]);
        let w = windows(&events);
        assert_eq!(w.len(), 2);
        assert_eq!((w[0].1.source_id, w[1].1.source_id), (0, 1));
        let mut eos = end_of_stream(40);
        eos.source_id = 1;
        events = feed(&mut t, [eos]);
        assert_eq!(ends(&events), [(2, EndReason::EndOfStream, 10)]);
        assert_eq!(t.open_sessions(), 1);
        // The replay starts again from timestamp 0: a new session, number 3.
        let mut again = measured(0, 1);
        again.source_id = 1;
        events = feed(&mut t, [again]);
        assert_eq!(starts(&events), [(3, 1, 1)]);
        assert_accounted(&t);
    }

    #[test]
    fn a_timestamp_gap_ends_the_session_and_a_step_back_is_out_of_order() {
        let mut t = tracker(30);
        let mut events = feed(&mut t, (0..10).map(|i| measured(i, 1)));
        // A repeated and an earlier timestamp, within the gap: rejected.
        events.extend(feed(&mut t, [measured(9, 1), measured(5, 1)]));
        assert_eq!(t.stats().rejected(Rejection::OutOfOrder), 2);
        assert!(ends(&events).is_empty());
        // 2 s later: the stream was interrupted.
        events.extend(feed(&mut t, [measured(70, 1)]));
        assert_eq!(ends(&events), [(1, EndReason::TimestampGap, 10)]);
        assert_eq!(starts(&events), [(1, 0, 1), (2, 0, 1)]);
        // A jump far backwards (a restarted sensor) is a new stream too.
        events = feed(&mut t, [measured(0, 1)]);
        assert_eq!(ends(&events), [(2, EndReason::TimestampGap, 1)]);
        assert_eq!(starts(&events), [(3, 0, 1)]);
        assert_accounted(&t);
    }

    #[test]
    fn unknown_codes_and_empty_frames_are_rejected_with_their_own_reason() {
        let mut t = tracker(30);
        let mut unknown = measured(0, 1);
        unknown.rejected = 200;
        let mut huge = measured(1, 1);
        huge.rejected = 70_000;
        let no_subject = measured(2, 0);
        let mut garbage = FrameMeasurement::empty(3, ts(3), 1);
        garbage.measures_mm = [f32::NAN; fitroom_shared_types::MEASURE_COUNT];
        garbage.not_measured = [0; fitroom_shared_types::MEASURE_COUNT];
        garbage.spheres[0].no_sphere = 0;
        garbage.spheres[0].radius_mm = -1.0;
        let events = feed(&mut t, [unknown, huge, no_subject, garbage]);
        assert!(starts(&events).is_empty());
        let s = t.stats();
        assert_eq!(s.rejected(Rejection::UnknownCode), 2);
        assert_eq!(s.rejected(Rejection::NoSubject), 1);
        assert_eq!(s.rejected(Rejection::NothingMeasured), 1);
        assert_eq!(
            s.values_ignored,
            fitroom_shared_types::MEASURE_COUNT as u64 + 1
        );
        assert_accounted(&t);
    }

    #[test]
    fn too_many_sessions_evict_the_one_seen_least_recently() {
        let mut config = ConsumerConfig::default();
        config.session.max_open_sessions = 2;
        config.session.leave_after_frames = 100;
        let mut t = SessionTracker::new(config).unwrap();
        let events = feed(
            &mut t,
            [
                measured(0, 1),
                measured(1, 2),
                measured(2, 1),
                measured(3, 3),
            ],
        );
        assert_eq!(starts(&events), [(1, 0, 1), (2, 0, 2), (3, 0, 3)]);
        assert_eq!(ends(&events), [(2, EndReason::Evicted, 1)]);
        assert_eq!(t.open_sessions(), 2);
        assert_accounted(&t);
    }

    #[test]
    fn a_window_outgrowing_its_maximum_span_is_dropped_not_emitted() {
        let mut config = ConsumerConfig::default();
        config.window.frames = 5;
        config.window.max_span_ms = 200;
        config.session.leave_after_frames = 100;
        let mut t = SessionTracker::new(config).unwrap();
        // Subject seen every third frame: 5 frames span 400 ms > 200 ms.
        let frames = (0..30).map(|i| {
            if i % 3 == 0 {
                measured(i, 1)
            } else {
                rejected(i, 1, RejectReason::NonFiniteJoint)
            }
        });
        let events = feed(&mut t, frames);
        assert!(windows(&events).is_empty());
        assert!(t.stats().windows_discarded > 0);
        assert_accounted(&t);
    }

    #[test]
    fn end_all_drops_partial_windows() {
        let mut t = tracker(30);
        let mut events = feed(&mut t, (0..12).map(|i| measured(i, 1)));
        t.end_all(&mut events);
        assert_eq!(ends(&events), [(1, EndReason::Shutdown, 12)]);
        assert_eq!(t.stats().ended(EndReason::Shutdown), 1);
        assert_accounted(&t);
    }

    #[test]
    fn rejection_indices_are_dense_and_round_trip() {
        for i in 0..Rejection::COUNT {
            let r = Rejection::from_index(i).unwrap();
            assert_eq!(r.index(), i);
            assert!(!r.label().is_empty());
        }
        assert_eq!(Rejection::from_index(Rejection::COUNT), None);
    }

    #[test]
    fn an_invalid_config_is_refused() {
        let config = ConsumerConfig {
            garment: "kilt".to_owned(),
            ..ConsumerConfig::default()
        };
        let e = SessionTracker::new(config).unwrap_err();
        assert!(e.to_string().contains("garment"));
    }

    #[test]
    fn a_restarted_tracker_numbers_its_sessions_after_the_last_one() {
        let mut tracker = SessionTracker::new(ConsumerConfig::default()).unwrap();
        tracker.continue_after_session(41);
        assert_eq!(tracker.next_session, 42);
        // Never backwards.
        tracker.continue_after_session(3);
        assert_eq!(tracker.next_session, 42);
    }
}
