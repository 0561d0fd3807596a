//! What a processor that sleeps between frames pays on waking, with no IPC at all: the
//! frames `fitroom loadtest` sends (the synthetic sensor in `cycle` mode with its
//! defaults, as `stages/frame-sensor` in the `frame` benchmark) processed one at a time,
//! each case in turn, interleaved in one run:
//!
//! - `sleep`: after a 32 ms sleep, as the pipeline's processor does between frames at
//!   30 fps (without its poll before the frame);
//! - `sleep, then …`: after the sleep, first a busy wait (spinning, as
//!   `spin-before-frame-us` does before a frame is due; `sched_yield`, as its poll does;
//!   a chain of multiplies), the last frame processed again, or other frames processed
//!   for a while;
//! - `busy`: back to back, never sleeping (what the benchmark measures).
//!
//! Each case's frame is one no case touched for 89 calls (read from memory). Prints the
//! median and the 10th percentile per case, in µs:
//!
//! ```sh
//! cargo run --release -p fitroom-processor --example wake_penalty -- [rounds]
//! ```

#[path = "../tests/support/mod.rs"]
mod support;

use std::time::{Duration, Instant};

use anyhow::Context;
use bytemuck::Zeroable;
use fitroom_processor::{FrameProcessor, ProcessorConfig};
use fitroom_shared_types::FrameMeasurement;

/// The frame period of a 30 fps sensor less the processing, slept between frames.
const SLEEP: Duration = Duration::from_millis(32);

/// What comes before the timed frame.
enum Before {
    /// A [`SLEEP`], then this.
    Sleep(Then),
    /// Ten other frames processed, no sleep.
    Busy,
}

/// What follows the sleep.
enum Then {
    Nothing,
    /// This long in a spin loop.
    Spin(Duration),
    /// This long in `sched_yield` (what the poll before a frame does).
    Yield(Duration),
    /// This long in a chain of integer multiplies.
    Multiply(Duration),
    /// The last frame processed again (its result thrown away).
    LastFrameAgain,
    /// Other frames processed for this long.
    Process(Duration),
}

fn main() -> anyhow::Result<()> {
    let rounds: usize = match std::env::args().nth(1) {
        Some(n) => n.parse().context("rounds: a whole number")?,
        None => 2,
    };
    let frames = support::sensor_cycle();
    let ms = Duration::from_millis;
    let us = Duration::from_micros;
    let cases = [
        ("sleep", Before::Sleep(Then::Nothing)),
        ("sleep, spin 500 us", Before::Sleep(Then::Spin(us(500)))),
        ("sleep, spin 2 ms", Before::Sleep(Then::Spin(ms(2)))),
        ("sleep, yield 500 us", Before::Sleep(Then::Yield(us(500)))),
        ("sleep, yield 2 ms", Before::Sleep(Then::Yield(ms(2)))),
        (
            "sleep, multiply 500 us",
            Before::Sleep(Then::Multiply(us(500))),
        ),
        ("sleep, multiply 2 ms", Before::Sleep(Then::Multiply(ms(2)))),
        (
            "sleep, the last frame again",
            Before::Sleep(Then::LastFrameAgain),
        ),
        ("sleep, busy 2 ms", Before::Sleep(Then::Process(ms(2)))),
        ("sleep, busy 30 ms", Before::Sleep(Then::Process(ms(30)))),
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
                    Before::Sleep(then) => {
                        std::thread::sleep(SLEEP);
                        let start = Instant::now();
                        match then {
                            Then::Nothing => {}
                            Then::Spin(t) => {
                                while start.elapsed() < *t {
                                    std::hint::spin_loop();
                                }
                            }
                            Then::Yield(t) => {
                                while start.elapsed() < *t {
                                    std::thread::yield_now();
                                }
                            }
                            Then::Multiply(t) => {
                                let mut x = 1u64;
                                while start.elapsed() < *t {
                                    for i in 0..100 {
                                        x = x
                                            .wrapping_mul(6_364_136_223_846_793_005)
                                            .wrapping_add(i);
                                    }
                                }
                                std::hint::black_box(x);
                            }
                            Then::LastFrameAgain => {
                                let (h, p) = &frames[at];
                                processor.process_frame(h, p, &mut out);
                            }
                            Then::Process(t) => {
                                while start.elapsed() < *t {
                                    let (h, p) = &frames[next(&mut at)];
                                    processor.process_frame(h, p, &mut out);
                                }
                            }
                        }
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
