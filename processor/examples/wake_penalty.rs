//! What a processor that sleeps between frames pays on waking, with no IPC at all: the
//! frames `fitroom loadtest` sends (the synthetic sensor in `cycle` mode with its
//! defaults, as `stages/frame-sensor` in the `frame` benchmark) processed one at a time,
//! interleaved in one run:
//!
//! - `sleep`: after a 32 ms sleep, as the pipeline's processor does between frames at
//!   30 fps (without its poll before the frame);
//! - `sleep, spin S`: after the sleep, S µs of busy-waiting first (what
//!   `spin-before-frame-us` does before a frame is due);
//! - `sleep, busy B`: after the sleep, B ms of processing other frames first;
//! - `busy`: back to back, never sleeping (what the benchmark measures).
//!
//! Each case's frame is one no case touched for 89 calls (read from memory). Prints the
//! median and the 10th percentile per case, in µs:
//!
//! ```sh
//! cargo run --release -p fitroom-processor --example wake_penalty -- [rounds]
//! ```

use std::time::{Duration, Instant};

use anyhow::Context;
use bytemuck::Zeroable;
use fitroom_processor::{FrameProcessor, ProcessorConfig};
use fitroom_shared_types::{FrameHeader, FrameMeasurement, frame_payload_len, split_frame_mut};
use fitroom_world::synthetic::{RenderMode, SyntheticConfig, SyntheticSensor};

/// The frame period of a 30 fps sensor less the processing, slept between frames.
const SLEEP: Duration = Duration::from_millis(32);

enum Before {
    Sleep {
        spin: Duration,
        busy: Duration,
    },
    /// After the sleep, this long in `sched_yield` (what the poll before a frame does).
    Yield(Duration),
    /// After the sleep, this long in a chain of integer multiplies.
    Compute(Duration),
    /// After the sleep, the last frame processed again (its result thrown away).
    Rehearse,
    Busy,
}

fn main() -> anyhow::Result<()> {
    let rounds: usize = match std::env::args().nth(1) {
        Some(n) => n.parse().context("rounds: a whole number")?,
        None => 2,
    };
    let config = SyntheticConfig {
        mode: RenderMode::Cycle,
        ..SyntheticConfig::default()
    };
    let k = config.preset.intrinsics();
    let mut sensor = SyntheticSensor::new(config.clone())?;
    let mut frames = Vec::new();
    for f in 0..u64::from(config.cycle_frames) {
        let mut header = FrameHeader::zeroed();
        let mut payload = vec![0u16; frame_payload_len(k.width, k.height)];
        let (depth, labels) = split_frame_mut(&mut payload, k.width, k.height)?;
        sensor.render_frame(f, &mut header, depth, labels)?;
        frames.push((header, payload));
    }
    let ms = Duration::from_millis;
    let us = Duration::from_micros;
    let cases = [
        (
            "sleep",
            Before::Sleep {
                spin: us(0),
                busy: ms(0),
            },
        ),
        (
            "sleep, spin 500 us",
            Before::Sleep {
                spin: us(500),
                busy: ms(0),
            },
        ),
        (
            "sleep, spin 2 ms",
            Before::Sleep {
                spin: ms(2),
                busy: ms(0),
            },
        ),
        ("sleep, yield 500 us", Before::Yield(us(500))),
        ("sleep, yield 2 ms", Before::Yield(ms(2))),
        ("sleep, multiply 500 us", Before::Compute(us(500))),
        ("sleep, multiply 2 ms", Before::Compute(ms(2))),
        ("sleep, the last frame again", Before::Rehearse),
        (
            "sleep, busy 2 ms",
            Before::Sleep {
                spin: us(0),
                busy: ms(2),
            },
        ),
        (
            "sleep, busy 30 ms",
            Before::Sleep {
                spin: us(0),
                busy: ms(30),
            },
        ),
        ("busy", Before::Busy),
    ];
    let mut processor = FrameProcessor::new(ProcessorConfig::default())?;
    let mut out = FrameMeasurement::zeroed();
    let mut samples = vec![Vec::new(); cases.len()];
    // Frames in a stride coprime to the cycle: each is 89 calls from its last use.
    let n = frames.len();
    let mut at = 0usize;
    let next = |at: &mut usize| {
        *at = (*at + 37) % n;
        *at
    };
    println!(
        "{} frames after each case's preparation, {rounds} rounds, interleaved",
        frames.len()
    );
    for _ in 0..rounds {
        for _ in 0..frames.len() {
            for ((_, before), times) in cases.iter().zip(&mut samples) {
                match before {
                    Before::Sleep { spin, busy } => {
                        std::thread::sleep(SLEEP);
                        let start = Instant::now();
                        while start.elapsed() < *spin {
                            std::hint::spin_loop();
                        }
                        let start = Instant::now();
                        while start.elapsed() < *busy {
                            let (h, p) = &frames[next(&mut at)];
                            processor.process_frame(h, p, &mut out);
                        }
                    }
                    Before::Yield(t) => {
                        std::thread::sleep(SLEEP);
                        let start = Instant::now();
                        while start.elapsed() < *t {
                            std::thread::yield_now();
                        }
                    }
                    Before::Compute(t) => {
                        std::thread::sleep(SLEEP);
                        let start = Instant::now();
                        let mut x = 1u64;
                        while start.elapsed() < *t {
                            for i in 0..100 {
                                x = x.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(i);
                            }
                        }
                        std::hint::black_box(x);
                    }
                    Before::Rehearse => {
                        std::thread::sleep(SLEEP);
                        let (h, p) = &frames[at];
                        processor.process_frame(h, p, &mut out);
                    }
                    Before::Busy => {
                        for _ in 0..10 {
                            let (h, p) = &frames[next(&mut at)];
                            processor.process_frame(h, p, &mut out);
                        }
                    }
                }
                let (h, p) = &frames[next(&mut at)];
                let start = Instant::now();
                processor.process_frame(h, p, &mut out);
                times.push(start.elapsed().as_secs_f64() * 1e6);
            }
        }
    }
    println!("| before the frame | median | p10 |");
    println!("|---|---|---|");
    for ((name, _), times) in cases.iter().zip(&mut samples) {
        times.sort_by(f64::total_cmp);
        println!(
            "| {name} | {:.0} µs | {:.0} µs |",
            times[times.len() / 2],
            times[times.len() / 10]
        );
    }
    Ok(())
}
