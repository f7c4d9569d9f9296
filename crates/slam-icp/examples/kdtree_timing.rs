//! Times kd-tree build and 1-NN queries on a synthetic 60k-point surface (ordering variants).

use nalgebra::Point3;
use slam_icp::KdTree3;
use std::time::Instant;

fn main() {
    let n_side = 245usize;
    let mut pts = Vec::new();
    let mut state = 12345u64;
    let mut rnd = || {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((state >> 33) as f32) / (1u64 << 31) as f32
    };
    for i in 0..n_side {
        for j in 0..n_side {
            let x = (i as f32 + rnd()) * 0.2;
            let y = (j as f32 + rnd()) * 0.2;
            pts.push(Point3::new(x, y, (x * 0.3).sin() * 2.0 + (y * 0.2).cos()));
        }
    }
    // Shuffle (a voxel grid's output order is hash order).
    for i in (1..pts.len()).rev() {
        let j = (rnd() * i as f32) as usize;
        pts.swap(i, j);
    }
    let queries: Vec<[f32; 3]> = pts.iter().map(|p| [p.x + 0.03, p.y - 0.02, p.z + 0.01]).collect();
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap_or_else(|e| panic!("{e}"));
    pool.install(|| {
        for round in 0..3 {
            let t0 = Instant::now();
            let tree = KdTree3::build(&pts).unwrap_or_else(|e| panic!("{e}"));
            let build = t0.elapsed().as_secs_f64() * 1e3;
            let t1 = Instant::now();
            let mut acc = 0.0f32;
            for q in &queries {
                acc += tree.nearest(q).1;
            }
            let query = t1.elapsed().as_secs_f64() * 1e3;
            let mut scratch = tree.scratch();
            let t3 = Instant::now();
            for q in &queries {
                acc += tree.nearest_with(q, &mut scratch).1;
            }
            let with_scratch = t3.elapsed().as_secs_f64() * 1e3;
            let mut sorted = queries.clone();
            sorted.sort_by_key(|q| ((q[0] / 0.5) as i64, (q[1] / 0.5) as i64));
            let t4 = Instant::now();
            for q in &sorted {
                acc += tree.nearest(q).1;
            }
            let grid_sorted = t4.elapsed().as_secs_f64() * 1e3;
            println!("scratch {with_scratch:.2} ms, grid-sorted queries {grid_sorted:.2} ms");
            let t2 = Instant::now();
            for q in &queries {
                acc += tree.nearest_approx(q).1;
            }
            let approx = t2.elapsed().as_secs_f64() * 1e3;
            println!("round {round}: build {build:.2} ms, exact 1-NN {query:.2} ms, approx {approx:.2} ms ({acc})");
        }
    });
}
