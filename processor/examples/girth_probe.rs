//! Prints one synthetic person's girth features per level against the true section there
//! (a debugging aid for the girths' back model).
#![allow(clippy::unwrap_used)]
use bytemuck::Zeroable;
use fitroom_processor::config::ProcessorConfig;
use fitroom_processor::frame_processor::FrameProcessor;
use fitroom_shared_types::{
    FrameHeader, FrameMeasurement, FrameView, frame_payload_len, split_frame_mut,
};
use fitroom_world::anthropometry::{Sex, embedded_subject};
use fitroom_world::body::{Body, BodyFamily, Pose};
use fitroom_world::girths::{Slicer, TRUNK_PARTS};
use fitroom_world::synthetic::{SyntheticConfig, SyntheticSensor};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let row: usize = args.get(1).map_or(0, |a| a.parse().unwrap());
    let noise_off = args.get(2).is_some_and(|a| a == "exact");
    let mesh = args.get(3).is_some_and(|a| a == "mesh");
    let mut config = SyntheticConfig {
        body: if mesh {
            BodyFamily::Mesh
        } else {
            BodyFamily::Primitive
        },
        sex: Sex::Male,
        row,
        shoppers: Vec::new(),
        ..SyntheticConfig::default()
    };
    if noise_off {
        config.faults = fitroom_world::faults::SensorFaults::none();
    }
    let mut sensor = SyntheticSensor::new(config.clone()).unwrap();
    let k = config.preset.intrinsics();
    let mut payload = vec![0u16; frame_payload_len(k.width, k.height)];
    let mut header = FrameHeader::zeroed();
    let mut p = FrameProcessor::new(ProcessorConfig::default()).unwrap();
    let mut out = FrameMeasurement::zeroed();
    let subject = embedded_subject(Sex::Male, row).unwrap();
    let slicer = if mesh {
        let model = fitroom_world::mesh_body::BodyModel::embedded().unwrap();
        let shape = model.posed(&model.phenotype_for(&subject));
        Slicer::of_mesh(&shape.mesh, TRUNK_PARTS).unwrap()
    } else {
        Slicer::new(&Body::build(&subject, Pose::APose, 0.0), TRUNK_PARTS).unwrap()
    };
    for frame in 0..3 {
        let (depth, labels) = split_frame_mut(&mut payload, k.width, k.height).unwrap();
        sensor
            .render_frame(frame, &mut header, depth, labels)
            .unwrap();
        p.process(FrameView::new(&header, &payload).unwrap(), &mut out);
        let g = p.last_girths().unwrap();
        for f in g.features.iter().flatten() {
            let Ok(t) = slicer.section(f.height_mm) else {
                continue;
            };
            println!(
                "h {:.0}: width {:.1} (true {:.1})  arc {:.1}  depth {:.1} (true {:.1}..{:.1} of {:.1}) mirror {:.1} true girth {:.1}",
                f.height_mm,
                f.width_mm,
                t.breadth_mm,
                f.arc_mm,
                f.depth_mm,
                t.front_z_mm,
                t.hull.iter().map(|p| p[1]).fold(f32::MIN, f32::max),
                t.depth_mm,
                f.mirror_mm,
                t.girth_mm
            );
        }
    }
}
