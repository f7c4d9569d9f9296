#!/usr/bin/env python3
"""Registration speed and accuracy of slam-icp against peer libraries on the same files.

Runs (1 and 2 threads) the peers' whole registration call (downsampling, normals or
covariances, kd-tree, ICP) and ours (crates/slam-icp/examples/register_bench.rs, built in
release mode), then prints one table, and a convergence-basin table on the bunny pair.
Cases: the Velodyne pair (0.25 and 0.1 m voxels), the bunny, and consecutive clouds made by our own
disparity + cloud stages from a KITTI pair and a slam-sim lateral pair (ground-truth relative poses).
Each cell reports the median over the passes and, as "fastest", each library's fastest call over all
passes (this shared machine only ever adds time, so that ratio holds still when load comes in bursts).
Open3D (0.20, TBB) runs its registration on every core it may use and has no thread setting, so its
calls run in a child process that holds itself to 1 or 2 cores by its CPU affinity before it imports
anything; the child measures the cores its calls used (CPU time / wall time) and the table prints that.
Then accuracy with the downsampling taken out: small_gicp's voxel-grid sizes on 1 and 2 threads, both libraries on
the same downsampled clouds at the benchmark's criteria and run to convergence (where converged point-to-point poses
differ, each library restarted at the other's pose and the objective at each), and the Velodyne pair turned into
`--frames` random world frames (point-to-plane objectives that depend on the frame show it there).
Usage: python3 benches/icp_peers.py [--data DIR] [--repeat 5] [--rounds 3] [--basin 100] [--frames 20]
       [--only kitti-stereo,...]   (--rounds 0 --basin 0: the accuracy tables alone)
"""
import argparse, json, os, subprocess, sys, tempfile, time

# An Open3D worker (see `run_open3d`) takes its cores before anything can start a thread.
if "--cores" in sys.argv:
    os.sched_setaffinity(0, {int(c) for c in sys.argv[sys.argv.index("--cores") + 1].split(",")})

def ensure(pkg, mod):
    try:
        __import__(mod)
    except ImportError:
        subprocess.check_call([sys.executable, "-m", "pip", "install", "-q", pkg])

for pkg, mod in [("small_gicp", "small_gicp"), ("open3d", "open3d"), ("kiss-icp", "kiss_icp"), ("scipy", "scipy")]:
    ensure(pkg, mod)

import numpy as np
import open3d as o3d
import small_gicp
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

def rot_trans_error(t_est, t_ref):
    """Rotation (deg) and translation (m) of t_ref^-1 t_est. The angle comes from the rotation's
    quaternion (scipy takes the nearest rotation of a matrix a little off orthonormal), not from
    arccos((trace - 1) / 2): the references are printed to about six digits (the Velodyne
    reference's rotation is 1e-6 off orthonormal, as are KITTI's poses), and through the trace
    that alone reads as about 0.06 deg."""
    d = np.linalg.inv(t_ref) @ t_est
    angle = np.degrees(Rotation.from_matrix(d[:3, :3]).magnitude())
    return angle, np.linalg.norm(d[:3, 3])

def nearest_rigid(t):
    """`t` with its rotation replaced by the nearest rotation matrix (SVD), for a reference printed
    to a few digits that is turned into other frames."""
    u, _, vt = np.linalg.svd(t[:3, :3])
    out = t.copy()
    out[:3, :3] = u @ np.diag([1.0, 1.0, np.linalg.det(u @ vt)]) @ vt
    return out

def median_ms(fn, repeat):
    """Median and fastest of `repeat` calls (ms), and the last call's result."""
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append((time.perf_counter() - t0) * 1e3)
    return sorted(times)[len(times) // 2], min(times), out

def load(path):
    return np.asarray(o3d.io.read_point_cloud(path).points, dtype=np.float64)

def save(path, pts):
    o3d.io.write_point_cloud(path, o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts)))

