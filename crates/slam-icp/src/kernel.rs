//! Robust kernels (M-estimators) as iteratively-reweighted least-squares weights.

/// A robust kernel applied to the residual norm `r` (metres) with scale `c` (metres).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum RobustKernel {
    /// Plain least squares: weight 1.
    #[default]
    None,
    /// Huber: weight 1 for `r <= c`, `c / r` beyond.
    Huber(f64),
    /// Cauchy: weight `1 / (1 + (r/c)^2)`.
    Cauchy(f64),
    /// Geman-McClure: weight `(c^2 / (c^2 + r^2))^2`.
    GemanMcClure(f64),
    /// Tukey biweight: weight `(1 - (r/c)^2)^2` for `r <= c`, 0 beyond.
    Tukey(f64),
}

impl RobustKernel {
    /// IRLS weight for a squared residual norm `r2` (metres squared).
    #[inline]
    pub fn weight(&self, r2: f64) -> f64 {
        match *self {
            RobustKernel::None => 1.0,
            RobustKernel::Huber(c) => {
                if r2 <= c * c {
                    1.0
                } else {
                    c / r2.sqrt()
                }
            }
            RobustKernel::Cauchy(c) => 1.0 / (1.0 + r2 / (c * c)),
            RobustKernel::GemanMcClure(c) => {
                let c2 = c * c;
                let q = c2 / (c2 + r2);
                q * q
            }
            RobustKernel::Tukey(c) => {
                let c2 = c * c;
                if r2 >= c2 {
                    0.0
                } else {
                    let q = 1.0 - r2 / c2;
                    q * q
                }
            }
        }
    }

    /// This kernel's shape at scale `multiple` times the RMS of residual norms whose squares
    /// sum to `sum_sq` over `count` residuals; itself for `multiple <= 0`, no residuals, a zero
    /// spread or [`RobustKernel::None`].
    pub fn at_spread(self, multiple: f64, sum_sq: f64, count: usize) -> Self {
        if !(multiple > 0.0 && count > 0 && sum_sq > 0.0) {
            return self;
        }
        self.with_scale(multiple * (sum_sq / count as f64).sqrt())
    }

    /// This kernel's shape at scale `c` ([`RobustKernel::None`] stays itself).
    pub fn with_scale(self, c: f64) -> Self {
        match self {
            RobustKernel::None => RobustKernel::None,
            RobustKernel::Huber(_) => RobustKernel::Huber(c),
            RobustKernel::Cauchy(_) => RobustKernel::Cauchy(c),
            RobustKernel::GemanMcClure(_) => RobustKernel::GemanMcClure(c),
            RobustKernel::Tukey(_) => RobustKernel::Tukey(c),
        }
    }

    /// The scale parameter, if any.
    pub fn scale(&self) -> Option<f64> {
        match *self {
            RobustKernel::None => None,
            RobustKernel::Huber(c)
            | RobustKernel::Cauchy(c)
            | RobustKernel::GemanMcClure(c)
            | RobustKernel::Tukey(c) => Some(c),
        }
    }
}
