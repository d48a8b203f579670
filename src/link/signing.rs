//! MAVLink 2 message signing on the daemon's link, with the `mavlink` crate's
//! [`SigningData`] (SHA-256 over key, header, payload, CRC, link id and
//! timestamp; 48-bit signature; a frame is refused unless its timestamp is
//! newer than the last one accepted for its (link id, system, component)).
//!
//! - [`Signing::check`] tells what an incoming frame is: unsigned, signed and
//!   valid, badly signed, or a replay (a good signature with an old
//!   timestamp). The crate decides; when it refuses, the signature is
//!   recomputed (the crate's function) only to name the reason.
//! - [`admit`] is the policy: which of those go through, by kind of message.
//! - [`Signing::sign`] signs what we send, on a timestamp that never goes
//!   back, even across restarts: it is kept in `timestamp_file`
//!   ([`TimestampStore`]), written every [`PERSIST_EVERY`] and at close.
//!
//! The crate's [`SigningData`] cannot be told where its timestamp starts; it
//! moves its clock to the newest timestamp of a frame it verifies, so it is
//! started by verifying one frame signed at the start timestamp ([`seed`]).

use std::io;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use mavlink::dialects::ardupilotmega::{MavMessage, HEARTBEAT_DATA};
use mavlink::{MAVLinkMessageRaw, MAVLinkV2MessageRaw, MavHeader, SigningConfig, SigningData};

use super::config::SigningOptions;

/// The signing timestamp's unit is 10 µs since 2015-01-01 00:00:00 UTC.
pub const EPOCH_2015_UNIX_S: u64 = 1_420_070_400;
/// How often the timestamp is written to its file while signing.
pub const PERSIST_EVERY: Duration = Duration::from_secs(10);
/// A timestamp has 48 bits.
const TIMESTAMP_MAX: u64 = (1 << 48) - 1;
/// The MAVLink 2 "signed" incompatibility flag.
const IFLAG_SIGNED: u8 = 0x01;

/// Now, as a signing timestamp (0 on a clock set before 2015: a board
/// without a real-time clock).
pub fn timestamp_now() -> u64 {
    let us = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_micros());
    (us.saturating_sub(u128::from(EPOCH_2015_UNIX_S) * 1_000_000) / 10) as u64
}

/// What signing let in and refused, counted since start.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SigningCounts {
    /// Frames with a valid signature.
    pub signed_valid: u64,
    /// Unsigned frames let in (the autopilot's telemetry, or `accept_unsigned`).
    pub unsigned_accepted: u64,
    /// Frames refused: unsigned, badly signed, replayed.
    pub refused_unsigned: u64,
    pub refused_bad_signature: u64,
    pub refused_replay: u64,
    /// Of the refused frames, the commands (COMMAND_LONG / COMMAND_INT).
    pub refused_commands: u64,
}

impl SigningCounts {
    /// Every refused frame.
    pub fn refused(&self) -> u64 {
        self.refused_unsigned + self.refused_bad_signature + self.refused_replay
    }
}

/// What is wrong with a key file or a timestamp file; names the file.
#[derive(Debug, thiserror::Error)]
pub enum SigningError {
    #[error("link.signing.key_file {path}: cannot read it: {source}")]
    KeyRead { path: PathBuf, source: io::Error },
    #[error("link.signing.key_file {path}: {what} (expected the 32-byte key as 64 hexadecimal digits, e.g. from `openssl rand -hex 32`)")]
    KeyFormat { path: PathBuf, what: String },
    #[error("link.signing.timestamp_file {path}: cannot read it: {source}")]
    TimestampRead { path: PathBuf, source: io::Error },
    #[error("link.signing.timestamp_file {path}: {what} (expected one whole number: the signing timestamp, in 10 µs since 2015-01-01)")]
    TimestampFormat { path: PathBuf, what: String },
    #[error("link.signing.timestamp_file {path}: cannot write it: {source}")]
    TimestampWrite { path: PathBuf, source: io::Error },
}

/// Reads a key file: 64 hexadecimal digits (upper or lower case), surrounding
/// white space ignored.
pub fn load_key(path: &Path) -> Result<[u8; 32], SigningError> {
    let bytes = std::fs::read(path).map_err(|source| SigningError::KeyRead {
        path: path.to_path_buf(),
        source,
    })?;
    parse_key(&bytes).map_err(|what| SigningError::KeyFormat {
        path: path.to_path_buf(),
        what,
    })
}

