//! ArduPilot SITL as a child process: the real autopilot firmware built for
//! Linux (`../shared/sitl/arducopter`, or any `arducopter` SITL build), run
//! in a temporary directory of its own on an instance number of its own and
//! killed by PID when dropped.
//!
//! `-I N` moves every port by 10·N: SERIAL0 TCP 5760, SERIAL1 5762, SERIAL2
//! 5763, RC input UDP 5501. The instance is claimed with a lock file held
//! for the process's life (two runs on one machine never pick the same one)
//! and its ports are checked free first. They lie below the kernel's
//! ephemeral range, so the free ports other programs are given never
//! collide with them.

use std::fs::File;
use std::net::{TcpListener, UdpSocket};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use anyhow::{bail, Context};

/// Instances tried: ports up to 5763 + 10·200, far from the ephemeral range.
const INSTANCES: u16 = 200;
/// Wall seconds SITL may take to open SERIAL0.
const START_TIMEOUT: Duration = Duration::from_secs(30);
/// Where the vehicle starts (ArduPilot's test site, CMAC), as lat,lng,alt,yaw.
pub const HOME: &str = "-35.363261,149.165230,584,353";

/// The binary and the defaults file beside it (`copter.parm`, ArduPilot's
/// `Tools/autotest/default_params/copter.parm`). An error names what is
/// missing and where it looked.
pub fn locate(binary: &Path) -> anyhow::Result<(PathBuf, PathBuf)> {
    if !binary.is_file() {
        bail!(
            "no ArduPilot SITL binary at {} (an `arducopter` built with \
             `./waf configure --board sitl && ./waf copter`)",
            binary.display()
        );
    }
    // Absolute: SITL runs in a directory of its own.
    let binary = binary
        .canonicalize()
        .with_context(|| format!("resolving {}", binary.display()))?;
    let parm = binary.with_file_name("copter.parm");
    if !parm.is_file() {
        bail!(
            "no copter.parm beside the SITL binary ({}): copy ArduPilot's \
             Tools/autotest/default_params/copter.parm there",
            parm.display()
        );
    }
    Ok((binary, parm))
}

/// A running SITL.
pub struct Sitl {
    child: Child,
    dir: PathBuf,
    instance: u16,
    _lock: File,
}

impl Sitl {
    /// Starts `binary` at `speedup` with `extra` arguments (e.g.
    /// `--serial1 udpclient:…`) and waits until SERIAL0 listens. SITL starts
    /// its simulation when a client connects there.
    pub fn start(binary: &Path, speedup: f64, extra: &[String]) -> anyhow::Result<Sitl> {
        let (exe, parm) = locate(binary)?;
        let (instance, lock) = claim_instance()?;
        let dir = fresh_dir(instance)?;
        let log = File::create(dir.join("sitl.log")).context("creating sitl.log")?;
        let child = Command::new(&exe)
            .current_dir(&dir)
            .args(["--model", "quad", "--speedup", &speedup.to_string()])
            .arg("--defaults")
            .arg(&parm)
            .args(["-I", &instance.to_string(), "--home", HOME, "-w"])
            .args(extra)
            .stdin(Stdio::null())
            .stdout(log.try_clone()?)
            .stderr(log)
            .spawn()
            .with_context(|| format!("starting {}", exe.display()))?;
        let mut sitl = Sitl {
            child,
            dir,
            instance,
            _lock: lock,
        };
        sitl.wait_listening()?;
        Ok(sitl)
    }

    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    pub fn instance(&self) -> u16 {
        self.instance
    }

    /// Its working directory (eeprom.bin, logs/, sitl.log).
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    pub fn serial0_port(&self) -> u16 {
        5760 + 10 * self.instance
    }

    pub fn serial2_port(&self) -> u16 {
        5763 + 10 * self.instance
    }

    /// Everything SITL printed so far.
    pub fn log(&self) -> String {
        std::fs::read_to_string(self.dir.join("sitl.log")).unwrap_or_default()
    }

    /// Whether it is still running.
    pub fn running(&mut self) -> bool {
        matches!(self.child.try_wait(), Ok(None))
    }

    fn wait_listening(&mut self) -> anyhow::Result<()> {
        let t0 = Instant::now();
        loop {
            if self.log().contains("Waiting for connection") {
                return Ok(());
            }
            if let Ok(Some(status)) = self.child.try_wait() {
                bail!("SITL exited at start ({status}):\n{}", self.log());
            }
            if t0.elapsed() > START_TIMEOUT {
                bail!(
                    "SITL did not open SERIAL0 within {START_TIMEOUT:?}:\n{}",
                    self.log()
                );
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}

impl Drop for Sitl {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

fn fresh_dir(instance: u16) -> anyhow::Result<PathBuf> {
    static N: AtomicU64 = AtomicU64::new(0);
    let dir = std::env::temp_dir().join(format!(
        "uavdiag-sitl-{instance}-{}-{}",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    ));
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    Ok(dir)
}

/// An instance whose lock file this process holds and whose ports are free.
fn claim_instance() -> anyhow::Result<(u16, File)> {
    let first = (std::process::id() % u32::from(INSTANCES)) as u16;
    for k in 0..INSTANCES {
        let i = 1 + (first + k) % INSTANCES;
        let path = std::env::temp_dir().join(format!("uavdiag-sitl-instance-{i}.lock"));
        let Ok(file) = File::create(&path) else {
            continue;
        };
        if file.try_lock().is_err() || !ports_free(i) {
            continue;
        }
        return Ok((i, file));
    }
    bail!("no free SITL instance among 1..={INSTANCES}")
}

fn ports_free(i: u16) -> bool {
    let o = 10 * i;
    [5760, 5762, 5763]
        .iter()
        .all(|p| TcpListener::bind(("0.0.0.0", p + o)).is_ok())
        && UdpSocket::bind(("0.0.0.0", 5501 + o)).is_ok()
}
