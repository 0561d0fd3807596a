//! Resource use of the pipeline's processes, read from Linux's `/proc` while they run:
//! CPU time (`/proc/<pid>/stat` utime + stime), resident memory and its peak
//! (`/proc/<pid>/status` VmRSS, VmHWM), and the run's shared-memory footprint (the
//! `/dev/shm` files of its iceoryx2 prefix). The parsers are pure; the readers are thin.

use std::os::unix::fs::MetadataExt as _;
use std::path::Path;

use serde::Serialize;

/// One reading of a process.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ProcSample {
    /// utime + stime, in clock ticks.
    pub cpu_ticks: u64,
    pub rss_kib: u64,
    pub hwm_kib: u64,
    /// The private (heap, stack) part of the RSS: RssAnon. VmRSS also counts the shared
    /// memory pages a process has touched so far, which grows as iceoryx2's sample slots
    /// are first used without being a leak.
    pub anon_kib: u64,
}

/// utime + stime (fields 14 and 15) of a `/proc/<pid>/stat` line, in clock ticks. The
/// command name (field 2) may contain spaces and parentheses, so fields are counted after
/// its last `)`.
#[must_use]
pub fn parse_stat_cpu_ticks(stat: &str) -> Option<u64> {
    let rest = &stat[stat.rfind(')')? + 1..];
    let fields: Vec<&str> = rest.split_whitespace().collect();
    // `rest` starts at field 3 (state): utime is field 14, index 11.
    let utime: u64 = fields.get(11)?.parse().ok()?;
    let stime: u64 = fields.get(12)?.parse().ok()?;
    Some(utime + stime)
}

/// The value in kB of `key` (`VmRSS`, `VmHWM`) in a `/proc/<pid>/status` text.
#[must_use]
pub fn parse_status_kib(status: &str, key: &str) -> Option<u64> {
    status.lines().find_map(|line| {
        let value = line.strip_prefix(key)?.strip_prefix(':')?;
        value.split_whitespace().next()?.parse().ok()
    })
}

/// Reads `pid` now (`None` once it exited).
#[must_use]
pub fn sample(pid: u32) -> Option<ProcSample> {
    let dir = Path::new("/proc").join(pid.to_string());
    let stat = std::fs::read_to_string(dir.join("stat")).ok()?;
    let status = std::fs::read_to_string(dir.join("status")).ok()?;
    Some(ProcSample {
        cpu_ticks: parse_stat_cpu_ticks(&stat)?,
        rss_kib: parse_status_kib(&status, "VmRSS").unwrap_or(0),
        hwm_kib: parse_status_kib(&status, "VmHWM").unwrap_or(0),
        anon_kib: parse_status_kib(&status, "RssAnon").unwrap_or(0),
    })
}

/// Clock ticks per second (`sysconf(_SC_CLK_TCK)`, 100 on Linux).
#[must_use]
pub fn clock_ticks_per_s() -> u64 {
    // SAFETY: sysconf only reads a system constant.
    let ticks = unsafe { libc::sysconf(libc::_SC_CLK_TCK) };
    u64::try_from(ticks).ok().filter(|&t| t > 0).unwrap_or(100)
}

/// The readings of one process over a run.
#[derive(Clone, Debug, Default)]
pub struct ProcTrack {
    /// (ns since the run's origin, reading).
    pub samples: Vec<(u64, ProcSample)>,
}

/// What the report says about one process.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct ProcResources {
    pub pid: u32,
    /// CPU time over the whole run, s.
    pub cpu_s: f64,
    /// CPU use after the warm-up, in % of one core.
    pub cpu_percent_of_core: f64,
    /// Peak resident set (VmHWM), MiB.
    pub peak_rss_mib: f64,
    /// Resident set at the end of the warm-up and at the last reading, MiB.
    pub rss_after_warmup_mib: f64,
    pub rss_last_mib: f64,
    /// Resident set growth after the warm-up, in KiB per minute (a least-squares slope).
    pub rss_growth_kib_per_min: f64,
    /// The private part (RssAnon) at the end of the warm-up and at the last reading, MiB,
    /// and its growth after the warm-up, KiB per minute.
    pub anon_rss_after_warmup_mib: f64,
    pub anon_rss_last_mib: f64,
    pub anon_rss_growth_kib_per_min: f64,
    pub samples: usize,
}

impl ProcTrack {
    pub fn push(&mut self, t_ns: u64, sample: ProcSample) {
        self.samples.push((t_ns, sample));
    }