def run_ours(src, tgt, voxel, method, threads, repeat, max_corr, init, approx=False, inits_file=None, criteria=()):
    exe = os.path.join(ROOT, "target", "release", "examples", "register_bench")
    cmd = [exe, src, tgt, "--voxel", str(voxel), "--method", method, "--threads", str(threads),
           "--repeat", str(repeat), "--max-corr", str(max_corr), *criteria]
    if inits_file:
        cmd += ["--inits", inits_file]
    else:
        cmd += ["--init", ",".join(f"{v:.17g}" for v in init.reshape(-1))]
    if approx:
        cmd.append("--approx")
    out = json.loads(subprocess.check_output(cmd))
    return out["ms"], out["min_ms"], [np.array(t).reshape(4, 4) for t in out["transforms"]]

def small_gicp_align(src_pts, tgt_pts, voxel, kind, threads, max_corr, init):
    return small_gicp.align(tgt_pts, src_pts, init_T_target_source=init, registration_type=kind,
                            downsampling_resolution=voxel, max_correspondence_distance=max_corr,
                            num_threads=threads).T_target_source

def open3d_align(src_pts, tgt_pts, voxel, kind, max_corr, init):
    s = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(src_pts)).voxel_down_sample(voxel)
    t = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(tgt_pts)).voxel_down_sample(voxel)
    crit = o3d.pipelines.registration.ICPConvergenceCriteria(max_iteration=20)
    if kind == "plane":
        t.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(10))
        est = o3d.pipelines.registration.TransformationEstimationPointToPlane()
    else:
        est = o3d.pipelines.registration.TransformationEstimationPointToPoint()
    return o3d.pipelines.registration.registration_icp(s, t, max_corr, init, est, crit).transformation

def open3d_worker(spec_path):
    """Child process: times the Open3D calls listed in `spec_path` (JSON) and prints, as JSON, per
    call its median and fastest ms, its transform and the CPU time / wall time of all its calls."""
    with open(spec_path) as f:
        jobs = json.load(f)
    clouds = {}
    out = []
    for n, job in enumerate(jobs):
        for path in (job["src"], job["tgt"]):
            if path not in clouds:
                clouds[path] = load(path)
        sp, tp = clouds[job["src"]], clouds[job["tgt"]]
        init = np.array(job["init"]).reshape(4, 4)
        if n == 0:
            # Untimed: the first call also starts Open3D's thread pool.
            open3d_align(sp, tp, job["voxel"], job["kind"], job["max_corr"], init)
        wall0, cpu0 = time.perf_counter(), time.process_time()
        ms, fast, t = median_ms(lambda: open3d_align(sp, tp, job["voxel"], job["kind"], job["max_corr"], init), job["repeat"])
        cores = (time.process_time() - cpu0) / (time.perf_counter() - wall0)
        out.append({"ms": ms, "fastest": fast, "transform": t.reshape(-1).tolist(), "cores": cores})
    print(json.dumps(out))

def run_open3d(jobs, threads):
    """The Open3D calls `jobs` timed in a child process held to `threads` cores."""
    cpus = sorted(os.sched_getaffinity(0))[:threads]
    if len(cpus) < threads:
        raise SystemExit(f"Open3D on {threads} threads needs {threads} cores, this process may use {len(cpus)}")
    with tempfile.NamedTemporaryFile("w", suffix=".json", delete=False) as f:
        json.dump(jobs, f)
        spec = f.name
    try:
        text = subprocess.check_output([sys.executable, os.path.abspath(__file__), "--open3d-worker", spec,
                                        "--cores", ",".join(map(str, cpus))])
    finally:
        os.unlink(spec)
    return json.loads(text)

def bunny_reference():
    # p000 = R(q)^T p045 + t  (data README)
    q = [0.00548449, -0.294635, -0.0038555, 0.955586]
    t = np.eye(4)
    t[:3, :3] = Rotation.from_quat(q).as_matrix().T
    t[:3, 3] = [-0.0520211, -0.000383981, -0.0109223]
    return t

