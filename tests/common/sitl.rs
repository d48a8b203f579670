//! ArduPilot Copter SITL, the real autopilot firmware
//! (`../shared/sitl/arducopter` beside the project, or $UAVDIAG_SITL), run
//! in a temporary directory of its own on an instance number of its own and
//! killed by PID when dropped.
//!
//! `-I N` moves every port by 10·N: SERIAL0 TCP 5760, SERIAL1 5762, SERIAL2
//! 5763, RC input UDP 5501. The instance is claimed with a lock file held
//! for the guard's life (two test processes never pick the same one) and
//! its ports are checked free first. They lie below the kernel's ephemeral
//! range, so the free ports other tests ask for never collide with them.

use std::fs::File;
use std::net::{TcpListener, UdpSocket};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use super::child::Reaped;
use super::tempdir::TempDir;

/// Instances tried: ports up to 5763 + 10·200, far from the ephemeral range.
const INSTANCES: u16 = 200;
/// Wall seconds SITL may take to open SERIAL0.
const START_TIMEOUT: Duration = Duration::from_secs(30);
/// Where the vehicle starts (ArduPilot's test site, CMAC), as lat,lng,alt,yaw.
const HOME: &str = "-35.363261,149.165230,584,353";

/// The SITL binary and its defaults file (`copter.parm` beside it). Panics,
/// saying where it looked, when either is missing: the test must not pass
/// without an autopilot.
pub fn binary() -> (PathBuf, PathBuf) {
    let exe = match std::env::var_os("UAVDIAG_SITL") {
        Some(p) => PathBuf::from(p),
        None => Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/sitl/arducopter"),
    };
    assert!(
        exe.is_file(),
        "no ArduPilot SITL binary at {} (set UAVDIAG_SITL to an arducopter SITL build; \
         ../shared/sitl/README.md says how it was built)",
        exe.display()
    );
    let parm = exe.with_file_name("copter.parm");
    assert!(
        parm.is_file(),
        "no copter.parm beside the SITL binary ({}): copy ArduPilot's \
         Tools/autotest/default_params/copter.parm there",
        parm.display()
    );
    (exe, parm)
}

/// A running SITL.
pub struct Sitl {
    // Field order is drop order: the process dies before its directory goes.
    process: Reaped,
    pub dir: TempDir,
    pub instance: u16,
    _lock: File,
}

impl Sitl {
    /// Starts SITL at `speedup` with `extra` arguments (e.g. `--serial1 …`)
    /// and waits until SERIAL0 listens. It starts its simulation when a
    /// client connects there.
    pub fn start(speedup: f64, extra: &[String]) -> Sitl {
        let (exe, parm) = binary();
        let (instance, lock) = claim_instance();
        let dir = TempDir::new(&format!("sitl-{instance}"));
        let log = File::create(dir.file("sitl.log")).unwrap();
        let mut cmd = Command::new(&exe);
        cmd.current_dir(&dir.0)
            .args(["--model", "quad", "--speedup", &speedup.to_string()])
            .arg("--defaults")
            .arg(&parm)
            .args(["-I", &instance.to_string(), "--home", HOME, "-w"])
            .args(extra)
            .stdin(Stdio::null())
            .stdout(log.try_clone().unwrap())
            .stderr(log);
        let process = Reaped::spawn(&mut cmd, "ArduPilot SITL");
        let mut sitl = Sitl {
            process,
            dir,
            instance,
            _lock: lock,
        };
        sitl.wait_listening();
        sitl
    }

    pub fn pid(&self) -> u32 {
        self.process.pid()
    }

    pub fn serial0_port(&self) -> u16 {
        5760 + 10 * self.instance
    }

    pub fn serial2_port(&self) -> u16 {
        5763 + 10 * self.instance
    }

    /// Everything SITL printed so far.
    pub fn log(&self) -> String {
        std::fs::read_to_string(self.dir.file("sitl.log")).unwrap_or_default()
    }

    fn wait_listening(&mut self) {
        let t0 = Instant::now();
        loop {
            if self.log().contains("Waiting for connection") {
                return;
            }
            if let Ok(Some(status)) = self.process.child.try_wait() {
                panic!("SITL exited at start ({status}):\n{}", self.log());
            }
            assert!(
                t0.elapsed() < START_TIMEOUT,
                "SITL did not open SERIAL0 within {START_TIMEOUT:?}:\n{}",
                self.log()
            );
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}

/// An instance whose lock file this process holds and whose ports are free.
fn claim_instance() -> (u16, File) {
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
        return (i, file);
    }
    panic!("no free SITL instance among 1..={INSTANCES}");
}

fn ports_free(i: u16) -> bool {
    let o = 10 * i;
    [5760, 5762, 5763]
        .iter()
        .all(|p| TcpListener::bind(("0.0.0.0", p + o)).is_ok())
        && UdpSocket::bind(("0.0.0.0", 5501 + o)).is_ok()
}
