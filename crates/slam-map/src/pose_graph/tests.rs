//! Pose graph tests: a drifting loop closed by one accurate loop edge.

use nalgebra::{Isometry3, Matrix6, Translation3, UnitQuaternion, Vector6};

use super::*;

/// Deterministic noise in [-1, 1] (xorshift).
struct Noise(u64);

impl Noise {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }
}

/// Camera poses on a circle of radius 5 m in the x-z plane, looking along the tangent.
fn circle(n: usize) -> Vec<Isometry3<f64>> {
    (0..n)
        .map(|k| {
            let a = k as f64 / n as f64 * std::f64::consts::TAU;
            Isometry3::from_parts(
                Translation3::new(5.0 * a.cos(), 0.2 * (2.0 * a).sin(), 5.0 * a.sin()),
                UnitQuaternion::from_euler_angles(0.0, -a, 0.0),
            )
        })
        .collect()
}

fn mean_position_error(a: &[Isometry3<f64>], b: &[Isometry3<f64>]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x.translation.vector - y.translation.vector).norm()).sum::<f64>() / a.len() as f64
}

/// Odometry from gt with noise and a systematic yaw + scale bias; nodes initialised by chaining.
fn drifting_loop(n: usize) -> (Vec<Isometry3<f64>>, PoseGraph) {
    let gt = circle(n);
    let mut noise = Noise(0x9E37_79B9_7F4A_7C15);
    let info = Matrix6::from_diagonal(&Vector6::new(1e4, 1e4, 1e4, 1e5, 1e5, 1e5));
    let mut graph = PoseGraph::new();
    graph.add_node(gt[0]);
    let mut chained = gt[0];
    for k in 1..n {
        let true_rel = gt[k - 1].inv_mul(&gt[k]);
        let bias = se3::exp(&Vector6::new(0.0, 0.0, 0.0, 0.0, 0.02, 0.0));
        let jitter = se3::exp(&Vector6::from_fn(|_, _| 0.005 * noise.next()));
        let mut measured = true_rel * bias * jitter;
        measured.translation.vector *= 1.03;
        chained *= measured;
        graph.add_node(chained);
        graph.add_edge(k - 1, k, measured, info).unwrap();
    }
    // Accurate loop closure last -> first.
    graph.add_edge(n - 1, 0, gt[n - 1].inv_mul(&gt[0]), info).unwrap();
    (gt, graph)
}

#[test]
fn loop_closure_removes_drift() {
    let (gt, mut graph) = drifting_loop(24);
    let before = mean_position_error(graph.nodes(), &gt);
    let report = graph.optimize(&PoseGraphSettings::default()).unwrap();
    let after = mean_position_error(graph.nodes(), &gt);
    assert!(before > 1.0, "the test needs visible drift, got {before}");
    // The 3 % scale bias of every odometry edge cannot be fully undone by one closure.
    assert!(after < before / 5.0, "before {before} m, after {after} m, {report:?}");
    assert!(report.final_cost < report.initial_cost / 100.0);
    // The fixed first node did not move.
    assert_eq!(graph.nodes()[0], gt[0]);
}

#[test]
fn weak_wrong_loop_edge_does_not_wreck_the_graph() {
    let (gt, graph) = drifting_loop(24);
    let mut good = graph.clone();
    good.optimize(&PoseGraphSettings::default()).unwrap();
    let good_err = mean_position_error(good.nodes(), &gt);
    let mut bad = graph.clone();
    // A false closure claiming nodes 6 and 18 (10 m apart) coincide, with small information.
    bad.add_edge(6, 18, Isometry3::identity(), Matrix6::identity() * 0.01).unwrap();
    bad.optimize(&PoseGraphSettings::default()).unwrap();
    let bad_err = mean_position_error(bad.nodes(), &gt);
    assert!(bad_err < good_err + 0.05, "good {good_err}, with wrong edge {bad_err}");
    // Even a strong wrong edge is contained by the Huber kernel.
    let mut strong = graph.clone();
    strong.add_edge(6, 18, Isometry3::identity(), Matrix6::identity() * 1e3).unwrap();
    let settings = PoseGraphSettings { huber_delta: Some(3.0), max_iterations: 200, ..Default::default() };
    strong.optimize(&settings).unwrap();
    let strong_err = mean_position_error(strong.nodes(), &gt);
    let before = mean_position_error(graph.nodes(), &gt);
    assert!(strong_err < before / 2.0, "before {before}, strong wrong edge with Huber {strong_err}");
}

#[test]
fn consistent_graph_stays_put_and_bad_input_is_rejected() {
    let gt = circle(8);
    let mut g = PoseGraph::new();
    for p in &gt {
        g.add_node(*p);
    }
    for k in 1..8 {
        g.add_edge(k - 1, k, gt[k - 1].inv_mul(&gt[k]), Matrix6::identity()).unwrap();
    }
    let r = g.optimize(&PoseGraphSettings::default()).unwrap();
    assert!(r.final_cost < 1e-20 && mean_position_error(g.nodes(), &gt) < 1e-12);
    assert!(matches!(g.add_edge(0, 9, Isometry3::identity(), Matrix6::identity()), Err(Error::IndexOutOfRange { .. })));
    assert!(g.add_edge(1, 1, Isometry3::identity(), Matrix6::identity()).is_err());
    assert!(g.add_edge(0, 1, Isometry3::identity(), Matrix6::identity() * f64::NAN).is_err());
    assert!(g.set_fixed(20, true).is_err());
}