    /// The summary, with `warmup_end_ns` (since the origin) splitting warm-up from steady
    /// state.
    #[must_use]
    pub fn resources(&self, pid: u32, warmup_end_ns: u64, ticks_per_s: u64) -> ProcResources {
        let mib = |kib: u64| kib as f64 / 1024.0;
        let (Some(first), Some(last)) = (self.samples.first(), self.samples.last()) else {
            return ProcResources {
                pid,
                ..ProcResources::default()
            };
        };
        let steady: Vec<&(u64, ProcSample)> = self
            .samples
            .iter()
            .filter(|(t, _)| *t >= warmup_end_ns)
            .collect();
        let start = steady.first().copied().unwrap_or(first);
        let wall_s = last.0.saturating_sub(start.0) as f64 / 1e9;
        let cpu_percent_of_core = if wall_s > 0.0 {
            100.0 * last.1.cpu_ticks.saturating_sub(start.1.cpu_ticks) as f64
                / ticks_per_s as f64
                / wall_s
        } else {
            0.0
        };
        let points = |kib: fn(&ProcSample) -> u64| -> Vec<(f64, f64)> {
            steady
                .iter()
                .map(|(t, s)| (*t as f64 / 60e9, kib(s) as f64))
                .collect()
        };
        ProcResources {
            pid,
            cpu_s: last.1.cpu_ticks as f64 / ticks_per_s as f64,
            cpu_percent_of_core,
            peak_rss_mib: mib(self
                .samples
                .iter()
                .map(|(_, s)| s.hwm_kib)
                .max()
                .unwrap_or(0)),
            rss_after_warmup_mib: mib(start.1.rss_kib),
            rss_last_mib: mib(last.1.rss_kib),
            rss_growth_kib_per_min: slope(&points(|s| s.rss_kib)),
            anon_rss_after_warmup_mib: mib(start.1.anon_kib),
            anon_rss_last_mib: mib(last.1.anon_kib),
            anon_rss_growth_kib_per_min: slope(&points(|s| s.anon_kib)),
            samples: self.samples.len(),
        }
    }
}

/// Least-squares slope of `points` (0 with fewer than two distinct x).
#[must_use]
pub fn slope(points: &[(f64, f64)]) -> f64 {
    let n = points.len() as f64;
    if points.len() < 2 {
        return 0.0;
    }
    let mean_x = points.iter().map(|p| p.0).sum::<f64>() / n;
    let mean_y = points.iter().map(|p| p.1).sum::<f64>() / n;
    let sxx: f64 = points.iter().map(|p| (p.0 - mean_x).powi(2)).sum();
    let sxy: f64 = points.iter().map(|p| (p.0 - mean_x) * (p.1 - mean_y)).sum();
    if sxx <= 0.0 { 0.0 } else { sxy / sxx }
}

/// The `/dev/shm` files of one iceoryx2 prefix.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct ShmFootprint {
    pub files: usize,
    /// Sum of the files' sizes (address space reserved), MiB.
    pub size_mib: f64,
    /// Sum of the pages actually allocated, MiB.
    pub allocated_mib: f64,
}

/// The `/dev/shm` files whose name starts with `prefix`.
#[must_use]
pub fn shm_footprint(prefix: &str) -> ShmFootprint {
    let mut footprint = ShmFootprint::default();
    let Ok(entries) = std::fs::read_dir("/dev/shm") else {
        return footprint;
    };
    for entry in entries.flatten() {
        if !entry.file_name().to_string_lossy().starts_with(prefix) {
            continue;
        }
        if let Ok(meta) = entry.metadata() {
            footprint.files += 1;
            footprint.size_mib += meta.len() as f64 / 1_048_576.0;
            footprint.allocated_mib += (meta.blocks() * 512) as f64 / 1_048_576.0;
        }
    }
    footprint
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn stat_cpu_time_is_read_after_a_command_name_with_spaces() {
        let stat = "4242 (fit (room) x) S 1 4242 4242 0 -1 4194560 1000 0 0 0 \
                    250 50 0 0 20 0 3 0 12345 100000000 2000 18446744073709551615";
        assert_eq!(parse_stat_cpu_ticks(stat), Some(300));
        assert_eq!(parse_stat_cpu_ticks("1 (x) S 1"), None);
    }

    #[test]
    fn status_values_are_read_by_key() {
        let status = "Name:\tfitroom\nVmHWM:\t   20480 kB\nVmRSS:\t   10240 kB\n";
        assert_eq!(parse_status_kib(status, "VmHWM"), Some(20480));
        assert_eq!(parse_status_kib(status, "VmRSS"), Some(10240));
        assert_eq!(parse_status_kib(status, "VmSwap"), None);
    }

    #[test]
    fn own_process_can_be_sampled() {
        let s = sample(std::process::id()).unwrap();
        assert!(s.rss_kib > 0 && s.hwm_kib >= s.rss_kib, "{s:?}");
    }

    #[test]
    fn cpu_percent_and_rss_growth_come_from_the_steady_samples() {
        let mut track = ProcTrack::default();
        // Warm-up: 1 s, then 60 s at 25 % of a core, RSS growing 60 KiB per minute.
        track.push(
            0,
            ProcSample {
                cpu_ticks: 0,
                rss_kib: 1000,
                hwm_kib: 5000,
                anon_kib: 500,
            },
        );
        for i in 0..=60u64 {
            track.push(
                (1 + i) * 1_000_000_000,
                ProcSample {
                    cpu_ticks: 100 + i * 25,
                    rss_kib: 2000 + i,
                    hwm_kib: 5000,
                    anon_kib: 700,
                },
            );
        }
        let r = track.resources(7, 1_000_000_000, 100);
        assert!((r.cpu_percent_of_core - 25.0).abs() < 1e-9, "{r:?}");
        assert!((r.rss_growth_kib_per_min - 60.0).abs() < 1e-6, "{r:?}");
        assert!(r.anon_rss_growth_kib_per_min.abs() < 1e-6, "{r:?}");
        assert!((r.peak_rss_mib - 5000.0 / 1024.0).abs() < 1e-9);
        assert_eq!(r.samples, 62);
    }
}
