//! One subject through every selected condition: the synthetic sensor renders the
//! person (`fitroom_world::synthetic`), the processing library measures each frame
//! (`FrameProcessor`, Alg. 1–3), the consumer library averages the first complete window
//! (`SessionTracker`, Alg. 4 and the scale of Alg. 3), and every quantity of that window
//! is set beside its truth.
//!
//! Conditions sharing a sensor setting share its frames; those also sharing a processor
//! setting share its per-frame measurements (see [`crate::conditions`]). Sensor settings
//! that differ only in what a frame's header carries — the reported floor, exact joints
//! ([`SensorSetting::image_setting`]) — share one render too: each gets the rendered
//! frame with its own header, the same frame its own sensor would have produced.

use bytemuck::Zeroable;
use fitroom_consumer::{ConsumerConfig, SessionTracker, WindowConfig};
use fitroom_processor::{FrameProcessor, ProportionTable};
use fitroom_shared_types::{
    FRAME_FLAG_FLOOR, FloorPlane, FrameHeader, FrameMeasurement, FrameView, JOINT_COUNT, Joint,
    JointSample, SimulationParametersV2,
};
use fitroom_world::geometry::Vec3;
use fitroom_world::synthetic::SyntheticSensor;

use crate::conditions::{Condition, ConsumerSetting, ProcessorSetting, SensorSetting};
use crate::quantities::{Quantity, References};
use crate::subjects::{SubjectRef, subject_seed};
use fitroom_producer::truth::Truth;

/// A frame budget: a window that has not completed after this many frames per used
/// frame (rejected frames do not count toward a window) gets no estimate.
pub const FRAME_BUDGET_FACTOR: u32 = 3;

/// The experiment could not run a subject.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error("subject {subject}, condition `{condition}`: synthetic sensor: {cause}")]
    Sensor {
        subject: SubjectRef,
        condition: &'static str,
        cause: fitroom_world::synthetic::SyntheticError,
    },
    #[error("subject {subject}, condition `{condition}`, frame {frame}: {cause}")]
    Render {
        subject: SubjectRef,
        condition: &'static str,
        frame: u64,
        cause: fitroom_producer::source::SourceError,
    },
    #[error("condition `{condition}`: processor config: {cause}")]
    Processor {
        condition: &'static str,
        cause: fitroom_processor::ConfigError,
    },
    #[error("condition `{condition}`: consumer config: {cause}")]
    Consumer {
        condition: &'static str,
        cause: fitroom_consumer::ConfigError,
    },
}

/// One subject × condition × quantity.
#[derive(Clone, Debug, PartialEq)]
pub struct Record {
    pub subject: SubjectRef,
    /// The ANSUR II `subjectid`.
    pub subject_id: u32,
    /// Index into the run's condition list.
    pub condition: usize,
    pub quantity: Quantity,
    pub estimate: Option<f64>,
    pub truth: Option<f64>,
    /// Frames the window averaged (0 when no window completed).
    pub frames_used: u32,
    /// Frames the processor rejected before the window completed.
    pub frames_rejected: u32,
    /// Frames rendered for this condition's sensor setting.
    pub frames_rendered: u64,
}

impl Record {
    /// estimate − truth, when both exist.
    #[must_use]
    pub fn error(&self) -> Option<f64> {
        Some(self.estimate? - self.truth?)
    }
}

/// The consumer configuration of a condition.
#[must_use]
pub fn consumer_config(setting: &ConsumerSetting) -> ConsumerConfig {
    ConsumerConfig {
        window: WindowConfig {
            frames: setting.frames,
            max_span_ms: 0,
        },
        averaging: setting.averaging.averaging(),
        z_scale: setting.z_rule,
        ..ConsumerConfig::default()
    }
}