fn parse_key(bytes: &[u8]) -> Result<[u8; 32], String> {
    let text = std::str::from_utf8(bytes)
        .map_err(|_| format!("{} bytes that are not text", bytes.len()))?
        .trim();
    if text.is_empty() {
        return Err("it is empty".into());
    }
    if let Some((i, c)) = text.char_indices().find(|(_, c)| !c.is_ascii_hexdigit()) {
        return Err(format!(
            "'{c}' at character {} is not a hexadecimal digit",
            i + 1
        ));
    }
    if text.len() != 64 {
        return Err(format!("{} hexadecimal digits, not 64", text.len()));
    }
    let mut key = [0u8; 32];
    for (i, b) in key.iter_mut().enumerate() {
        *b = u8::from_str_radix(&text[2 * i..2 * i + 2], 16).expect("checked hex");
    }
    Ok(key)
}

/// A key anyone on the machine can read is no secret: say so (the daemon
/// still starts; the operator decides).
fn warn_if_world_readable(path: &Path) {
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        if let Ok(meta) = std::fs::metadata(path) {
            let mode = meta.permissions().mode();
            if mode & 0o004 != 0 {
                tracing::warn!(
                    "link.signing.key_file {}: readable by every user (mode {:o}); chmod 640 or 600",
                    path.display(),
                    mode & 0o777
                );
            }
        }
    }
}

/// The file our signing timestamp is kept in: one decimal number.
#[derive(Debug, Clone)]
pub struct TimestampStore {
    path: PathBuf,
}

impl TimestampStore {
    pub fn new(path: &Path) -> TimestampStore {
        TimestampStore {
            path: path.to_path_buf(),
        }
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The stored timestamp; None when there is no file yet (first start).
    pub fn load(&self) -> Result<Option<u64>, SigningError> {
        let text = match std::fs::read_to_string(&self.path) {
            Ok(t) => t,
            Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(None),
            Err(source) => {
                return Err(SigningError::TimestampRead {
                    path: self.path.clone(),
                    source,
                })
            }
        };
        let bad = |what: String| SigningError::TimestampFormat {
            path: self.path.clone(),
            what,
        };
        let t = text.trim();
        let n: u64 = t.parse().map_err(|_| {
            bad(format!(
                "'{}' is not a whole number",
                t.chars().take(40).collect::<String>()
            ))
        })?;
        if n > TIMESTAMP_MAX {
            return Err(bad(format!("{n} does not fit in 48 bits")));
        }
        Ok(Some(n))
    }

    /// Writes `timestamp` (through a temporary file renamed over the old one,
    /// so a crash never leaves half a number).
    pub fn save(&self, timestamp: u64) -> Result<(), SigningError> {
        let mut tmp = self.path.clone().into_os_string();
        tmp.push(".tmp");
        let tmp = PathBuf::from(tmp);
        std::fs::write(&tmp, format!("{timestamp}\n"))
            .and_then(|()| std::fs::rename(&tmp, &self.path))
            .map_err(|source| SigningError::TimestampWrite {
                path: self.path.clone(),
                source,
            })
    }
}

/// Where our timestamp starts: after anything we may have sent before the
/// last write of the file (it is written every [`PERSIST_EVERY`], so up to
/// that much of a clock-driven timestamp may have gone out unsaved), and not
/// before now.
pub fn start_timestamp(stored: Option<u64>, now: u64) -> u64 {
    let margin = PERSIST_EVERY.as_micros() as u64 / 10;
    match stored {
        Some(s) => now.max(s.saturating_add(margin + 1)).min(TIMESTAMP_MAX),
        None => now,
    }
}

/// A frame signed with `key` at `timestamp` by `header`, the crate's way.
fn signed_at(
    key: &[u8; 32],
    link_id: u8,
    header: MavHeader,
    timestamp: u64,
) -> MAVLinkV2MessageRaw {
    let mut raw = MAVLinkV2MessageRaw::new();
    raw.serialize_message_for_signing(header, &MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()));
    raw.signature_timestamp_bytes_mut()
        .copy_from_slice(&timestamp.to_le_bytes()[..6]);
    *raw.signature_link_id_mut() = link_id;
    let mut sig = [0u8; 6];
    raw.calculate_signature(key, &mut sig);
    raw.signature_value_mut().copy_from_slice(&sig);
    raw
}

