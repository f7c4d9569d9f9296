//! Adaptive maximum correspondence distance from the model deviation of recent registrations.
//!
//! An odometry pipeline predicts each new pose with a motion model; the registration then
//! corrects the prediction by a *model deviation*. Over recent frames, the root mean square
//! of those deviations (converted to a point displacement at the sensor's maximum range)
//! is a good estimate `sigma` of how far points move unexpectedly; correspondences farther
//! than `3 sigma` are very likely wrong.

use nalgebra::Isometry3;

/// Running estimate of the correspondence threshold.
#[derive(Debug, Clone, PartialEq)]
pub struct AdaptiveThreshold {
    /// Threshold used before any informative deviation was observed, metres.
    pub initial_threshold_m: f64,
    /// Deviations of frames that moved less than this are ignored, metres.
    pub min_motion_m: f64,
    /// Maximum sensor range used to turn a rotation into a displacement, metres.
    pub max_range_m: f64,
    sum_squared_m2: f64,
    samples: usize,
}

impl AdaptiveThreshold {
    /// A new estimator (typical values: 2.0 m initial, 0.1 m minimum motion, 100 m range).
    pub fn new(initial_threshold_m: f64, min_motion_m: f64, max_range_m: f64) -> Self {
        Self { initial_threshold_m, min_motion_m, max_range_m, sum_squared_m2: 0.0, samples: 0 }
    }

    /// Displacement bound (metres) of a point at `max_range_m` under the transform `delta`.
    pub fn deviation_m(&self, delta: &Isometry3<f64>) -> f64 {
        let angle = delta.rotation.angle();
        2.0 * self.max_range_m * (angle / 2.0).sin() + delta.translation.vector.norm()
    }

    /// Records one registration: `model_deviation` is `prediction^-1 * estimate`, and
    /// `motion` is the frame-to-frame motion (used to skip frames that barely moved).
    pub fn update(&mut self, model_deviation: &Isometry3<f64>, motion: &Isometry3<f64>) {
        if motion.translation.vector.norm() < self.min_motion_m {
            return;
        }
        let d = self.deviation_m(model_deviation);
        self.sum_squared_m2 += d * d;
        self.samples += 1;
    }

    /// Current deviation estimate `sigma`, metres (the initial threshold until samples exist).
    pub fn sigma_m(&self) -> f64 {
        if self.samples == 0 { self.initial_threshold_m } else { (self.sum_squared_m2 / self.samples as f64).sqrt() }
    }

    /// The maximum correspondence distance to use for the next registration: `3 sigma`.
    pub fn max_correspondence_m(&self) -> f64 {
        3.0 * self.sigma_m()
    }

    /// Number of informative deviations recorded.
    pub fn samples(&self) -> usize {
        self.samples
    }
}