/// The reference bodies the default consumer scales against.
pub fn references() -> Result<References, RunError> {
    let config = ConsumerConfig::default();
    let garment = config
        .garments
        .get(&config.garment)
        .cloned()
        .ok_or_else(|| RunError::Consumer {
            condition: "baseline",
            cause: fitroom_consumer::ConfigError::Invalid {
                key: "garment".to_owned(),
                problem: format!("\"{}\" is not in the catalogue", config.garment),
            },
        })?;
    Ok(References {
        avatar: config.avatar.reference(),
        garment,
    })
}

/// The conditions of one sensor setting, fed the frames of its image setting.
struct Variant {
    setting: SensorSetting,
    processors: Vec<FrameProcessor>,
    tables: Vec<ProportionTable>,
    lanes: Vec<Lane>,
    /// Frames this variant's lanes were fed.
    rendered: u64,
}

struct Lane {
    condition: usize,
    processor: usize,
    tracker: SessionTracker,
    window: Option<SimulationParametersV2>,
    /// The frame whose measurement completed the window.
    window_frame: u64,
    frames: u32,
}

/// Runs `subject` through `conditions` (all of them, in groups of shared settings) and
/// returns one record per condition and quantity, in condition order.
pub fn run_subject(
    subject: SubjectRef,
    conditions: &[Condition],
    experiment_seed: u64,
    references: &References,
) -> Result<Vec<Record>, RunError> {
    let seed = subject_seed(experiment_seed, subject);
    let mut records: Vec<Option<Vec<Record>>> = vec![None; conditions.len()];
    // One render per image: settings that differ only in what the header carries (the
    // reported floor, exact joints) share their frames, each variant getting its header.
    let mut images: Vec<SensorSetting> = Vec::new();
    for c in conditions {
        let image = c.sensor.image_setting();
        if !images.contains(&image) {
            images.push(image);
        }
    }
    for image_setting in images {
        let mut variants: Vec<SensorSetting> = Vec::new();
        for c in conditions {
            if c.sensor.image_setting() == image_setting && !variants.contains(&c.sensor) {
                variants.push(c.sensor);
            }
        }
        let first = conditions
            .iter()
            .find(|c| c.sensor.image_setting() == image_setting)
            .map_or("baseline", |c| c.name);
        let mut sensor =
            SyntheticSensor::new(image_setting.sensor_config(subject.sex, subject.row, seed))
                .map_err(|source| RunError::Sensor {
                    subject,
                    condition: first,
                    cause: source,
                })?;
        let Some(truth) = sensor.truth().copied() else {
            continue;
        };
        let subject_id = sensor.truths().first().map_or(0, |(_, s, _)| s.subject_id);
        let mut groups = variants
            .into_iter()
            .map(|variant| variant_lanes(conditions, variant))
            .collect::<Result<Vec<_>, _>>()?;
        feed_frames(&mut sensor, &mut groups, image_setting, subject, first)?;
        window_records(
            &sensor,
            &groups,
            (subject, subject_id),
            &truth,
            references,
            &mut records,
        );
    }
    Ok(records.into_iter().flatten().flatten().collect())
}

/// The processors (one per processor setting) and lanes (one per condition) of the
/// conditions whose sensor setting is `variant`.
fn variant_lanes(conditions: &[Condition], variant: SensorSetting) -> Result<Variant, RunError> {
    let group: Vec<usize> = (0..conditions.len())
        .filter(|&i| conditions[i].sensor == variant)
        .collect();
    let mut processor_settings: Vec<ProcessorSetting> = Vec::new();
    for &i in &group {
        if !processor_settings.contains(&conditions[i].processor) {
            processor_settings.push(conditions[i].processor);
        }
    }
    let mut processors = Vec::with_capacity(processor_settings.len());
    let mut tables: Vec<ProportionTable> = Vec::with_capacity(processor_settings.len());
    for p in &processor_settings {
        let condition = conditions[group[0]].name;
        let processor =
            FrameProcessor::new(p.processor_config()).map_err(|source| RunError::Processor {
                condition,
                cause: source,
            })?;
        tables.push(processor.proportions().clone());
        processors.push(processor);
    }
    let mut lanes = Vec::with_capacity(group.len());
    for &i in &group {
        let c = &conditions[i];
        let tracker = SessionTracker::new(consumer_config(&c.consumer)).map_err(|source| {
            RunError::Consumer {
                condition: c.name,
                cause: source,
            }
        })?;
        lanes.push(Lane {
            condition: i,
            processor: processor_settings
                .iter()
                .position(|p| *p == c.processor)
                .unwrap_or(0),
            tracker,
            window: None,
            window_frame: 0,
            frames: c.consumer.frames,
        });
    }
    Ok(Variant {
        setting: variant,
        processors,
        tables,
        lanes,
        rendered: 0,
    })
}