/// Moves `data`'s clock to `timestamp` (see the module's note): it verifies
/// one frame from system 0 (nobody) signed at that time.
fn seed(data: &SigningData, key: &[u8; 32], timestamp: u64) -> bool {
    let nobody = MavHeader {
        system_id: 0,
        component_id: 0,
        sequence: 0,
    };
    data.verify_signature(&signed_at(key, 255, nobody, timestamp))
}

/// What an incoming frame is, signing-wise.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Check {
    /// No signature (MAVLink 1 frames included).
    Unsigned,
    /// Signed with our key, newer than anything before from its sender.
    Valid,
    /// Signed, but not with our key (or altered).
    BadSignature,
    /// Our key's signature, but not newer than the last one accepted from
    /// that (link id, system, component), or a new sender more than a
    /// minute behind our clock: a replay.
    Replay,
}

/// Why a frame was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Refusal {
    Unsigned,
    BadSignature,
    Replay,
}

impl Refusal {
    /// For the log and STATUSTEXT.
    pub fn word(self) -> &'static str {
        match self {
            Refusal::Unsigned => "unsigned",
            Refusal::BadSignature => "bad signature",
            Refusal::Replay => "replayed",
        }
    }

    /// For a STATUSTEXT (50 characters in all).
    pub fn short(self) -> &'static str {
        match self {
            Refusal::Unsigned => "unsigned",
            Refusal::BadSignature => "bad sig",
            Refusal::Replay => "replay",
        }
    }
}

/// The autopilot's messages the daemon reads (diagnosis, arming, stream
/// requests): the only ones `accept_unsigned_telemetry` lets in unsigned.
pub fn is_telemetry(msg: &MavMessage) -> bool {
    matches!(
        msg,
        MavMessage::HEARTBEAT(_)
            | MavMessage::ATTITUDE(_)
            | MavMessage::SERVO_OUTPUT_RAW(_)
            | MavMessage::RAW_IMU(_)
            | MavMessage::SCALED_IMU(_)
            | MavMessage::SCALED_IMU2(_)
            | MavMessage::SCALED_IMU3(_)
            | MavMessage::HIGHRES_IMU(_)
            | MavMessage::SYSTEM_TIME(_)
            | MavMessage::COMMAND_ACK(_)
    )
}

/// A command (what the daemon answers): never let in unsigned unless
/// `accept_unsigned`.
pub fn is_command(msg: &MavMessage) -> bool {
    matches!(
        msg,
        MavMessage::COMMAND_LONG(_) | MavMessage::COMMAND_INT(_)
    )
}

/// The policy: whether a frame goes through. Bad signatures and replays never
/// do; unsigned frames do with `accept_unsigned`, or when they are the
/// autopilot's telemetry and `accept_unsigned_telemetry` is set.
pub fn admit(
    opts: &SigningOptions,
    check: Check,
    from_autopilot: bool,
    msg: &MavMessage,
) -> Result<(), Refusal> {
    match check {
        Check::Valid => Ok(()),
        Check::BadSignature => Err(Refusal::BadSignature),
        Check::Replay => Err(Refusal::Replay),
        Check::Unsigned => {
            if opts.accept_unsigned
                || (opts.accept_unsigned_telemetry && from_autopilot && is_telemetry(msg))
            {
                Ok(())
            } else {
                Err(Refusal::Unsigned)
            }
        }
    }
}

/// The link's signing: the key, the crate's state for what comes in and
/// what goes out, and the timestamp kept across restarts.
pub struct Signing {
    opts: SigningOptions,
    key: [u8; 32],
    incoming: SigningData,
    outgoing: Option<SigningData>,
    store: TimestampStore,
    kept: Mutex<Kept>,
}

impl std::fmt::Debug for Signing {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        // Never the key.
        f.debug_struct("Signing")
            .field("opts", &self.opts)
            .field("store", &self.store)
            .finish_non_exhaustive()
    }
}

/// The newest timestamp used or accepted, and when it was last written.
#[derive(Debug)]
struct Kept {
    newest: u64,
    saved: u64,
    saved_at: Instant,
}

