//! A shopper who turns (issue 25): the frames turned away from the camera are rejected
//! for every frontal measure but feed the turn, whose girths are the hull's perimeter by
//! Cauchy's formula over the silhouette widths seen on the way (`fitroom_processor::turn`);
//! they are flagged as the turn's, on both body families, and follow the body, not the
//! tracked joints. A shopper standing still never gets a turn's girth.

#![allow(clippy::unwrap_used)]

use bytemuck::Zeroable;
use fitroom_processor::body_dimensions::TurnLevel;
use fitroom_processor::{FrameProcessor, ProcessorConfig};
use fitroom_shared_types::{
    FrameHeader, FrameMeasurement, FrameView, Joint, Measure, RejectReason, frame_payload_len,
    split_frame_mut,
};
use fitroom_world::anthropometry::Sex;
use fitroom_world::body::BodyFamily;
use fitroom_world::faults::SensorFaults;
use fitroom_world::synthetic::{SyntheticConfig, SyntheticSensor, Turn};

/// What a run of frames gave: each frame's measurement, and the truth's waist girth.
struct Run {
    frames: Vec<FrameMeasurement>,
    true_waist_mm: f32,
}

/// `frames` frames of `family`'s `sex`/`row` shopper (exact sensor) turning as `turn`
/// says, each header's torso joints moved `torso_shift_mm` across the image first.
fn run(family: BodyFamily, sex: Sex, row: usize, turn: Turn, torso_shift_mm: f32) -> Run {
    run_with(
        family,
        sex,
        row,
        turn,
        torso_shift_mm,
        ProcessorConfig::default(),
    )
}

fn run_with(
    family: BodyFamily,
    sex: Sex,
    row: usize,
    turn: Turn,
    torso_shift_mm: f32,
    processor_config: ProcessorConfig,
) -> Run {
    let config = SyntheticConfig {
        body: family,
        sex,
        row,
        turn,
        faults: SensorFaults::none(),
        shoppers: Vec::new(),
        ..SyntheticConfig::default()
    };
    let mut sensor = SyntheticSensor::new(config.clone()).unwrap();
    let k = config.preset.intrinsics();
    let mut payload = vec![0u16; frame_payload_len(k.width, k.height)];
    let mut header = FrameHeader::zeroed();
    let mut processor = FrameProcessor::new(processor_config).unwrap();
    let mut frames = Vec::new();
    for frame in 0..u64::from(Turn::QUARTER.frames) + 6 {
        {
            let (depth, labels) = split_frame_mut(&mut payload, k.width, k.height).unwrap();
            assert!(
                sensor
                    .render_frame(frame, &mut header, depth, labels)
                    .unwrap()
            );
        }
        header.frame_id = frame;
        for j in [Joint::Neck, Joint::Torso, Joint::LeftHip, Joint::RightHip] {
            header.joints[j.index()].position_mm[0] += torso_shift_mm;
        }
        let mut out = FrameMeasurement::zeroed();
        processor.process(FrameView::new(&header, &payload).unwrap(), &mut out);
        frames.push(out);
    }
    Run {
        frames,
        true_waist_mm: sensor.truth().unwrap().waist_girth_mm.unwrap(),
    }
}

#[test]
fn a_turning_shopper_is_rejected_while_turned_away_and_then_has_the_turn_s_waist() {
    for family in BodyFamily::ALL {
        let r = run(family, Sex::Male, 4, Turn::QUARTER, 0.0);
        let turned_away = r
            .frames
            .iter()
            .filter(|m| m.status() == Err(RejectReason::TurnedAway))
            .count();
        // The yaw passes 20° at 7 of the turn's 90 frames in, and again 7 before its end.
        assert!(
            (70..=80).contains(&turned_away),
            "{family:?}: {turned_away} turned away"
        );
        assert!(r.frames[0].status().is_ok() && !r.frames[0].from_turn(Measure::WaistGirth));
        let last = r.frames.last().unwrap();
        assert!(last.status().is_ok(), "{family:?}: {:?}", last.status());
        assert!(
            last.from_turn(Measure::WaistGirth),
            "{family:?}: waist not fused"
        );
        let waist = last.measure(Measure::WaistGirth).unwrap();
        assert!(
            (waist - r.true_waist_mm).abs() < 15.0,
            "{family:?}: turn's waist {waist} against {}",
            r.true_waist_mm
        );
        // Every other frontal measure of a frame facing the camera is measured.
        assert!(last.measure(Measure::Height).is_ok());
        // The hips are not fused by default (`turn-fuses`): they keep the front's.
        assert!(!last.from_turn(Measure::HipGirth), "{family:?}");
        assert!(last.measure(Measure::HipGirth).is_ok(), "{family:?}");
    }
}

#[test]
fn the_levels_a_turn_fuses_are_a_setting() {
    let mut config = ProcessorConfig::default();
    config.body.turn_fuses = vec![TurnLevel::Hip];
    let r = run_with(
        BodyFamily::Primitive,
        Sex::Male,
        4,
        Turn::QUARTER,
        0.0,
        config,
    );
    let last = r.frames.last().unwrap();
    assert!(last.from_turn(Measure::HipGirth));
    assert!(!last.from_turn(Measure::WaistGirth));
}

#[test]
fn a_shopper_standing_still_never_gets_a_turn_s_girth() {
    let r = run(BodyFamily::Primitive, Sex::Female, 2, Turn::NONE, 0.0);
    assert!(r.frames.iter().all(|m| m.status().is_ok()));
    for m in [
        Measure::ChestGirth,
        Measure::WaistGirth,
        Measure::HipGirth,
        Measure::ChestDepth,
    ] {
        assert!(r.frames.iter().all(|f| !f.from_turn(m)), "{m:?}");
    }
}

#[test]
fn the_turn_s_girths_follow_the_body_not_the_tracked_torso() {
    let still = run(BodyFamily::Mesh, Sex::Male, 4, Turn::QUARTER, 0.0);
    let moved = run(BodyFamily::Mesh, Sex::Male, 4, Turn::QUARTER, 15.0);
    let (a, b) = (still.frames.last().unwrap(), moved.frames.last().unwrap());
    assert!(a.from_turn(Measure::WaistGirth), "the waist is fused");
    for m in [Measure::WaistGirth, Measure::HipGirth] {
        assert_eq!(a.from_turn(m), b.from_turn(m), "{m:?}");
        if a.from_turn(m) {
            let (x, y) = (a.measure(m).unwrap(), b.measure(m).unwrap());
            assert!(
                (x - y).abs() < 3.0,
                "{m:?}: {x} → {y} with the torso joints 15 mm over"
            );
        }
    }
}