def offset(rng, max_deg, max_m):
    axis = rng.normal(size=3); axis /= np.linalg.norm(axis)
    d = rng.normal(size=3); d /= np.linalg.norm(d)
    t = np.eye(4)
    t[:3, :3] = Rotation.from_rotvec(axis * np.radians(rng.uniform(0, max_deg))).as_matrix()
    t[:3, 3] = d * rng.uniform(0, max_m)
    return t

def kitti_poses(path):
    return [np.vstack([row.reshape(3, 4), [0, 0, 0, 1]]) for row in np.loadtxt(path)]

def stereo_pair_case(name, folder, rig, frame, voxel, max_corr, out_dir, max_depth=None):
    """Clouds of frames `frame` (target) and `frame + 1` (source) made by our disparity and cloud
    stages (`slam-rs cloud`, full density, 128 disparities), the ground-truth relative pose as the
    reference and the previous frame's motion (constant velocity, as the odometry predicts) as the
    initial guess."""
    exe = os.path.join(ROOT, "target", "release", "slam-rs")
    paths = []
    for f in (frame + 1, frame):
        image = f"{f:06d}.png"
        out = os.path.join(out_dir, f"{name}_{f:06d}.ply")
        cmd = [exe, "cloud", os.path.join(folder, "image_l", image), os.path.join(folder, "image_r", image),
               "--rig", rig, "--num-disparities", "128", "--out", out]
        if max_depth:
            cmd += ["--max-depth", str(max_depth)]
        subprocess.check_call(cmd, stdout=subprocess.DEVNULL)
        paths.append(out)
    poses = kitti_poses(os.path.join(folder, "poses.txt"))
    ref = nearest_rigid(np.linalg.inv(poses[frame]) @ poses[frame + 1])
    init = nearest_rigid(np.linalg.inv(poses[frame - 1]) @ poses[frame])
    return (name, tuple(paths), voxel, max_corr, init, ref)

METHODS = [("p2p_svd", "ICP", "p2p"), ("p2p_gn", "ICP", None), ("plane", "PLANE_ICP", "plane"), ("gicp", "GICP", None)]

def measure_round(cases, repeat, rows, cores):
    """One pass over every cell, appending one row per library and cell to `rows` (and the cores
    Open3D's calls used, per thread count, to `cores`)."""
    for name, (src, tgt), voxel, max_corr, init, ref in cases:
        sp, tp = load(src), load(tgt)
        jobs = [{"src": src, "tgt": tgt, "voxel": voxel, "kind": kind, "max_corr": max_corr,
                 "init": init.reshape(-1).tolist(), "repeat": repeat} for _, _, kind in METHODS if kind]
        o3d = {threads: dict(zip([kind for _, _, kind in METHODS if kind], run_open3d(jobs, threads))) for threads in (1, 2)}
        for threads, results in o3d.items():
            cores.setdefault(threads, []).extend(r["cores"] for r in results.values())
        for method, sg_kind, o3d_kind in METHODS:
            for threads in (1, 2):
                base, fast, t = median_ms(lambda: small_gicp_align(sp, tp, voxel, sg_kind, threads, max_corr, init), repeat)
                rows.append((name, voxel, method, "small_gicp", threads, base, 1.0, *rot_trans_error(t, ref), fast))
                if o3d_kind:
                    r = o3d[threads][o3d_kind]
                    t = np.array(r["transform"]).reshape(4, 4)
                    rows.append((name, voxel, method, "open3d", threads, r["ms"], r["ms"] / base, *rot_trans_error(t, ref), r["fastest"]))
                for approx in (False, True):
                    ms, ms_fast, ts = run_ours(src, tgt, voxel, method, threads, repeat, max_corr, init, approx)
                    rows.append((name, voxel, method, "ours-approx" if approx else "ours", threads, ms, ms / base,
                                 *rot_trans_error(ts[0], ref), ms_fast))