impl Signing {
    /// Reads the key and the stored timestamp, and writes the start
    /// timestamp back at once (so a crash right after start still moves it
    /// on). Every error names the file and what is wrong with it.
    pub fn open(opts: &SigningOptions) -> Result<Signing, SigningError> {
        let key = load_key(&opts.key_file)?;
        warn_if_world_readable(&opts.key_file);
        let store = TimestampStore::new(&opts.timestamp_file);
        let stored = store.load()?;
        let start = start_timestamp(stored, timestamp_now());
        store.save(start)?;
        Ok(Signing::with_start(opts, key, store, start))
    }

    fn with_start(
        opts: &SigningOptions,
        key: [u8; 32],
        store: TimestampStore,
        start: u64,
    ) -> Signing {
        let incoming =
            SigningData::from_config(SigningConfig::new(key, opts.link_id, false, false));
        seed(&incoming, &key, start);
        let outgoing = opts.sign_outgoing.then(|| {
            let d = SigningData::from_config(SigningConfig::new(key, opts.link_id, true, false));
            seed(&d, &key, start);
            d
        });
        Signing {
            opts: opts.clone(),
            key,
            incoming,
            outgoing,
            store,
            kept: Mutex::new(Kept {
                newest: start,
                saved: start,
                saved_at: Instant::now(),
            }),
        }
    }

    pub fn options(&self) -> &SigningOptions {
        &self.opts
    }

    pub fn signs_outgoing(&self) -> bool {
        self.outgoing.is_some()
    }

    fn kept(&self) -> std::sync::MutexGuard<'_, Kept> {
        self.kept.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// What an incoming frame is (a valid one moves the sender's replay
    /// window on).
    pub fn check(&self, raw: &MAVLinkMessageRaw) -> Check {
        let MAVLinkMessageRaw::V2(v2) = raw else {
            return Check::Unsigned;
        };
        if v2.incompatibility_flags() & IFLAG_SIGNED == 0 {
            return Check::Unsigned;
        }
        if self.incoming.verify_signature(v2) {
            self.note(v2.signature_timestamp());
            return Check::Valid;
        }
        // The crate refused it; only the reason is ours to find.
        let mut sig = [0u8; 6];
        v2.calculate_signature(&self.key, &mut sig);
        if sig == v2.signature_value() {
            Check::Replay
        } else {
            Check::BadSignature
        }
    }

    /// `msg` framed by `header` and signed (None when we do not sign).
    pub fn sign(&self, header: MavHeader, msg: &MavMessage) -> Option<MAVLinkV2MessageRaw> {
        let out = self.outgoing.as_ref()?;
        let mut raw = MAVLinkV2MessageRaw::new();
        raw.serialize_message_for_signing(header, msg);
        out.sign_message(&mut raw);
        self.note(raw.signature_timestamp());
        Some(raw)
    }

    fn note(&self, timestamp: u64) {
        let mut k = self.kept();
        k.newest = k.newest.max(timestamp);
    }

    /// Writes the newest timestamp when it changed and [`PERSIST_EVERY`]
    /// has passed (at once with `force`); Ok(false) when nothing was due.
    pub fn persist(&self, force: bool) -> Result<bool, SigningError> {
        let newest = {
            let k = self.kept();
            if k.newest == k.saved || (!force && k.saved_at.elapsed() < PERSIST_EVERY) {
                return Ok(false);
            }
            k.newest
        };
        self.store.save(newest)?;
        let mut k = self.kept();
        k.saved = k.saved.max(newest);
        k.saved_at = Instant::now();
        Ok(true)
    }

