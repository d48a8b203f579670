//! The shipped systemd unit: `systemd-analyze verify` finds nothing to say
//! about it (with ExecStart pointed at the binary just built, so the check of
//! the executable means something), it has the directives the deployment
//! relies on, and its offline security exposure stays low.

use std::path::{Path, PathBuf};
use std::process::Command;

const UNIT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/systemd/uavdiag.service");
const INSTALLED_EXE: &str = "/usr/local/bin/uavdiag";

fn systemd_analyze() -> PathBuf {
    std::env::var_os("PATH")
        .iter()
        .flat_map(std::env::split_paths)
        .map(|d| d.join("systemd-analyze"))
        .find(|p| p.is_file())
        .unwrap_or_else(|| {
            panic!("systemd-analyze not found: run ./test.sh (it installs systemd with apt-get)")
        })
}

/// The unit with ExecStart on the freshly built binary, in its own directory.
fn unit_under_test(tag: &str, extra: &str) -> PathBuf {
    let text = std::fs::read_to_string(UNIT).unwrap();
    assert!(text.contains(&format!("ExecStart={INSTALLED_EXE} ")));
    let text = text.replace(
        &format!("ExecStart={INSTALLED_EXE} "),
        &format!("ExecStart={} ", env!("CARGO_BIN_EXE_uavdiag")),
    );
    let text = text.replace("[Service]\n", &format!("[Service]\n{extra}"));
    let dir = std::env::temp_dir().join(format!("uavdiag-unit-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("uavdiag.service");
    std::fs::write(&path, text).unwrap();
    path
}

/// Everything systemd-analyze says about our unit (empty = clean).
fn complaints(tool: &Path, args: &[&str], unit: &Path) -> (bool, Vec<String>) {
    let out = Command::new(tool)
        .args(args)
        .arg(unit)
        // Without a journal (containers, CI) messages would go nowhere.
        .env("SYSTEMD_LOG_TARGET", "console")
        .env("SYSTEMD_LOG_COLOR", "0")
        .output()
        .unwrap();
    let dir = unit.parent().unwrap().to_string_lossy().into_owned();
    let lines = String::from_utf8_lossy(&out.stderr)
        .lines()
        .chain(String::from_utf8_lossy(&out.stdout).lines())
        .filter(|l| l.contains("uavdiag.service") || l.contains(&dir))
        .map(str::to_string)
        .collect();
    (out.status.success(), lines)
}

#[test]
fn systemd_analyze_verify_is_silent_about_the_unit() {
    let tool = systemd_analyze();
    let unit = unit_under_test("ok", "");
    let (ok, said) = complaints(&tool, &["verify", "--man=no"], &unit);
    assert!(
        ok && said.is_empty(),
        "systemd-analyze verify:\n{}",
        said.join("\n")
    );

    // The same check does catch a mistake (so silence above means something).
    let broken = unit_under_test("broken", "Restrat=always\n");
    let (_, said) = complaints(&tool, &["verify", "--man=no"], &broken);
    assert!(
        said.iter()
            .any(|l| l.contains("Unknown key 'Restrat' in section [Service]")),
        "a misplaced key went unnoticed: {said:?}"
    );
    for u in [unit, broken] {
        std::fs::remove_dir_all(u.parent().unwrap()).unwrap();
    }
}

#[test]
fn offline_security_exposure_stays_low() {
    let tool = systemd_analyze();
    let unit = unit_under_test("security", "");
    let out = Command::new(&tool)
        .args(["security", "--offline=true", "--no-pager"])
        .arg(&unit)
        .env("SYSTEMD_LOG_TARGET", "console")
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    let line = text
        .lines()
        .find(|l| l.contains("Overall exposure level for uavdiag.service"))
        .unwrap_or_else(|| panic!("no exposure level in:\n{text}"));
    let level: f64 = line
        .split(':')
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("cannot read {line:?}"));
    // The bound; measured 1.6 with the shipped unit.
    assert!(level <= 2.0, "exposure {level} (was 1.6): {line}");
    std::fs::remove_dir_all(unit.parent().unwrap()).unwrap();
}

#[test]
fn the_unit_has_the_directives_the_deployment_relies_on() {
    let text = std::fs::read_to_string(UNIT).unwrap();
    let set: Vec<&str> = text
        .lines()
        .map(str::trim)
        .filter(|l| !l.starts_with('#'))
        .collect();
    for d in [
        "Type=notify",
        "NotifyAccess=main",
        "WatchdogSec=10s",
        "MemoryMax=256M",
        "ExecStart=/usr/local/bin/uavdiag run --config /etc/uavdiag/uavdiag.toml",
        "Restart=on-failure",
        "User=uavdiag",
        "SupplementaryGroups=dialout",
        "KillSignal=SIGTERM",
        "TimeoutStopSec=10s",
        "NoNewPrivileges=yes",
        "ProtectSystem=strict",
        "ProtectHome=yes",
        "PrivateTmp=yes",
        "ProtectKernelTunables=yes",
        "ProtectKernelModules=yes",
        "ProtectKernelLogs=yes",
        "RestrictAddressFamilies=AF_INET AF_INET6 AF_UNIX",
        "DevicePolicy=closed",
        "DeviceAllow=char-ttyAMA rw",
        "DeviceAllow=char-ttyACM rw",
    ] {
        assert!(set.contains(&d), "{d} missing from {UNIT}");
    }
}