# Run to convergence: the optimum of each objective rather than where its iterations stop
# (iterations, rotation step deg, translation step m), as small_gicp's and register_bench's arguments.
CONVERGED_ITERATIONS, CONVERGED_DEG, CONVERGED_M = 300, 1e-7, 1e-9
CONVERGED = dict(max_iterations=CONVERGED_ITERATIONS, rotation_epsilon=np.radians(CONVERGED_DEG),
                 translation_epsilon=CONVERGED_M)
CONVERGED_OURS = ["--max-iterations", str(CONVERGED_ITERATIONS), "--rotation-eps-deg", repr(CONVERGED_DEG),
                  "--translation-eps", repr(CONVERGED_M)]

def small_gicp_prepared(pts):
    """small_gicp's cloud of already downsampled points: its normals and covariances from the
    10 nearest neighbours (as its `align` computes them) and its kd-tree."""
    cloud = small_gicp.PointCloud(pts)
    tree = small_gicp.KdTree(cloud)
    small_gicp.estimate_normals_covariances(cloud, tree, num_neighbors=10)
    return cloud, tree

def small_gicp_align_prepared(source, target, kind, max_corr, init, **criteria):
    """small_gicp on 1 thread between two `small_gicp_prepared` clouds: T_target_source."""
    (sc, _), (tc, tt) = source, target
    return small_gicp.align(tc, sc, tt, init_T_target_source=init, registration_type=kind,
                            max_correspondence_distance=max_corr, num_threads=1, **criteria).T_target_source

def error_cell(t, ref):
    """A table cell: rotation error deg / translation error mm of `t` against `ref`."""
    rot, trans = rot_trans_error(t, ref)
    return "%.4f / %.3f" % (rot, trans * 1e3)

def fixed_points(name, voxel, method, max_corr, ref, sfile, tfile, spts, tpts, sg_clouds, sg_pose, our_pose):
    """Two converged point-to-point poses more than 1e-3 deg or 0.1 mm apart: whether each is a
    fixed point of the other library too (restarted there, run to convergence), and the objective at
    each: over every source point its squared nearest-neighbour distance, capped at `max_corr`
    squared (what a gated point-to-point ICP descends); and the pairs within `max_corr`."""
    tree = cKDTree(tpts)
    def objective(t):
        dist, _ = tree.query(spts @ t[:3, :3].T + t[:3, 3])
        capped = np.minimum(dist, max_corr)
        return capped.dot(capped), int((dist < max_corr).sum())
    print(f"\nConverged {method} poses apart on {name} {voxel} m: each restarted at the other's, 1 thread, run to convergence")
    print("| start | small_gicp ends at deg / mm | ours ends at deg / mm | objective at the start m^2 (pairs) |")
    print("|---|---|---|---|")
    for label, start in (("small_gicp's optimum", sg_pose), (f"ours ({method})", our_pose)):
        sg = small_gicp_align_prepared(*sg_clouds, "ICP", max_corr, start, **CONVERGED)
        _, _, ts = run_ours(sfile, tfile, 0, method, 1, 1, max_corr, start, criteria=CONVERGED_OURS)
        e, n = objective(start)
        print(f"| {label} | {error_cell(sg, ref)} | {error_cell(ts[0], ref)} | {e:.7f} ({n}) |")

