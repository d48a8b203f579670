//! The companion computer's own health for ONBOARD_COMPUTER_STATUS: uptime,
//! CPU load per core, RAM, temperatures. Read from /proc and
//! /sys/class/thermal; whatever is missing (containers, other OSes) is
//! reported as "unused" in the message, never as an error.

use std::path::{Path, PathBuf};

use mavlink::dialects::ardupilotmega::{MavMessage, ONBOARD_COMPUTER_STATUS_DATA};

/// Busy and total jiffies of one CPU line of /proc/stat.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CpuTimes {
    pub busy: u64,
    pub total: u64,
}

/// Per-core times from /proc/stat (`cpuN` lines; the `cpu` total line is skipped).
pub fn parse_proc_stat(text: &str) -> Vec<CpuTimes> {
    text.lines()
        .filter(|l| l.starts_with("cpu") && l.as_bytes().get(3).is_some_and(u8::is_ascii_digit))
        .filter_map(|l| {
            let v: Vec<u64> = l
                .split_whitespace()
                .skip(1)
                .map_while(|x| x.parse().ok())
                .collect();
            if v.len() < 4 {
                return None;
            }
            // user nice system idle iowait irq softirq steal (guest is inside user).
            let total: u64 = v.iter().take(8).sum();
            let idle = v[3] + v.get(4).copied().unwrap_or(0);
            Some(CpuTimes {
                busy: total.saturating_sub(idle),
                total,
            })
        })
        .collect()
}

/// (used, total) MiB from /proc/meminfo; used = MemTotal − MemAvailable.
pub fn parse_meminfo(text: &str) -> Option<(u32, u32)> {
    let field = |name: &str| -> Option<u64> {
        text.lines()
            .find(|l| l.starts_with(name))?
            .split_whitespace()
            .nth(1)?
            .parse()
            .ok()
    };
    let total_kib = field("MemTotal:")?;
    let avail_kib = field("MemAvailable:")?;
    let mib = |k: u64| u32::try_from(k / 1024).unwrap_or(u32::MAX - 1);
    Some((mib(total_kib.saturating_sub(avail_kib)), mib(total_kib)))
}

/// Milliseconds since boot from /proc/uptime.
pub fn parse_uptime_ms(text: &str) -> Option<u32> {
    let s: f64 = text.split_whitespace().next()?.parse().ok()?;
    (s.is_finite() && s >= 0.0).then(|| (s * 1000.0).min(u32::MAX as f64) as u32)
}

/// °C from a thermal zone's `temp` (millidegrees).
pub fn parse_millicelsius(text: &str) -> Option<i8> {
    let m: i64 = text.trim().parse().ok()?;
    // i8::MAX means "unused" in the message: clamp real values below it.
    Some((m / 1000).clamp(i8::MIN as i64, i8::MAX as i64 - 1) as i8)
}

/// One reading of the host.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct HostStats {
    pub uptime_ms: Option<u32>,
    /// Load per core since the previous reading, percent.
    pub cpu_percent: Vec<u8>,
    pub ram_used_mib: Option<u32>,
    pub ram_total_mib: Option<u32>,
    /// Thermal zones in order, °C.
    pub temperatures_c: Vec<i8>,
}

/// Reads the host, keeping the previous CPU times so load is over the
/// interval between readings (the first is over the time since `new`).
#[derive(Debug, Clone)]
pub struct HostMonitor {
    proc_dir: PathBuf,
    thermal_dir: PathBuf,
    prev_cpu: Vec<CpuTimes>,
}

impl Default for HostMonitor {
    fn default() -> Self {
        HostMonitor::new()
    }
}

impl HostMonitor {
    pub fn new() -> HostMonitor {
        HostMonitor::with_roots(Path::new("/proc"), Path::new("/sys/class/thermal"))
    }