/// Renders the frames of `image_setting` and feeds each variant its own header of them
/// until every lane's window completed, the sensor ran out of frames or the frame budget
/// is spent; `subject` and `first` (the image setting's first condition) name errors.
fn feed_frames(
    sensor: &mut SyntheticSensor,
    groups: &mut [Variant],
    image_setting: SensorSetting,
    subject: SubjectRef,
    first: &'static str,
) -> Result<(), RunError> {
    let (floor_point_mm, floor_normal) = sensor.floor_in_camera();
    let budget = u64::from(
        groups
            .iter()
            .flat_map(|g| &g.lanes)
            .map(|l| l.frames)
            .max()
            .unwrap_or(1)
            .saturating_mul(FRAME_BUDGET_FACTOR)
            // A turning shopper's frames turned away are rejected; the window follows.
            .saturating_add(sensor.config().turn.frames),
    );
    let k = sensor.config().preset.intrinsics();
    let mut rendered_header = FrameHeader::zeroed();
    let mut depth = vec![0u16; k.pixel_count()];
    let mut labels = vec![0u8; k.pixel_count()];
    let mut measurement = FrameMeasurement::zeroed();
    for frame in 0..budget {
        if groups
            .iter()
            .all(|g| g.lanes.iter().all(|l| l.window.is_some()))
        {
            break;
        }
        let produced = sensor
            .render_frame(frame, &mut rendered_header, &mut depth, &mut labels)
            .map_err(|source| RunError::Render {
                subject,
                condition: first,
                frame,
                cause: source,
            })?;
        if !produced {
            break;
        }
        rendered_header.frame_id = frame;
        let true_joints_mm = sensor.last_true_joints_mm();
        for g in groups.iter_mut() {
            if g.lanes.iter().all(|l| l.window.is_some()) {
                continue;
            }
            g.rendered += 1;
            let mut header = rendered_header;
            if g.setting.floor_reported {
                header.floor = FloorPlane {
                    point_mm: floor_point_mm,
                    normal: floor_normal,
                };
                header.flags |= FRAME_FLAG_FLOOR;
            }
            if g.setting.faults != image_setting.faults
                && let Some(joints_mm) = true_joints_mm
            {
                // The tracker without its faults reports the true joints.
                header.joints = joints_mm.map(|position_mm| JointSample {
                    position_mm,
                    confidence: 1.0,
                });
            }
            // The shoulder joints moved out (in), as the variant's own sensor would
            // report them: the same shift on top of the image setting's joints.
            let shift = (g.setting.shoulders_out_mm - image_setting.shoulders_out_mm) as f32;
            header.joints[Joint::LeftShoulder.index()].position_mm[0] += shift;
            header.joints[Joint::RightShoulder.index()].position_mm[0] -= shift;
            let view = FrameView {
                header: &header,
                depth: &depth,
                labels: &labels,
            };
            for (p, processor) in g.processors.iter_mut().enumerate() {
                if g.lanes
                    .iter()
                    .all(|l| l.processor != p || l.window.is_some())
                {
                    continue;
                }
                processor.process(view, &mut measurement);
                for lane in g
                    .lanes
                    .iter_mut()
                    .filter(|l| l.processor == p && l.window.is_none())
                {
                    lane.window = lane.tracker.push(&measurement).into_iter().next();
                    lane.window_frame = frame;
                }
            }
        }
    }
    Ok(())
}

