//! Child processes of a test: the Python with pymavlink, pipes read line by
//! line, bounded waits, and a guard that kills by PID on every path.

use std::io::{BufRead, BufReader, Read};
use std::path::PathBuf;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// A Python interpreter that can import pymavlink: $UAVDIAG_PYTHON (./test.sh
/// sets it to its venv), else `python3` if it has pymavlink.
pub fn python() -> PathBuf {
    let mut tried = Vec::new();
    let candidates = std::env::var_os("UAVDIAG_PYTHON")
        .map(PathBuf::from)
        .into_iter()
        .chain([PathBuf::from("python3")]);
    for py in candidates {
        let ok = Command::new(&py)
            .args(["-c", "import pymavlink.dialects.v20.ardupilotmega"])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
        if ok {
            return py;
        }
        tried.push(py.display().to_string());
    }
    panic!(
        "no Python with pymavlink (tried {tried:?}): run ./test.sh, which installs \
         tests/python/requirements.txt into .venv and sets UAVDIAG_PYTHON"
    );
}

/// Reads a child's pipe on a thread, line by line, into a channel.
pub fn lines(pipe: impl Read + Send + 'static) -> mpsc::Receiver<String> {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(pipe).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                return;
            }
        }
    });
    rx
}

/// Waits for `child` to exit, killing it after `timeout`.
pub fn wait(child: &mut Child, timeout: Duration, what: &str) -> ExitStatus {
    let t0 = Instant::now();
    loop {
        if let Some(s) = child.try_wait().unwrap() {
            return s;
        }
        if t0.elapsed() > timeout {
            let _ = child.kill();
            panic!("{what} did not finish within {timeout:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// A child killed (SIGKILL to its PID) and reaped when dropped, so a failed
/// assertion or a panic leaves no process behind.
pub struct Reaped {
    pub child: Child,
    pub what: &'static str,
}

impl Reaped {
    pub fn spawn(cmd: &mut Command, what: &'static str) -> Reaped {
        let child = cmd
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {what} ({cmd:?}): {e}"));
        Reaped { child, what }
    }

    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// SIGTERM, then waits at most `timeout` for the exit.
    pub fn terminate(&mut self, timeout: Duration) -> ExitStatus {
        let pid = self.child.id().to_string();
        let sent = Command::new("kill").args(["-TERM", &pid]).status();
        assert!(
            sent.is_ok_and(|s| s.success()),
            "kill -TERM {pid} ({})",
            self.what
        );
        wait(&mut self.child, timeout, self.what)
    }
}

impl Drop for Reaped {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// How an interop run ended: the peer's JSON summary (its last stdout
/// line), the daemon's log, and both outputs as one text for messages.
pub struct InteropEnd {
    pub summary: serde_json::Value,
    pub daemon_log: Vec<String>,
    pub context: String,
}

/// Ends an interop run: SIGTERM to the daemon, at most `daemon_wait` for it
/// to exit; panics, with both sides' output, unless the peer (`peer`, its
/// `stdout` and `stderr` lines) and the daemon exited cleanly and the peer
/// printed a JSON summary last.
pub fn end_interop(
    peer: ExitStatus,
    stdout: &[String],
    stderr: &[String],
    daemon: &mut Child,
    daemon_err: &mpsc::Receiver<String>,
    daemon_wait: Duration,
) -> InteropEnd {
    let killed = std::process::Command::new("kill")
        .args(["-TERM", &daemon.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let daemon_status = wait(daemon, daemon_wait, "uavdiag after SIGTERM");
    let daemon_log: Vec<String> = daemon_err.try_iter().collect();
    let context = format!(
        "peer stderr:\n{}\npeer stdout:\n{}\nuavdiag log:\n{}",
        stderr.join("\n"),
        stdout.join("\n"),
        daemon_log.join("\n")
    );
    assert!(
        peer.success(),
        "the pymavlink peer failed ({peer})\n{context}"
    );
    assert!(
        daemon_status.success(),
        "uavdiag exited with {daemon_status}\n{context}"
    );
    let summary = serde_json::from_str(stdout.last().expect("a summary"))
        .unwrap_or_else(|e| panic!("summary: {e}\n{context}"));
    InteropEnd {
        summary,
        daemon_log,
        context,
    }
}