    /// Reads from other directories (tests).
    pub fn with_roots(proc_dir: &Path, thermal_dir: &Path) -> HostMonitor {
        let mut m = HostMonitor {
            proc_dir: proc_dir.to_path_buf(),
            thermal_dir: thermal_dir.to_path_buf(),
            prev_cpu: Vec::new(),
        };
        m.prev_cpu = m.cpu_times();
        m
    }

    fn read(&self, path: PathBuf) -> Option<String> {
        std::fs::read_to_string(path).ok()
    }

    fn cpu_times(&self) -> Vec<CpuTimes> {
        self.read(self.proc_dir.join("stat"))
            .map(|t| parse_proc_stat(&t))
            .unwrap_or_default()
    }

    fn temperatures(&self) -> Vec<i8> {
        let Ok(dir) = std::fs::read_dir(&self.thermal_dir) else {
            return Vec::new();
        };
        let mut zones: Vec<(u32, PathBuf)> = dir
            .filter_map(|e| e.ok())
            .filter_map(|e| {
                let name = e.file_name().into_string().ok()?;
                let n = name.strip_prefix("thermal_zone")?.parse().ok()?;
                Some((n, e.path()))
            })
            .collect();
        zones.sort();
        zones
            .into_iter()
            .filter_map(|(_, p)| parse_millicelsius(&self.read(p.join("temp"))?))
            .collect()
    }

    pub fn sample(&mut self) -> HostStats {
        let now = self.cpu_times();
        let cpu_percent = if now.len() == self.prev_cpu.len() {
            now.iter()
                .zip(&self.prev_cpu)
                .map(|(n, p)| {
                    let total = n.total.saturating_sub(p.total);
                    let busy = n.busy.saturating_sub(p.busy);
                    (busy * 100)
                        .checked_div(total)
                        .map_or(0, |p| p.min(100) as u8)
                })
                .collect()
        } else {
            Vec::new()
        };
        self.prev_cpu = now;
        let ram = self
            .read(self.proc_dir.join("meminfo"))
            .and_then(|t| parse_meminfo(&t));
        HostStats {
            uptime_ms: self
                .read(self.proc_dir.join("uptime"))
                .and_then(|t| parse_uptime_ms(&t)),
            cpu_percent,
            ram_used_mib: ram.map(|r| r.0),
            ram_total_mib: ram.map(|r| r.1),
            temperatures_c: self.temperatures(),
        }
    }
}