/// Each lane's records, every quantity of its window beside its truth, into
/// `records[condition]`.
fn window_records(
    sensor: &SyntheticSensor,
    groups: &[Variant],
    (subject, subject_id): (SubjectRef, u32),
    truth: &Truth,
    references: &References,
    records: &mut [Option<Vec<Record>>],
) {
    // A garment's size only for the people its cut is made for.
    let quantities = Quantity::all_for(subject.sex);
    // Conditions that differ only in the estimator often publish the same spheres in
    // the same frames: their clearances are computed once.
    let mut clearances = ClearanceCache::default();
    for g in groups {
        for lane in &g.lanes {
            let table = &g.tables[lane.processor];
            let (frames_used, frames_rejected) = lane
                .window
                .map_or((0, lane.tracker.stats().frames_rejected as u32), |w| {
                    (w.frames_used, w.frames_rejected)
                });
            let clearances = lane
                .window
                .as_ref()
                .map(|w| clearances.get(sensor, w, lane.window_frame));
            records[lane.condition] = Some(
                quantities
                    .iter()
                    .map(|&quantity| Record {
                        subject,
                        subject_id,
                        condition: lane.condition,
                        quantity,
                        estimate: lane
                            .window
                            .as_ref()
                            .and_then(|w| quantity.estimate(w, table, references)),
                        truth: match quantity {
                            Quantity::SphereClearance(j) => clearances.and_then(|c| c[j.index()]),
                            _ => quantity.truth(truth, references),
                        },
                        frames_used,
                        frames_rejected,
                        frames_rendered: g.rendered,
                    })
                    .collect(),
            );
        }
    }
}

/// The clearance (signed distance to the true bare body's surface, mm; negative outside)
/// of each sphere's published centre, in the body as it stood in the window's middle
/// frame; `None` for a joint without a sphere. Remembers what it computed for one
/// sensor: windows with the same middle frame and the same spheres' centres get the
/// same clearances.
#[derive(Default)]
struct ClearanceCache {
    seen: Vec<(ClearanceKey, [Option<f64>; JOINT_COUNT])>,
}

/// The window's middle frame and, per joint, its sphere's centre (bits) when it has one.
type ClearanceKey = (u64, [Option<[u32; 3]>; JOINT_COUNT]);

