//! MAVLink message → ticks: the extractor and the resampler joined, driven
//! one message at a time. The daemon runs it on the live link; the batch
//! import runs it over a whole log, so both make samples the same way.
//!
//! ```
//! use uavdiag::telemetry::{pipeline::Pipeline, window::Window};
//! # use uavdiag::telemetry::{extract::ExtractConfig, resample::ResampleConfig};
//! # let messages: Vec<(mavlink::MavHeader, mavlink::dialects::ardupilotmega::MavMessage)> = vec![];
//! let mut pipeline = Pipeline::new(ExtractConfig::default(), ResampleConfig::default()).unwrap();
//! let mut window = Window::default();
//! for (header, msg) in &messages {
//!     pipeline.push(header, msg);
//!     while let Some(tick) = pipeline.poll() {
//!         if window.push_tick(&tick) {
//!             // 100 consecutive valid samples: run the model on `window`.
//!         }
//!     }
//! }
//! ```

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::MavHeader;

use super::extract::{ExtractConfig, Extractor};
use super::observation::Observation;
use super::resample::{Group, ResampleConfig, ResampleConfigError, Resampler, Tick};

#[derive(Debug, Clone)]
pub struct Pipeline {
    extractor: Extractor,
    resampler: Resampler,
    /// Reused between messages: no allocation per message.
    scratch: Vec<Observation>,
}

impl Pipeline {
    pub fn new(
        extract: ExtractConfig,
        resample: ResampleConfig,
    ) -> Result<Self, ResampleConfigError> {
        Ok(Self {
            extractor: Extractor::new(extract),
            resampler: Resampler::new(resample)?,
            scratch: Vec::with_capacity(4),
        })
    }

    /// Take one message; then [`Self::poll`] for the ticks it completed.
    pub fn push(&mut self, header: &MavHeader, msg: &MavMessage) {
        self.push_observed(header, msg, &mut |_| {});
    }

    /// [`Self::push`], showing `seen` each observation the message gave
    /// before the resampler takes it (the import measures their timing).
    pub fn push_observed(
        &mut self,
        header: &MavHeader,
        msg: &MavMessage,
        seen: &mut dyn FnMut(&Observation),
    ) {
        let before = self.extractor.stats().imu_source;
        self.extractor.push(header, msg, &mut self.scratch);
        // `auto` went over to another IMU (not its first choice): its
        // readings start afresh, before this message's are taken.
        let now = self.extractor.stats().imu_source;
        if before.is_some() && now != before {
            self.resampler.sensor_changed(Group::Gyro);
            self.resampler.sensor_changed(Group::Accel);
        }
        for obs in self.scratch.drain(..) {
            seen(&obs);
            self.resampler.push(obs);
        }
    }

    pub fn poll(&mut self) -> Option<Tick> {
        self.resampler.poll()
    }

    pub fn extractor(&self) -> &Extractor {
        &self.extractor
    }

    pub fn resampler(&self) -> &Resampler {
        &self.resampler
    }
}
