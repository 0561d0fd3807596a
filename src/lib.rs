//! `fitroom`: the launcher of the three-process pipeline (demo, kiosk, replay, record),
//! and the tools around it. `main.rs` only calls [`main`].

pub mod bridge;
mod cli;
pub mod config;
pub mod demo;
pub mod instance_lock;
mod ipc;
pub mod kiosk;
pub mod nodes;
pub mod record;
mod replay;
pub mod sd_notify;
pub mod status;
pub mod supervisor;
pub mod view;

pub use cli::main;