impl ClearanceCache {
    /// The clearances of `window`'s spheres; `last_frame` completed the window.
    fn get(
        &mut self,
        sensor: &SyntheticSensor,
        window: &SimulationParametersV2,
        last_frame: u64,
    ) -> [Option<f64>; JOINT_COUNT] {
        let span = u64::from(window.frames_used + window.frames_rejected);
        let middle = last_frame.saturating_sub(span / 2);
        let centres = window.spheres.map(|sphere| {
            let c = sphere.center_mm;
            (sphere.radius_mm.is_finite() && c.iter().all(|v| v.is_finite()))
                .then(|| c.map(f32::to_bits))
        });
        let key = (middle, centres);
        if let Some((_, known)) = self.seen.iter().find(|(k, _)| *k == key) {
            return *known;
        }
        let clearances = match sensor.body_in_camera(0, middle) {
            Some(body) => centres.map(|centre| {
                centre.map(|[x, y, z]| {
                    let point = Vec3::new(f32::from_bits(x), f32::from_bits(y), f32::from_bits(z));
                    f64::from(body.clearance_mm(&point))
                })
            }),
            None => [None; JOINT_COUNT],
        };
        self.seen.push((key, clearances));
        clearances
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::conditions::{all_conditions, baseline};
    use fitroom_shared_types::Measure;
    use fitroom_world::anthropometry::Sex;

    #[test]
    fn exact_sensor_measures_height_within_a_few_centimetres() {
        let mut c = all_conditions()
            .into_iter()
            .find(|c| c.name == "noise-off")
            .unwrap();
        c.consumer.frames = 2;
        let subject = SubjectRef {
            sex: Sex::Male,
            row: 1,
        };
        let records = run_subject(subject, &[c], 1, &references().unwrap()).unwrap();
        assert_eq!(records.len(), Quantity::all_for(Sex::Male).len());
        // A women's garment is not asked of a man; a men's and a both-cut one are.
        let asked = |id: &str| {
            records
                .iter()
                .any(|r| r.quantity.name() == format!("size_{id}"))
        };
        assert!(asked("tshirt-men") && asked("tshirt-men-women") && !asked("tshirt-women"));
        let height = records
            .iter()
            .find(|r| r.quantity == Quantity::Body(Measure::Height))
            .unwrap();
        assert_eq!(height.frames_used, 2);
        let err = height.error().unwrap();
        assert!(err.abs() < 60.0, "{err}");
        let torso = records
            .iter()
            .find(|r| r.quantity == Quantity::Body(Measure::TorsoHeight))
            .unwrap();
        assert!(torso.truth.is_none() && torso.error().is_none());
    }

    #[test]
    fn settings_sharing_an_image_render_exactly_what_their_own_sensor_would() {
        let all = all_conditions();
        let subject = SubjectRef {
            sex: Sex::Male,
            row: 7,
        };
        for name in ["joints-exact", "floor-reported"] {
            let setting = all.iter().find(|c| c.name == name).unwrap().sensor;
            let image = setting.image_setting();
            assert_eq!(image, baseline().sensor, "{name}");
            let open = |s: SensorSetting| {
                SyntheticSensor::new(s.sensor_config(subject.sex, subject.row, 11)).unwrap()
            };
            let (mut own, mut shared) = (open(setting), open(image));
            let n = own.config().preset.intrinsics().pixel_count();
            for frame in [0, 1, 29] {
                let mut frames = [
                    (FrameHeader::zeroed(), vec![0u16; n], vec![0u8; n]),
                    (FrameHeader::zeroed(), vec![0u16; n], vec![0u8; n]),
                ];
                let [(h0, d0, l0), (h1, d1, l1)] = &mut frames;
                assert!(own.render_frame(frame, h0, d0, l0).unwrap());
                assert!(shared.render_frame(frame, h1, d1, l1).unwrap());
                assert!(d0 == d1 && l0 == l1, "{name} frame {frame}: images differ");
                if setting.floor_reported {
                    assert_ne!(h0.flags & FRAME_FLAG_FLOOR, 0);
                    assert_eq!(h0.floor.point_mm, shared.floor_in_camera().0);
                    assert_eq!(h0.floor.normal, shared.floor_in_camera().1);
                    assert_eq!(h0.joints, h1.joints);
                } else {
                    let exact = shared.last_true_joints_mm().unwrap();
                    for (j, sample) in h0.joints.iter().enumerate() {
                        assert_eq!(sample.position_mm, exact[j], "{name} joint {j}");
                        assert_eq!(sample.confidence, 1.0);
                    }
                }
            }
        }
    }

    #[test]
    fn conditions_sharing_frames_see_the_same_frames() {
        // The 1-frame window is the first frame of the 30-frame window's stream: with
        // one frame, mean and trimmed mean agree.
        let mut one = baseline();
        one.consumer.frames = 1;
        let mut mean = one.clone();
        mean.name = "mean-1";
        mean.consumer.averaging = crate::conditions::AveragingSetting::Mean;
        let subject = SubjectRef {
            sex: Sex::Female,
            row: 3,
        };
        let r = run_subject(subject, &[one, mean], 5, &references().unwrap()).unwrap();
        let n = Quantity::all_for(Sex::Female).len();
        assert_eq!(r.len(), 2 * n);
        for (a, b) in r[..n].iter().zip(&r[n..]) {
            assert_eq!(a.estimate, b.estimate, "{}", a.quantity.name());
            assert_eq!(a.frames_rendered, 1);
        }
    }
}