def equal_inputs(cases, frames, out_dir):
    """Accuracy with the downsampling taken out of the comparison. Both libraries register the same
    downsampled clouds (small_gicp's own 1-thread voxel grid, rounded to f32, which both read; ours
    with its downsampling off), once at the benchmark's criteria and once run to convergence. Then
    the point-to-plane objective's dependence on the world frame: the same pre-downsampled Velodyne
    pair turned by `frames` random rotations."""
    print("\nsmall_gicp's voxel grid: points after downsampling, 1 thread / 2 threads, and the input's occupied voxels")
    print("| dataset | voxel m | source: 1 thread | 2 threads | voxels | target: 1 thread | 2 threads | voxels |")
    print("|---|---|---|---|---|---|---|---|")
    prepared = []
    for name, (src, tgt), voxel, max_corr, init, ref in cases:
        counts, clouds = [], []
        for path in (src, tgt):
            pts = load(path)
            grid = lambda n: small_gicp.voxelgrid_sampling(pts, voxel, num_threads=n).points()[:, :3]
            one = grid(1).astype(np.float32).astype(np.float64)
            counts += [len(one), len(grid(2)), len(np.unique(np.floor(pts / voxel), axis=0))]
            out = os.path.join(out_dir, f"equal_{name}_{voxel}_{os.path.basename(path)}")
            save(out, one)
            clouds.append((out, one))
        print(f"| {name} | {voxel} | " + " | ".join(map(str, counts)) + " |")
        prepared.append((name, voxel, max_corr, init, ref, clouds))

    print("\nEqual inputs, 1 thread: rotation error deg / translation error mm against the reference, at the "
          "benchmark's criteria (0.1 deg, 1 mm, 20 iterations) and run to convergence (300, 1e-7 deg, 1e-9 m)")
    print("| dataset | voxel m | method | small_gicp | ours | small_gicp, converged | ours, converged |")
    print("|---|---|---|---|---|---|---|")
    apart = []
    for name, voxel, max_corr, init, ref, ((sfile, spts), (tfile, tpts)) in prepared:
        sg_clouds = small_gicp_prepared(spts), small_gicp_prepared(tpts)
        for method, sg_kind, _ in METHODS:
            cells = []
            for criteria, ours_criteria in (({}, []), (CONVERGED, CONVERGED_OURS)):
                sg = small_gicp_align_prepared(*sg_clouds, sg_kind, max_corr, init, **criteria)
                _, _, ts = run_ours(sfile, tfile, 0, method, 1, 1, max_corr, init, criteria=ours_criteria)
                cells += [error_cell(sg, ref), error_cell(ts[0], ref)]
            print(f"| {name} | {voxel} | {method} | " + " | ".join(cells) + " |")
            gap_deg, gap_m = rot_trans_error(ts[0], sg)
            if sg_kind == "ICP" and (gap_deg > 1e-3 or gap_m > 1e-4):
                apart.append((name, voxel, method, max_corr, ref, sfile, tfile, spts, tpts, sg_clouds, sg, ts[0]))
    for case in apart:
        fixed_points(*case)

    if frames <= 0 or not any(p[0] == "velodyne" for p in prepared):
        return
    print(f"\nThe world frame: the Velodyne pair's equal inputs turned by {frames} random rotations (the reference "
          "turned with them), 1 thread; rotation error deg, min / mean / max over the frames")
    print("| voxel m | method | small_gicp | ours |")
    print("|---|---|---|---|")
    rng = np.random.default_rng(5)
    for name, voxel, max_corr, init, ref, ((_, spts), (_, tpts)) in prepared:
        if name != "velodyne":
            continue
        errs = {}
        for k in range(frames):
            q = np.eye(4)
            q[:3, :3] = Rotation.random(random_state=int(rng.integers(1 << 30))).as_matrix()
            turned = [(q[:3, :3] @ p.T).T.astype(np.float32).astype(np.float64) for p in (spts, tpts)]
            files = [os.path.join(out_dir, f"frame_{w}.ply") for w in ("source", "target")]
            for f, p in zip(files, turned):
                save(f, p)
            sg_clouds = small_gicp_prepared(turned[0]), small_gicp_prepared(turned[1])
            ref_k, init_k = q @ ref @ np.linalg.inv(q), q @ init @ np.linalg.inv(q)
            for method, sg_kind in (("plane", "PLANE_ICP"), ("gicp", "GICP")):
                sg = small_gicp_align_prepared(*sg_clouds, sg_kind, max_corr, init_k)
                _, _, ts = run_ours(*files, 0, method, 1, 1, max_corr, init_k)
                errs.setdefault(method, []).append((rot_trans_error(sg, ref_k)[0], rot_trans_error(ts[0], ref_k)[0]))
        for method, e in errs.items():
            e = np.array(e)
            print(f"| {voxel} | {method} | " + " | ".join("%.4f / %.4f / %.4f" % (c.min(), c.mean(), c.max()) for c in e.T) + " |")

