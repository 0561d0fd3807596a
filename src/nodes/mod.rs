//! The three pipeline processes as thin shells: each opens its hops through
//! `fitroom-transport`, runs the transport's event loop, and calls its library
//! (`fitroom-producer`/`fitroom-world` sources, `fitroom-processor`, `fitroom-consumer`)
//! for everything else. Each loop is generic over the iceoryx2 service type, so the
//! tests below run them in-process.

pub mod consumer;
pub mod gltf;
pub mod output;
pub mod output_thread;
pub mod processor;
pub mod producer;

#[cfg(test)]
mod tests;
