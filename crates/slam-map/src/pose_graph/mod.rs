//! Keyframe pose graph optimised by Levenberg-Marquardt on SE(3).
//!
//! Nodes are camera-to-world poses `T_world_i`; an edge stores the measured relative pose
//! `T_i_j = T_world_i^-1 T_world_j` (e.g. from ICP) with a 6x6 information matrix ordered
//! `tx, ty, tz, rx, ry, rz` (translation first, see [`crate::se3`]). Node 0 (or any node
//! marked fixed) is held constant. The normal equations are assembled dense, which suits the
//! keyframe graphs of a session (up to a few hundred nodes).

use nalgebra::{DMatrix, DVector, Isometry3, Matrix6, Vector6};
use serde::Serialize;

use crate::error::{Error, Result};
use crate::se3;

/// A relative-pose constraint between two nodes.
#[allow(non_snake_case)]
#[derive(Debug, Clone, PartialEq)]
pub struct PoseEdge {
    /// Index of node i.
    pub from: usize,
    /// Index of node j.
    pub to: usize,
    /// Measured `T_i_j` (pose of j in the frame of i).
    pub T_from_to: Isometry3<f64>,
    /// Information (inverse covariance) of the measurement, `tx, ty, tz, rx, ry, rz` order.
    pub information: Matrix6<f64>,
}

/// Levenberg-Marquardt settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PoseGraphSettings {
    /// Maximum number of accepted or rejected LM iterations.
    pub max_iterations: usize,
    /// Stop when the relative cost decrease of an accepted step falls below this.
    pub relative_cost_tolerance: f64,
    /// Stop when the largest update component (m or rad) falls below this.
    pub step_tolerance: f64,
    /// Initial damping, relative to the mean diagonal of the normal matrix.
    pub initial_lambda: f64,
    /// Huber threshold on the whitened residual norm `sqrt(e^T Omega e)`; `None` = plain
    /// least squares. Limits the pull of wrong loop closures.
    pub huber_delta: Option<f64>,
}

impl Default for PoseGraphSettings {
    fn default() -> Self {
        Self {
            max_iterations: 50,
            relative_cost_tolerance: 1e-10,
            step_tolerance: 1e-10,
            initial_lambda: 1e-5,
            huber_delta: None,
        }
    }
}

/// What an optimisation did.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct OptimizationReport {
    /// LM iterations run (accepted and rejected).
    pub iterations: usize,
    /// Cost `sum rho(e^T Omega e)` before, in whitened units.
    pub initial_cost: f64,
    /// Cost after.
    pub final_cost: f64,
    /// Whether a tolerance was met (rather than the iteration limit).
    pub converged: bool,
}

/// A pose graph of keyframes.
#[derive(Debug, Clone, Default)]
pub struct PoseGraph {
    nodes: Vec<Isometry3<f64>>,
    fixed: Vec<bool>,
    edges: Vec<PoseEdge>,
}

/// Residual `log(Z^-1 T_i^-1 T_j)` of one edge.
fn residual(edge: &PoseEdge, t_i: &Isometry3<f64>, t_j: &Isometry3<f64>) -> Vector6<f64> {
    se3::log(&edge.T_from_to.inv_mul(&t_i.inv_mul(t_j)))
}

/// Huber weight of a whitened residual norm.
fn robust_weight(chi2: f64, delta: Option<f64>) -> (f64, f64) {
    match delta {
        Some(d) if chi2 > d * d => {
            let r = chi2.sqrt();
            (d / r, 2.0 * d * r - d * d)
        }
        _ => (1.0, chi2),
    }
}

impl PoseGraph {
    /// An empty graph.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds a node (camera-to-world initial guess) and returns its index. Node 0 is fixed.
    #[allow(non_snake_case)]
    pub fn add_node(&mut self, T_world_node: Isometry3<f64>) -> usize {
        self.fixed.push(self.nodes.is_empty());
        self.nodes.push(T_world_node);
        self.nodes.len() - 1
    }

    /// Holds a node constant (or frees it) during optimisation.
    pub fn set_fixed(&mut self, node: usize, fixed: bool) -> Result<()> {
        let len = self.nodes.len();
        let slot =
            self.fixed.get_mut(node).ok_or(Error::IndexOutOfRange { what: "pose graph nodes", index: node, len })?;
        *slot = fixed;
        Ok(())
    }

    /// Adds the constraint `T_from_to` between existing nodes; the information matrix must be
    /// finite, symmetric and positive semi-definite (checked loosely: finite with a
    /// non-negative diagonal).
    #[allow(non_snake_case)]
    pub fn add_edge(
        &mut self,
        from: usize,
        to: usize,
        T_from_to: Isometry3<f64>,
        information: Matrix6<f64>,
    ) -> Result<()> {
        let len = self.nodes.len();
        for index in [from, to] {
            if index >= len {
                return Err(Error::IndexOutOfRange { what: "pose graph nodes", index, len });
            }
        }
        if from == to {
            return Err(Error::degenerate("pose graph edge", format!("edge {from} -> {to} connects a node to itself")));
        }
        if !information.iter().all(|v| v.is_finite()) || (0..6).any(|k| information[(k, k)] < 0.0) {
            return Err(Error::degenerate(
                "pose graph edge",
                format!("information of edge {from} -> {to} must be finite with a non-negative diagonal"),
            ));
        }
        let finite = T_from_to.translation.vector.iter().chain(T_from_to.rotation.coords.iter()).all(|v| v.is_finite());
        if !finite {
            return Err(Error::NonFinite { what: "pose graph edge measurement", index: self.edges.len() });
        }
        let information = (information + information.transpose()) * 0.5;
        self.edges.push(PoseEdge { from, to, T_from_to, information });
        Ok(())
    }