/// ONBOARD_COMPUTER_STATUS from a reading; unknown fields carry the
/// message's "unused" value (UINT8_MAX, INT8_MAX, UINT32_MAX, INT16_MAX).
pub fn onboard_computer_status(h: &HostStats, time_usec: u64) -> MavMessage {
    let mut cpu_cores = [u8::MAX; 8];
    for (slot, p) in cpu_cores.iter_mut().zip(&h.cpu_percent) {
        *slot = (*p).min(100);
    }
    let mut temperature_core = [i8::MAX; 8];
    for (slot, t) in temperature_core.iter_mut().zip(&h.temperatures_c) {
        *slot = *t;
    }
    MavMessage::ONBOARD_COMPUTER_STATUS(ONBOARD_COMPUTER_STATUS_DATA {
        time_usec,
        uptime: h.uptime_ms.unwrap_or(0),
        ram_usage: h.ram_used_mib.unwrap_or(u32::MAX),
        ram_total: h.ram_total_mib.unwrap_or(u32::MAX),
        storage_type: [u32::MAX; 4],
        storage_usage: [u32::MAX; 4],
        storage_total: [u32::MAX; 4],
        link_type: [u32::MAX; 6],
        link_tx_rate: [u32::MAX; 6],
        link_rx_rate: [u32::MAX; 6],
        link_tx_max: [u32::MAX; 6],
        link_rx_max: [u32::MAX; 6],
        fan_speed: [i16::MAX; 4],
        mavtype: 0, // mission computer, primary
        cpu_cores,
        cpu_combined: [u8::MAX; 10],
        gpu_cores: [u8::MAX; 4],
        gpu_combined: [u8::MAX; 10],
        temperature_board: i8::MAX,
        temperature_core,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const STAT_A: &str = "cpu  200 0 100 700 0 0 0 0 0 0\n\
        cpu0 100 0 50 350 0 0 0 0 0 0\n\
        cpu1 100 0 50 350 0 0 0 0 0 0\nintr 1 2 3\n";
    const STAT_B: &str = "cpu  500 0 100 1400 0 0 0 0 0 0\n\
        cpu0 100 0 50 850 0 0 0 0 0 0\n\
        cpu1 400 0 50 550 0 0 0 0 0 0\n";

    #[test]
    fn parses_proc_files() {
        let c = parse_proc_stat(STAT_A);
        assert_eq!(
            c,
            vec![
                CpuTimes {
                    busy: 150,
                    total: 500
                };
                2
            ]
        );
        let mem = "MemTotal:       4000000 kB\nMemFree: 1 kB\nMemAvailable:   3000000 kB\n";
        assert_eq!(parse_meminfo(mem), Some((976, 3906)));
        assert_eq!(parse_meminfo("MemTotal: 5 kB\n"), None);
        assert_eq!(parse_uptime_ms("1258.22 1108.77\n"), Some(1_258_220));
        assert_eq!(parse_uptime_ms("garbage"), None);
        assert_eq!(parse_millicelsius("48312\n"), Some(48));
        assert_eq!(parse_millicelsius("-5000"), Some(-5));
        assert_eq!(
            parse_millicelsius("400000"),
            Some(126),
            "clamped below 'unused'"
        );
    }

    #[test]
    fn monitor_reads_a_fake_tree_and_tolerates_missing_files() {
        let root = std::env::temp_dir().join(format!("uavdiag-host-{}", std::process::id()));
        let proc_dir = root.join("proc");
        let thermal = root.join("thermal");
        std::fs::create_dir_all(thermal.join("thermal_zone1")).unwrap();
        std::fs::create_dir_all(thermal.join("thermal_zone0")).unwrap();
        std::fs::create_dir_all(&proc_dir).unwrap();
        std::fs::write(proc_dir.join("stat"), STAT_A).unwrap();
        std::fs::write(thermal.join("thermal_zone0/temp"), "45000\n").unwrap();
        std::fs::write(thermal.join("thermal_zone1/temp"), "52000\n").unwrap();
        let mut m = HostMonitor::with_roots(&proc_dir, &thermal);
        std::fs::write(proc_dir.join("stat"), STAT_B).unwrap();
        let h = m.sample();
        assert_eq!(h.cpu_percent, vec![0, 60]);
        assert_eq!(h.temperatures_c, vec![45, 52]);
        assert_eq!(h.uptime_ms, None);
        assert_eq!(h.ram_total_mib, None);
        let MavMessage::ONBOARD_COMPUTER_STATUS(d) = onboard_computer_status(&h, 7) else {
            unreachable!()
        };
        assert_eq!(&d.cpu_cores[..3], &[0, 60, u8::MAX]);
        assert_eq!(&d.temperature_core[..3], &[45, 52, i8::MAX]);
        assert_eq!(d.ram_total, u32::MAX);

        // Nothing readable at all: still a valid message.
        let mut empty = HostMonitor::with_roots(&root.join("none"), &root.join("none"));
        assert_eq!(empty.sample(), HostStats::default());
        std::fs::remove_dir_all(&root).unwrap();
    }

    #[test]
    fn this_machine_reads_something() {
        // /proc exists on the Linux machines uavdiag runs on.
        let mut m = HostMonitor::new();
        let h = m.sample();
        if Path::new("/proc/meminfo").exists() {
            assert!(h.ram_total_mib.unwrap() > 0);
            assert!(!h.cpu_percent.is_empty());
        }
    }
}
