//! The inference thread: a dedicated std thread owns the [`Engine`], so a
//! slow step never stalls the async link. One job at a time: a tick that
//! finds the thread still busy is skipped (the caller counts it) — the queue
//! never grows and the link is never blocked. The window buffer travels with
//! the job and comes back with the result, so steady state allocates nothing.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::mpsc as std_mpsc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use tokio::sync::mpsc;

use crate::diagnosis::diagnostician::InferRequest;
use crate::model::engine::{Engine, EngineInput};
use crate::model::Inference;
use crate::telemetry::window::Window;
use crate::variables::Sample;

struct Job {
    request: InferRequest,
    window: Vec<Sample>,
}

/// A finished inference.
#[derive(Debug)]
pub struct Finished {
    pub request: InferRequest,
    /// The inference, or why there is none (model error, panic in the model).
    pub result: Result<Inference, String>,
    /// Time spent in the engine.
    pub elapsed: Duration,
}

struct Done {
    finished: Finished,
    window: Vec<Sample>,
}

/// Handle on the inference thread.
pub struct InferenceWorker {
    jobs: Option<std_mpsc::SyncSender<Job>>,
    done: mpsc::Receiver<Done>,
    busy: bool,
    buffer: Vec<Sample>,
    thread: Option<JoinHandle<()>>,
}

impl InferenceWorker {
    /// Starts the thread; it owns `engine` until [`Self::stop`].
    pub fn start(engine: Engine) -> std::io::Result<InferenceWorker> {
        let window = engine.window();
        let (job_tx, job_rx) = std_mpsc::sync_channel::<Job>(1);
        let (done_tx, done_rx) = mpsc::channel::<Done>(1);
        let thread = std::thread::Builder::new()
            .name("uavdiag-infer".into())
            .spawn(move || serve(engine, job_rx, done_tx))?;
        Ok(InferenceWorker {
            jobs: Some(job_tx),
            done: done_rx,
            busy: false,
            buffer: Vec::with_capacity(window),
            thread: Some(thread),
        })
    }

    pub fn is_busy(&self) -> bool {
        self.busy
    }

    /// Hands the window to the thread unless it is busy; false means this
    /// tick's inference is skipped.
    pub fn try_submit(&mut self, request: InferRequest, window: &Window) -> bool {
        if self.busy {
            return false;
        }
        let Some(jobs) = &self.jobs else {
            return false;
        };
        let mut buf = std::mem::take(&mut self.buffer);
        window.copy_into(&mut buf);
        match jobs.try_send(Job {
            request,
            window: buf,
        }) {
            Ok(()) => {
                self.busy = true;
                true
            }
            Err(std_mpsc::TrySendError::Full(job) | std_mpsc::TrySendError::Disconnected(job)) => {
                self.buffer = job.window;
                false
            }
        }
    }

    /// The next finished inference (cancel-safe); None once the thread has
    /// ended, which only a stop or a dead thread does.
    pub async fn recv(&mut self) -> Option<Finished> {
        let done = self.done.recv().await?;
        self.busy = false;
        self.buffer = done.window;
        Some(done.finished)
    }

    /// Ends the thread after its current job and waits for it.
    pub fn stop(mut self) {
        self.jobs = None;
        self.done.close();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for InferenceWorker {
    fn drop(&mut self) {
        // Closing the job channel ends the thread; it is not joined here
        // (a drop must not block an async task).
        self.jobs = None;
    }
}

fn serve(mut engine: Engine, jobs: std_mpsc::Receiver<Job>, done: mpsc::Sender<Done>) {
    while let Ok(job) = jobs.recv() {
        let input = EngineInput {
            window: &job.window,
            run: job.request.run,
            index: job.request.index,
        };
        let t0 = Instant::now();
        // A panic inside the model must not take the daemon down: it becomes
        // an error for this tick, and a streaming engine, whose state it may
        // have left half-updated, starts over from the next window.
        let result = match catch_unwind(AssertUnwindSafe(|| engine.infer(&input))) {
            Ok(Ok(inf)) => Ok(inf),
            Ok(Err(e)) => Err(e.to_string()),
            Err(panic) => {
                engine.forget();
                Err(format!(
                    "the model panicked: {}",
                    panic
                        .downcast_ref::<String>()
                        .map(String::as_str)
                        .or_else(|| panic.downcast_ref::<&str>().copied())
                        .unwrap_or("(no message)")
                ))
            }
        };
        let elapsed = t0.elapsed();
        let finished = Finished {
            request: job.request,
            result,
            elapsed,
        };
        if done
            .blocking_send(Done {
                finished,
                window: job.window,
            })
            .is_err()
        {
            return;
        }
    }
}