    /// The newest timestamp used or accepted so far.
    pub fn newest_timestamp(&self) -> u64 {
        self.kept().newest
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::ardupilotmega::{ATTITUDE_DATA, COMMAND_LONG_DATA};

    struct Dir(PathBuf);
    impl Dir {
        fn new(name: &str) -> Dir {
            let p =
                std::env::temp_dir().join(format!("uavdiag-signing-{name}-{}", std::process::id()));
            let _ = std::fs::remove_dir_all(&p);
            std::fs::create_dir_all(&p).unwrap();
            Dir(p)
        }
    }
    impl Drop for Dir {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }

    const KEY_HEX: &str = "000102030405060708090a0b0c0d0e0f101112131415161718191a1b1c1d1e1f";

    fn key() -> [u8; 32] {
        std::array::from_fn(|i| i as u8)
    }

    fn opts(dir: &Dir) -> SigningOptions {
        SigningOptions {
            key_file: dir.0.join("key"),
            timestamp_file: dir.0.join("ts"),
            sign_outgoing: true,
            accept_unsigned: false,
            accept_unsigned_telemetry: true,
            link_id: 3,
        }
    }

    fn gcs() -> MavHeader {
        MavHeader {
            system_id: 255,
            component_id: 190,
            sequence: 0,
        }
    }

    fn command() -> MavMessage {
        MavMessage::COMMAND_LONG(COMMAND_LONG_DATA::default())
    }

    /// A frame from a peer with `key`, signed by the crate at its clock.
    fn from_peer(peer: &SigningData, msg: &MavMessage) -> MAVLinkMessageRaw {
        let mut raw = MAVLinkV2MessageRaw::new();
        raw.serialize_message_for_signing(gcs(), msg);
        peer.sign_message(&mut raw);
        MAVLinkMessageRaw::V2(raw)
    }

    #[test]
    fn a_key_file_is_64_hex_digits() {
        assert_eq!(
            parse_key(format!("  {KEY_HEX}\n").as_bytes()).unwrap(),
            key()
        );
        assert_eq!(parse_key(KEY_HEX.to_uppercase().as_bytes()).unwrap(), key());
        let err = |b: &[u8]| parse_key(b).unwrap_err();
        assert_eq!(err(b"\n"), "it is empty");
        assert_eq!(err(b"abcd"), "4 hexadecimal digits, not 64");
        assert_eq!(err(&[0xff; 32]), "32 bytes that are not text");
        assert_eq!(
            err(format!("{}g", &KEY_HEX[..63]).as_bytes()),
            "'g' at character 64 is not a hexadecimal digit"
        );
    }

    #[test]
    fn key_file_errors_name_the_file() {
        let dir = Dir::new("keyerr");
        let path = dir.0.join("key");
        let e = load_key(&path).unwrap_err().to_string();
        assert!(
            e.starts_with(&format!(
                "link.signing.key_file {}: cannot read it:",
                path.display()
            )),
            "{e}"
        );
        std::fs::write(&path, "secret").unwrap();
        let e = load_key(&path).unwrap_err().to_string();
        assert!(
            e.contains("'s' at character 1 is not a hexadecimal digit"),
            "{e}"
        );
        assert!(e.contains(&path.display().to_string()), "{e}");
    }

    #[test]
    fn the_timestamp_survives_a_restart_and_never_goes_back() {
        let dir = Dir::new("ts");
        let store = TimestampStore::new(&dir.0.join("ts"));
        assert_eq!(store.load().unwrap(), None, "no file: first start");
        store.save(123_456).unwrap();
        assert_eq!(store.load().unwrap(), Some(123_456));
        let margin = PERSIST_EVERY.as_micros() as u64 / 10;
        // A clock behind the stored value (a board without RTC): after it.
        assert_eq!(start_timestamp(Some(1000), 5), 1000 + margin + 1);
        // A clock ahead: the clock.
        assert_eq!(start_timestamp(Some(1000), 10 * margin), 10 * margin);
        assert_eq!(start_timestamp(None, 77), 77);
        std::fs::write(store.path(), "12ab\n").unwrap();
        let e = store.load().unwrap_err().to_string();
        assert!(e.contains("'12ab' is not a whole number"), "{e}");
        std::fs::write(store.path(), format!("{}", 1u64 << 50)).unwrap();
        assert!(store.load().unwrap_err().to_string().contains("48 bits"));
        let e = TimestampStore::new(&dir.0.join("no/such/dir/ts"))
            .save(1)
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("link.signing.timestamp_file ") && e.contains("cannot write"),
            "{e}"
        );
    }

