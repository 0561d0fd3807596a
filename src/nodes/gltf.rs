//! The consumer's `--gltf DIR`: every window as `DIR/<session>-<window>.glb`
//! (`fitroom-gltf`; docs/contracts.md, "Contract 3 as glTF").
//!
//! The consumer hands each window here *after* it was published over shared memory and
//! written as a JSON line; a worker thread makes the scene and writes the file, so the
//! consumer's loop never waits for the disk. A file is written to `NAME.glb.tmp` and
//! renamed, so a reader never sees half a scene. A failure (the directory cannot be
//! created, the disk is full) is logged at WARN with the path, once per episode, and the
//! windows it lost are counted; it never stops the parameters. Live, the worker holds at
//! most [`QUEUE`] windows and a window beyond that gets no file (counted, logged); in lossless
//! mode (replay) the consumer waits for room, so every window gets its file.

use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
use std::thread::JoinHandle;

use fitroom_gltf::Exporter;
use fitroom_shared_types::SimulationParametersV2;

/// Windows waiting for the worker at most (a live kiosk makes one a second).
pub const QUEUE: usize = 8;

/// The `--gltf` writer of a consumer.
#[derive(Debug)]
pub struct GltfOutput {
    dir: PathBuf,
    queue: Option<SyncSender<SimulationParametersV2>>,
    worker: Option<JoinHandle<()>>,
    lossless: bool,
    dropped: u64,
}

impl GltfOutput {
    /// Starts the worker writing into `dir`, its avatar at the reference body
    /// `height_mm` × `shoulder_width_mm` (`[consumer.avatar]`).
    pub fn start(
        dir: &Path,
        height_mm: f32,
        shoulder_width_mm: f32,
        lossless: bool,
    ) -> anyhow::Result<Self> {
        let (queue, windows) = sync_channel(QUEUE);
        let worker_dir = dir.to_owned();
        let worker = std::thread::Builder::new()
            .name("gltf".to_owned())
            .spawn(move || work(&worker_dir, height_mm, shoulder_width_mm, &windows))
            .map_err(|e| anyhow::anyhow!("cannot start the --gltf writer: {e}"))?;
        tracing::info!(dir = %dir.display(), "writing every window as glTF");
        Ok(Self {
            dir: dir.to_owned(),
            queue: Some(queue),
            worker: Some(worker),
            lossless,
            dropped: 0,
        })
    }

    /// Queues `window` for its file.
    pub fn send(&mut self, window: &SimulationParametersV2) {
        let Some(queue) = &self.queue else { return };
        let sent = if self.lossless {
            queue.send(*window).map_err(|_| ())
        } else {
            match queue.try_send(*window) {
                Ok(()) => Ok(()),
                Err(TrySendError::Full(_)) => {
                    self.dropped += 1;
                    if self.dropped == 1 || self.dropped.is_power_of_two() {
                        tracing::warn!(
                            dir = %self.dir.display(),
                            dropped = self.dropped,
                            "the glTF writer falls behind: windows without a file"
                        );
                    }
                    return;
                }
                Err(TrySendError::Disconnected(_)) => Err(()),
            }
        };
        if sent.is_err() {
            // The worker ended (it logged why): no more files.
            self.queue = None;
        }
    }

    /// Waits until every queued window has its file.
    pub fn finish(mut self) {
        self.queue = None;
        if let Some(worker) = self.worker.take()
            && worker.join().is_err()
        {
            tracing::error!(dir = %self.dir.display(), "the glTF writer panicked");
        }
        if self.dropped > 0 {
            tracing::warn!(
                dir = %self.dir.display(),
                dropped = self.dropped,
                "windows without a glTF file (the writer fell behind)"
            );
        }
    }
}

/// The worker: an exporter, then a file per window until the queue closes.
fn work(
    dir: &Path,
    height_mm: f32,
    shoulder_width_mm: f32,
    windows: &Receiver<SimulationParametersV2>,
) {
    let exporter = match Exporter::new(height_mm, shoulder_width_mm) {
        Ok(e) => e,
        Err(e) => {
            tracing::error!(dir = %dir.display(), "no glTF files: {e}");
            return;
        }
    };
    let mut failing: Option<u64> = None;
    for window in windows {
        let path = dir.join(fitroom_gltf::file_name(window.session, window.window));
        match write(&exporter, &window, &path) {
            Ok(()) => {
                if let Some(lost) = failing.take() {
                    tracing::info!(
                        path = %path.display(),
                        "writing glTF files resumed after {lost} windows were lost"
                    );
                }
            }
            Err(e) => {
                let lost = failing.get_or_insert(0);
                if *lost == 0 {
                    tracing::warn!("cannot write the glTF file {}: {e:#}", path.display());
                }
                *lost += 1;
            }
        }
    }
    if let Some(lost) = failing {
        tracing::warn!(
            dir = %dir.display(),
            "{lost} windows got no glTF file (the last failure is logged above)"
        );
    }
}

fn write(exporter: &Exporter, window: &SimulationParametersV2, path: &Path) -> anyhow::Result<()> {
    let glb = exporter.glb(&window.to_json())?;
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir)?;
    }
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = PathBuf::from(tmp);
    let written = std::fs::write(&tmp, &glb).and_then(|()| std::fs::rename(&tmp, path));
    if written.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    Ok(written?)
}