    /// The current node poses (camera-to-world).
    pub fn nodes(&self) -> &[Isometry3<f64>] {
        &self.nodes
    }

    /// The edges.
    pub fn edges(&self) -> &[PoseEdge] {
        &self.edges
    }

    /// Total robust cost of the current poses.
    pub fn cost(&self, huber_delta: Option<f64>) -> f64 {
        self.cost_of(&self.nodes, huber_delta)
    }

    fn cost_of(&self, nodes: &[Isometry3<f64>], huber_delta: Option<f64>) -> f64 {
        self.edges
            .iter()
            .map(|e| {
                let r = residual(e, &nodes[e.from], &nodes[e.to]);
                robust_weight((r.transpose() * e.information * r)[0].max(0.0), huber_delta).1
            })
            .sum()
    }

    /// Optimises the free nodes in place by Levenberg-Marquardt with right-multiplied SE(3)
    /// updates `T <- T exp(delta)`.
    pub fn optimize(&mut self, settings: &PoseGraphSettings) -> Result<OptimizationReport> {
        // Map each free node to its block of the state vector.
        let mut block = vec![usize::MAX; self.nodes.len()];
        let mut free = 0;
        for (k, fixed) in self.fixed.iter().enumerate() {
            if !fixed {
                block[k] = free;
                free += 1;
            }
        }
        let initial_cost = self.cost(settings.huber_delta);
        let mut report = OptimizationReport { iterations: 0, initial_cost, final_cost: initial_cost, converged: false };
        if free == 0 || self.edges.is_empty() {
            report.converged = true;
            return Ok(report);
        }
        let dim = 6 * free;
        let mut h = DMatrix::<f64>::zeros(dim, dim);
        let mut b = DVector::<f64>::zeros(dim);
        let mut cost = initial_cost;
        let mut lambda = -1.0;
        while report.iterations < settings.max_iterations {
            h.fill(0.0);
            b.fill(0.0);
            for e in &self.edges {
                let (t_i, t_j) = (&self.nodes[e.from], &self.nodes[e.to]);
                let r = residual(e, t_i, t_j);
                let chi2 = (r.transpose() * e.information * r)[0].max(0.0);
                let (w, _) = robust_weight(chi2, settings.huber_delta);
                let omega = e.information * w;
                let jr_inv = se3::right_jacobian_inv_approx(&r);
                let j_j = jr_inv;
                let j_i = -jr_inv * se3::adjoint(&t_j.inv_mul(t_i));
                let (bi, bj) = (block[e.from], block[e.to]);
                let jt_o_i = j_i.transpose() * omega;
                let jt_o_j = j_j.transpose() * omega;
                if bi != usize::MAX {
                    let mut hb = h.fixed_view_mut::<6, 6>(6 * bi, 6 * bi);
                    hb += jt_o_i * j_i;
                    let mut bb = b.fixed_rows_mut::<6>(6 * bi);
                    bb -= jt_o_i * r;
                }
                if bj != usize::MAX {
                    let mut hb = h.fixed_view_mut::<6, 6>(6 * bj, 6 * bj);
                    hb += jt_o_j * j_j;
                    let mut bb = b.fixed_rows_mut::<6>(6 * bj);
                    bb -= jt_o_j * r;
                }
                if bi != usize::MAX && bj != usize::MAX {
                    let cross = jt_o_i * j_j;
                    let mut hij = h.fixed_view_mut::<6, 6>(6 * bi, 6 * bj);
                    hij += cross;
                    let mut hji = h.fixed_view_mut::<6, 6>(6 * bj, 6 * bi);
                    hji += cross.transpose();
                }
            }
            if lambda < 0.0 {
                let mean_diag = (0..dim).map(|k| h[(k, k)]).sum::<f64>() / dim as f64;
                lambda = settings.initial_lambda * mean_diag.max(1e-12);
            }
            // Inner loop: raise damping until a step lowers the cost.
            let mut accepted = false;
            while report.iterations < settings.max_iterations {
                report.iterations += 1;
                let mut damped = h.clone();
                for k in 0..dim {
                    damped[(k, k)] += lambda * (1.0 + h[(k, k)]);
                }
                let Some(chol) = damped.cholesky() else {
                    lambda *= 10.0;
                    continue;
                };
                let delta = chol.solve(&b);
                let mut trial = self.nodes.clone();
                for (k, node) in trial.iter_mut().enumerate() {
                    if block[k] != usize::MAX {
                        let d = delta.fixed_rows::<6>(6 * block[k]).into_owned();
                        *node *= se3::exp(&d);
                    }
                }
                let trial_cost = self.cost_of(&trial, settings.huber_delta);
                if trial_cost.is_finite() && trial_cost <= cost {
                    let decrease = (cost - trial_cost) / cost.max(f64::MIN_POSITIVE);
                    self.nodes = trial;
                    cost = trial_cost;
                    lambda = (lambda / 10.0).max(1e-15);
                    accepted = true;
                    if decrease < settings.relative_cost_tolerance || delta.amax() < settings.step_tolerance {
                        report.converged = true;
                    }
                    break;
                }
                lambda *= 10.0;
                if lambda > 1e12 {
                    report.converged = true; // no descent direction left: at a minimum
                    break;
                }
            }
            if report.converged || !accepted {
                break;
            }
        }
        if !cost.is_finite() {
            return Err(Error::Solver {
                what: "pose graph",
                message: "cost became non-finite; check information matrices".into(),
            });
        }
        report.final_cost = cost;
        Ok(report)
    }
}

#[cfg(test)]
mod tests;