    #[test]
    fn signing_starts_after_a_stored_timestamp_ahead_of_the_clock() {
        let dir = Dir::new("open");
        let o = opts(&dir);
        std::fs::write(&o.key_file, KEY_HEX).unwrap();
        // Stored far ahead of now (the clock was reset).
        let ahead = timestamp_now() + 1_000_000_000;
        std::fs::write(&o.timestamp_file, format!("{ahead}\n")).unwrap();
        let s = Signing::open(&o).unwrap();
        let start = TimestampStore::new(&o.timestamp_file)
            .load()
            .unwrap()
            .unwrap();
        assert!(start > ahead, "the start is written back at once");
        let raw = s.sign(gcs(), &command()).unwrap();
        assert!(
            raw.signature_timestamp() >= start,
            "{} < {start}",
            raw.signature_timestamp()
        );
        assert_eq!(raw.signature_link_id(), 3);
        let second = s.sign(gcs(), &command()).unwrap();
        assert!(second.signature_timestamp() > raw.signature_timestamp());
        // What we sign, the crate verifies with the same key.
        let peer = SigningData::from_config(SigningConfig::new(key(), 0, false, false));
        assert!(peer.verify_signature(&raw));
        assert!(!s.persist(false).unwrap(), "not due yet");
        assert!(s.persist(true).unwrap());
        let saved = TimestampStore::new(&o.timestamp_file)
            .load()
            .unwrap()
            .unwrap();
        assert_eq!(saved, second.signature_timestamp());
        // A restart goes on from there.
        let again = Signing::open(&o).unwrap();
        let third = again.sign(gcs(), &command()).unwrap();
        assert!(third.signature_timestamp() > saved);
    }

    #[test]
    fn incoming_frames_are_told_apart() {
        let dir = Dir::new("check");
        let o = opts(&dir);
        let s = Signing::with_start(
            &o,
            key(),
            TimestampStore::new(&o.timestamp_file),
            timestamp_now(),
        );
        let peer = SigningData::from_config(SigningConfig::new(key(), 1, true, false));
        let first = from_peer(&peer, &command());
        assert_eq!(s.check(&first), Check::Valid);
        assert_eq!(s.check(&first), Check::Replay, "the same frame again");
        let second = from_peer(&peer, &command());
        assert_eq!(s.check(&second), Check::Valid);
        let stranger = SigningData::from_config(SigningConfig::new([7; 32], 1, true, false));
        assert_eq!(
            s.check(&from_peer(&stranger, &command())),
            Check::BadSignature
        );
        let mut plain = MAVLinkV2MessageRaw::new();
        plain.serialize_message(gcs(), &command());
        assert_eq!(s.check(&MAVLinkMessageRaw::V2(plain)), Check::Unsigned);
        // An altered payload breaks the signature.
        let MAVLinkMessageRaw::V2(mut tampered) = from_peer(&peer, &command()) else {
            unreachable!()
        };
        // (10: the payload's first byte, after the magic and the 9-byte header.)
        tampered.as_mut_slice()[10] ^= 0xff;
        assert_eq!(
            s.check(&MAVLinkMessageRaw::V2(tampered)),
            Check::BadSignature
        );
    }

    #[test]
    fn the_policy_lets_in_only_signed_commands() {
        let dir = Dir::new("policy");
        let o = opts(&dir);
        let att = MavMessage::ATTITUDE(ATTITUDE_DATA::default());
        assert_eq!(admit(&o, Check::Valid, false, &command()), Ok(()));
        assert_eq!(
            admit(&o, Check::Unsigned, false, &command()),
            Err(Refusal::Unsigned)
        );
        assert_eq!(
            admit(&o, Check::Unsigned, true, &command()),
            Err(Refusal::Unsigned),
            "not even from the autopilot"
        );
        assert_eq!(
            admit(&o, Check::Unsigned, true, &att),
            Ok(()),
            "the autopilot's telemetry"
        );
        assert_eq!(
            admit(&o, Check::Unsigned, false, &att),
            Err(Refusal::Unsigned),
            "telemetry from elsewhere"
        );
        assert_eq!(
            admit(&o, Check::BadSignature, true, &att),
            Err(Refusal::BadSignature)
        );
        assert_eq!(
            admit(&o, Check::Replay, false, &command()),
            Err(Refusal::Replay)
        );
        let strict = SigningOptions {
            accept_unsigned_telemetry: false,
            ..o.clone()
        };
        assert_eq!(
            admit(&strict, Check::Unsigned, true, &att),
            Err(Refusal::Unsigned)
        );
        let open = SigningOptions {
            accept_unsigned: true,
            ..o
        };
        assert_eq!(admit(&open, Check::Unsigned, false, &command()), Ok(()));
        assert_eq!(
            admit(&open, Check::Replay, false, &command()),
            Err(Refusal::Replay)
        );
    }
}