def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default=os.environ.get("SLAM_DATA", os.path.join(ROOT, "..", "shared", "data")))
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--rounds", type=int, default=3, help="passes over the table; each cell reports the medians")
    ap.add_argument("--basin", type=int, default=100)
    ap.add_argument("--frames", type=int, default=20, help="random world frames of the Velodyne pair's equal-input test (0: none)")
    ap.add_argument("--only", default="", help="comma-separated datasets to time (velodyne, bunny, kitti-stereo, sim-lateral)")
    ap.add_argument("--open3d-worker", metavar="SPEC", help=argparse.SUPPRESS)
    ap.add_argument("--cores", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.open3d_worker:
        open3d_worker(args.open3d_worker)
        return
    subprocess.check_call(["cargo", "build", "--release", "-q", "-p", "slam-icp", "--example", "register_bench"], cwd=ROOT)
    subprocess.check_call(["cargo", "build", "--release", "-q", "--bin", "slam-rs"], cwd=ROOT)
    vel = os.path.join(args.data, "clouds", "velodyne_pair")
    bun = os.path.join(args.data, "clouds", "bunny")
    vel_ref = nearest_rigid(np.loadtxt(os.path.join(vel, "T_target_source.txt")))
    bun_ref = bunny_reference()
    bun_init = bun_ref @ offset(np.random.default_rng(1), 10.0, 0.01)
    vel_files = tuple(os.path.join(vel, f) for f in ("source.ply", "target.ply"))
    bun_files = tuple(os.path.join(bun, f) for f in ("bun045.ply", "bun000.ply"))
    cases = [("velodyne", vel_files, 0.25, 1.0, np.eye(4), vel_ref), ("velodyne", vel_files, 0.1, 1.0, np.eye(4), vel_ref),
             ("bunny", bun_files, 0.002, 0.01, bun_init, bun_ref)]
    stereo_dir = tempfile.mkdtemp(prefix="icp_stereo_clouds_")
    kitti = os.path.join(args.data, "kitti", "straight_51")
    # KITTI: the pipeline's depth limit (disparity >= 15 px) and about its voxel (0.22 m).
    cases.append(stereo_pair_case("kitti-stereo", kitti, os.path.join(kitti, "calib.txt"), 10, 0.25, 1.0, stereo_dir,
                                  max_depth=25.3))
    sim = os.path.join(stereo_dir, "sim_lateral")
    subprocess.check_call([os.path.join(ROOT, "target", "release", "slam-rs"), "simulate", "lateral", "--width", "320", "--height", "240",
                           "--out", sim], stdout=subprocess.DEVNULL)
    # slam-sim lateral at 320x240 (about the point count of the 640x480 pipeline, which back-projects every 2nd pixel):
    # 2.7 cm per frame in a room 1-4 m deep; the pipeline's voxel there is about 4 cm.
    cases.append(stereo_pair_case("sim-lateral", sim, os.path.join(sim, "rig.toml"), 10, 0.04, 0.2, stereo_dir))
    for _, files, *_ in cases[3:]:
        print(f"{os.path.basename(files[0])}: {len(load(files[0]))} points, {os.path.basename(files[1])}: {len(load(files[1]))}")
    if args.only:
        cases = [c for c in cases if c[0] in args.only.split(",")]
    rows, cores = [], {}
    for _ in range(args.rounds):
        measure_round(cases, args.repeat, rows, cores)
    # One row per cell: the median over the rounds of its time and of its ratio (each ratio
    # taken within its round, so that a burst of load on this shared machine hits both sides).
    mid = lambda xs: sorted(xs)[len(xs) // 2]
    cells = {}
    for r in rows:
        cells.setdefault(r[:5], []).append(r)
    # The fastest call of each library over all rounds: this shared machine only ever adds time,
    # so the ratio of the fastest calls is the steadier one when load comes in bursts.
    fastest = {key: min(r[9] for r in rs) for key, rs in cells.items()}
    rows = [(*key, mid([r[5] for r in rs]), mid([r[6] for r in rs]), rs[0][7], rs[0][8], fastest[key],
             fastest[key] / fastest[(*key[:3], "small_gicp", key[4])]) for key, rs in cells.items()]
    print(f"medians over {args.rounds} rounds of {args.repeat} calls per library and cell; fastest = the fastest call")
    print("| dataset | voxel m | method | library | threads | ms | ratio vs small_gicp | fastest ms | ratio (fastest) "
          "| rot err deg | trans err m |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r[0]} | {r[1]} | {r[2]} | {r[3]} | {r[4]} | {r[5]:.1f} | {r[6]:.2f} | {r[9]:.1f} | {r[10]:.2f} "
              f"| {r[7]:.4f} | {r[8]:.4f} |")

    # Ours against Open3D on the same number of cores: Open3D's time over ours within each round,
    # the median of those, and the ratio of the fastest calls.
    used = ", ".join(f"held to {n}: {min(c):.2f}-{max(c):.2f}" for n, c in sorted(cores.items()))
    print(f"\nOpen3D against ours on the same cores (cores its calls used, CPU time / wall time, {used})")
    print("| dataset | voxel m | method | threads | ours ms | Open3D ms | Open3D / ours | fastest: Open3D / ours |")
    print("|---|---|---|---|---|---|---|---|")
    for key, rs in cells.items():
        if key[3] != "open3d":
            continue
        ours = cells[(*key[:3], "ours", key[4])]
        speedup = mid([o[5] / u[5] for o, u in zip(rs, ours)])
        print(f"| {key[0]} | {key[1]} | {key[2]} | {key[4]} | {mid([u[5] for u in ours]):.1f} | {mid([o[5] for o in rs]):.1f} "
              f"| {speedup:.2f} | {fastest[key] / fastest[(*key[:3], 'ours', key[4])]:.2f} |")

    equal_inputs(cases, args.frames, stereo_dir)

    if args.basin <= 0:
        return
    # Convergence basin on the bunny: offsets up to 30 deg / 5 cm from the reference.
    rng = np.random.default_rng(42)
    inits = [bun_ref @ offset(rng, 30.0, 0.05) for _ in range(args.basin)]
    src, tgt = os.path.join(bun, "bun045.ply"), os.path.join(bun, "bun000.ply")
    sp, tp = load(src), load(tgt)
    ok = lambda t: (lambda e: e[0] < 1.0 and e[1] < 0.005)(rot_trans_error(t, bun_ref))
    basin_corr = 0.02
    with tempfile.NamedTemporaryFile("w", suffix=".txt", delete=False) as f:
        for t in inits:
            f.write(" ".join(f"{v:.17g}" for v in t.reshape(-1)) + "\n")
        inits_file = f.name
    print(f"\nBasin (bunny, voxel 0.002 m, max corr {basin_corr} m, {args.basin} offsets <= 30 deg / 5 cm, success: < 1 deg and 5 mm)")
    print("| library | method | success rate |")
    print("|---|---|---|")
    for method in ("gicp", "plane", "p2p_svd"):
        _, _, ts = run_ours(src, tgt, 0.002, method, 2, 1, basin_corr, None, inits_file=inits_file)
        print(f"| ours | {method} | {sum(map(ok, ts)) / len(ts):.2f} |")
    # small_gicp on 1 thread: its parallel voxel grid keeps some voxels twice (see above).
    sg = [small_gicp_align(sp, tp, 0.002, "GICP", 1, basin_corr, t) for t in inits]
    print(f"| small_gicp | GICP | {sum(map(ok, sg)) / len(sg):.2f} |")
    for kind in ("p2p", "plane"):
        o = [open3d_align(sp, tp, 0.002, kind, basin_corr, t) for t in inits]
        print(f"| open3d | {kind} | {sum(map(ok, o)) / len(o):.2f} |")
    os.unlink(inits_file)

if __name__ == "__main__":
    main()
