//! The shipped configuration file: it parses, it is the defaults, and every
//! key the daemon reads is in it with a comment above it.

use std::path::Path;

use uavdiag::daemon::config::{Config, ConfigError};

const SHIPPED: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/config/uavdiag.toml");

#[test]
fn shipped_file_loads_and_equals_the_defaults() {
    let c = Config::load(Path::new(SHIPPED)).unwrap();
    assert_eq!(c, Config::default());
}

#[test]
fn every_key_is_in_the_shipped_file_with_a_comment() {
    let text = std::fs::read_to_string(SHIPPED).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    // Every key of the full configuration, optional ones included.
    let mut full = Config::default();
    full.telemetry.request_interval_ms = Some(50);
    full.link.signing = Some(uavdiag::link::config::SigningOptions {
        key_file: "/etc/uavdiag/signing.key".into(),
        timestamp_file: "/var/lib/uavdiag/signing.timestamp".into(),
        sign_outgoing: true,
        accept_unsigned: false,
        accept_unsigned_telemetry: true,
        link_id: 0,
    });
    let table = toml::Table::try_from(&full).unwrap();
    let mut checked = 0;
    for (section, keys) in &table {
        let header = format!("[{section}]");
        let start = lines
            .iter()
            .position(|l| l.trim() == header)
            .unwrap_or_else(|| panic!("section {header} missing"));
        let end = lines[start + 1..]
            .iter()
            .position(|l| l.trim_start().starts_with('['))
            .map_or(lines.len(), |i| start + 1 + i);
        // A sub-table ([link.signing], commented out in the shipped file)
        // is documented inside its section.
        let mut names = Vec::new();
        for (key, value) in keys.as_table().unwrap() {
            match value.as_table() {
                Some(sub) => names.extend(sub.keys().cloned()),
                None => names.push(key.clone()),
            }
        }
        for key in &names {
            let at = (start..end)
                .find(|&i| {
                    let l = lines[i].trim_start_matches('#').trim();
                    l.starts_with(&format!("{key} ="))
                })
                .unwrap_or_else(|| panic!("{section}.{key} is not in {SHIPPED}"));
            // The comment block above it (possibly shared with a sibling key).
            let commented = lines[start + 1..at]
                .iter()
                .rev()
                .take_while(|l| !l.trim().is_empty())
                .any(|l| l.trim_start().starts_with("# ") && !l.contains(" = "))
                || lines[at].trim_start().starts_with('#');
            assert!(commented, "{section}.{key} has no comment above it");
            checked += 1;
        }
    }
    assert!(checked >= 20, "only {checked} keys checked");
}

#[test]
fn a_bad_value_in_a_file_names_file_key_and_value() {
    let dir = std::env::temp_dir().join(format!("uavdiag-config-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("bad.toml");
    std::fs::write(&path, "[decision]\nalarm_threshold = 1.7\n").unwrap();
    let e = Config::load(&path).unwrap_err();
    assert!(matches!(
        e,
        ConfigError::Invalid {
            key: "decision.alarm_threshold",
            ..
        }
    ));
    assert_eq!(
        e.to_string(),
        "decision.alarm_threshold: 1.7 is outside 0..1"
    );

    std::fs::write(&path, "[link]\nurl = \"udp:0.0.0.0:14550\"\nspeed = 3\n").unwrap();
    let e = Config::load(&path).unwrap_err().to_string();
    assert!(
        e.contains("bad.toml") && e.contains("unknown field `speed`"),
        "{e}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
