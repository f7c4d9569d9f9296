//! The registration loop: correspondences, rejection, solve, iterate.

use crate::anderson::{Anderson, MAX_DEPTH, from_params, to_params};
use crate::degeneracy::analyse;
use crate::error::{Error, Result};
use crate::hsi::hs_difference;
use crate::kdtree::KdTree3;
use crate::linearise::{Normal, combined_information};
use crate::neighbourhoods::distance_sq;
use crate::photometric::{PhotometricInputs, iteration_kernel};
use crate::prepare::{Level, PreparedCloud};
use crate::prior::add_pose_prior;
use crate::settings::{Method, PrepareSettings, RegistrationSettings};
use crate::svd::PairMoments;
use nalgebra::{Isometry3, Matrix3, Matrix6, Translation3, UnitQuaternion, Vector3, Vector6};
use rayon::prelude::*;
use slam_cloud::PointCloud;

/// Sampled source points per parallel work item. Fixed, so that the ordered reduction
/// (and thus the result) does not depend on the number of threads.
pub const CHUNK: usize = 512;

const NO_MATCH: u32 = u32::MAX;

/// Result of a registration. Never trust `T_target_source` without looking at the flags.
#[allow(non_snake_case)]
#[derive(Debug, Clone, PartialEq)]
pub struct Registration {
    /// The estimated pose of the source frame in the target frame.
    pub T_target_source: Isometry3<f64>,
    /// Iterations run (all pyramid levels).
    pub iterations: usize,
    /// Whether the last level's update fell below the thresholds before the iteration cap.
    pub converged: bool,
    /// Inlier ratio: inlier pairs / sampled source points (last iteration).
    pub fitness: f64,
    /// RMS distance of the inlier pairs, metres (last iteration).
    pub rmse_m: f64,
    /// Number of inlier pairs (last iteration).
    pub inlier_count: usize,
    /// Information `J^T W J` at the solution (rotation first, target frame, about origin).
    pub information: Matrix6<f64>,
    /// Ascending eigenvalues of the centred, scaled point-to-plane information of the inliers
    /// when the target has normals, else of `information` (see [`crate::degeneracy`]).
    pub eigenvalues: Vector6<f64>,
    /// Smallest / largest of `eigenvalues`.
    pub condition_ratio: f64,
    /// Some direction is (nearly) unconstrained: the pose is unreliable along it.
    pub degenerate: bool,
    /// `fitness` is below the settings' `min_fitness`.
    pub low_fitness: bool,
}

impl Registration {
    /// Converged, not degenerate, fitness fine.
    pub fn is_reliable(&self) -> bool {
        self.converged && !self.degenerate && !self.low_fitness
    }
}

#[derive(Debug, Clone, Copy, Default)]
struct Pair {
    target: u32,
    dist2: f32,
    hs_diff: f32,
}

#[derive(Debug, Clone, Copy, Default)]
struct ChunkStats {
    matched: usize,
    hs_sum: f64,
    /// Sum over the samples of the squared neighbour distance capped at the gate.
    energy: f64,
    /// Sum of the absolute intensity residuals of the matched pairs (photometric term).
    photo_abs_sum: f64,
    /// Sum of the squared distances of the matched pairs (the geometric kernel's spread).
    dist2_sum: f64,
}

/// Reusable buffers of the registration loop (no allocation per iteration; reuse one
/// workspace across registrations to avoid allocation per call too).
#[derive(Debug, Default)]
pub struct Workspace {
    pairs: Vec<Pair>,
    stats: Vec<ChunkStats>,
    normals: Vec<Normal>,
    info: Vec<Normal>,
    moments: Vec<PairMoments>,
    scratch: Vec<f32>,
    /// Rejection limits of the last iteration: squared distance, HS difference.
    limits: (f32, f32),
    /// Pose the last correspondences were searched at.
    pose: Isometry3<f64>,
}

impl Workspace {
    /// An empty workspace; buffers grow to the largest registration seen.
    pub fn new() -> Self {
        Self::default()
    }

    fn prepare(&mut self, samples: usize) {
        let chunks = samples.div_ceil(CHUNK);
        self.pairs.resize(samples, Pair::default());
        self.stats.resize(chunks, ChunkStats::default());
        self.normals.resize(chunks, Normal::default());
        self.info.resize(chunks, Normal::default());
        self.moments.resize(chunks, PairMoments::default());
        if self.scratch.capacity() < samples {
            self.scratch.reserve(samples - self.scratch.len());
        }
    }
}

fn validate(settings: &RegistrationSettings) -> Result<()> {
    let bad = |m: String| Err(Error::InvalidSettings(m));
    if settings.max_correspondence_m.is_nan() || settings.max_correspondence_m <= 0.0 {
        return bad(format!("max_correspondence_m = {} must be > 0", settings.max_correspondence_m));
    }
    if settings.sampling_stride == 0 {
        return bad("sampling_stride must be >= 1".into());
    }
    if settings.max_iterations == 0 {
        return bad("max_iterations must be >= 1".into());
    }
    if settings.anderson_depth > MAX_DEPTH {
        return bad(format!("anderson_depth = {} must be at most {MAX_DEPTH}", settings.anderson_depth));
    }
    if let Some(f) = settings.rejection.trimmed_fraction
        && !(0.0..1.0).contains(&f)
    {
        return bad(format!("trimmed_fraction = {f} must be in [0, 1)"));
    }
    if let Some(c) = settings.kernel.scale()
        && !(c.is_finite() && c > 0.0)
    {
        return bad(format!("robust kernel scale = {c} must be positive"));
    }
    for (name, v) in [
        ("photometric_weight", settings.photometric_weight),
        ("photometric_huber", settings.photometric_huber),
        ("kernel_spread", settings.kernel_spread),
        ("prior_translation_weight", settings.prior_translation_weight),
        ("prior_rotation_weight", settings.prior_rotation_weight),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            return bad(format!("{name} = {v} must be finite and >= 0"));
        }
    }
    if let Some(s) = settings.colour_weight_sigma
        && !(s.is_finite() && s > 0.0)
    {
        return bad(format!("colour_weight_sigma = {s} must be positive"));
    }
    Ok(())
}

fn require<'a, T>(
    v: &'a Option<Vec<T>>,
    what: &'static str,
    attribute: &'static str,
    by: &'static str,
) -> Result<&'a [T]> {
    v.as_deref().ok_or(Error::MissingAttribute { what, attribute, needed_by: by })
}

/// A target's nearest-point search (see [`Inputs::tgt_search`]).
#[derive(Clone, Copy)]
enum TargetSearch<'a> {
    /// kiddo's tree (exact or approximate queries).
    Kiddo(&'a KdTree3),
    /// The k-NN tree of the target's neighbour lists (exact queries).
    Lists(&'a slam_cloud::KnnTree),
}

impl TargetSearch<'_> {
    /// The nearest target point to `query` and its squared distance (`NO_MATCH` and infinity
    /// for none); `approx` takes kiddo's approximate search where there is one.
    #[inline]
    fn nearest(self, query: &[f32; 3], approx: bool) -> (u32, f32) {
        match self {
            Self::Kiddo(tree) if approx => tree.nearest_approx(query),
            Self::Kiddo(tree) => tree.nearest(query),
            Self::Lists(tree) => {
                tree.nearest_below(*query, f32::INFINITY).map_or((NO_MATCH, f32::INFINITY), |(i, d2)| (i as u32, d2))
            }
        }
    }
}

/// Attributes a level pair must provide for the settings, borrowed once.
struct Inputs<'a> {
    src: &'a Level,
    tgt: &'a Level,
    /// The target's nearest-point search for the queries its neighbour lists cannot start:
    /// kiddo's tree, or the lists' own k-NN tree.
    tgt_search: TargetSearch<'a>,
    tgt_normals: Option<&'a [Vector3<f32>]>,
    src_normals: Option<&'a [Vector3<f32>]>,
    src_covs: Option<&'a [Matrix3<f32>]>,
    tgt_covs: Option<&'a [Matrix3<f32>]>,
    src_hs: Option<&'a [[f32; 2]]>,
    tgt_hs: Option<&'a [[f32; 2]]>,
    /// Source intensities, target intensities and gradients (photometric term).
    photometric: Option<PhotometricInputs<'a>>,
}

impl<'a> Inputs<'a> {
    fn new(src: &'a Level, tgt: &'a Level, s: &RegistrationSettings) -> Result<Self> {
        let listed_tree = tgt.neighbourhoods.as_ref().and_then(|h| h.tree.as_ref());
        let tgt_search = match (&tgt.tree, listed_tree) {
            (Some(tree), _) => TargetSearch::Kiddo(tree),
            (None, Some(tree)) => TargetSearch::Lists(tree),
            (None, None) => {
                return Err(Error::MissingAttribute {
                    what: "target",
                    attribute: "kd-tree",
                    needed_by: "every registration (PrepareSettings::target_search)",
                });
            }
        };
        let mut inputs = Inputs {
            src,
            tgt,
            tgt_search,
            tgt_normals: tgt.normals.as_deref(),
            src_normals: src.normals.as_deref(),
            src_covs: None,
            tgt_covs: None,
            src_hs: None,
            tgt_hs: None,
            photometric: None,
        };
        match s.method {
            Method::PointToPlane => {
                inputs.tgt_normals = Some(require(&tgt.normals, "target", "normals", "point-to-plane")?);
            }
            Method::Gicp => {
                inputs.src_covs = Some(require(&src.covariances, "source", "covariances", "GICP")?);
                inputs.tgt_covs = Some(require(&tgt.covariances, "target", "covariances", "GICP")?);
            }
            _ => {}
        }
        if s.rejection.colour_hs || s.colour_weight_sigma.is_some() {
            inputs.src_hs = Some(require(&src.hs, "source", "colors", "colour rejection/weighting")?);
            inputs.tgt_hs = Some(require(&tgt.hs, "target", "colors", "colour rejection/weighting")?);
        }
        if s.uses_photometric() {
            let colours = "the photometric term (PrepareSettings::photometric, on a cloud with colours)";
            let gradients = "the photometric term (a target prepared with photometric, normals or covariances and \
                             target_search, from a cloud with colours)";
            inputs.photometric = Some(PhotometricInputs {
                source: require(&src.intensity, "source", "intensities", colours)?,
                target: require(&tgt.intensity, "target", "intensities", colours)?,
                gradients: require(&tgt.intensity_gradients, "target", "intensity gradients", gradients)?,
            });
        }
        if s.rejection.normal_max_angle_rad.is_some() {
            inputs.src_normals = Some(require(&src.normals, "source", "normals", "normal rejection")?);
            inputs.tgt_normals = Some(require(&tgt.normals, "target", "normals", "normal rejection")?);
        }
        Ok(inputs)
    }
}

impl Inputs<'_> {
    /// Whether the pair of source point `i` and target point `ti` passes the normal-angle
    /// rejection (`cos_limit`: cosine of the largest angle, `None` for no test) with the
    /// source rotated by `r`; a pair missing a normal fails it.
    #[inline]
    fn normals_agree(&self, cos_limit: Option<f64>, r: &Matrix3<f64>, i: usize, ti: usize) -> bool {
        let (Some(limit), Some(sn), Some(tn)) = (cos_limit, self.src_normals, self.tgt_normals) else { return true };
        let (Some(a), Some(b)) = (sn.get(i), tn.get(ti)) else { return false };
        (r * a.cast::<f64>()).dot(&b.cast::<f64>()).abs() >= limit
    }
}

fn apply_update(t: &Isometry3<f64>, delta: &Vector6<f64>) -> Isometry3<f64> {
    let w = Vector3::new(delta[0], delta[1], delta[2]);
    let v = Vector3::new(delta[3], delta[4], delta[5]);
    let dr = UnitQuaternion::from_scaled_axis(w);
    let rotation = dr * t.rotation;
    let translation = dr * t.translation.vector + v;
    Isometry3::from_parts(Translation3::from(translation), rotation.renormalize_fast_copy())
}

trait Renorm {
    fn renormalize_fast_copy(self) -> Self;
}
impl Renorm for UnitQuaternion<f64> {
    fn renormalize_fast_copy(mut self) -> Self {
        self.renormalize_fast();
        self
    }
}

fn solve_step(h: &Matrix6<f64>, b: &Vector6<f64>) -> Option<Vector6<f64>> {
    if let Some(ch) = h.cholesky() {
        return Some(-ch.solve(b));
    }
    let damping = (h.trace() / 6.0).abs().max(1e-12) * 1e-6;
    (h + Matrix6::identity() * damping).cholesky().map(|ch| -ch.solve(b))
}

struct IterationOutcome {
    t_new: Isometry3<f64>,
    /// Nearest-neighbour energy at the pose searched (squared distances capped at the gate).
    energy: f64,
    stats: Normal,
    info: Matrix6<f64>,
    ok: bool,
}

#[allow(clippy::too_many_arguments)]
fn iterate(
    inp: &Inputs<'_>,
    s: &RegistrationSettings,
    ws: &mut Workspace,
    t: &Isometry3<f64>,
    initial_guess: &Isometry3<f64>,
    max_corr_m: f64,
    approx: bool,
) -> IterationOutcome {
    let stride = s.sampling_stride;
    let src_pts = &inp.src.points;
    let tgt_pts = &inp.tgt.points;
    let search = inp.tgt_search;
    let hoods = inp.tgt.neighbourhoods.as_ref();
    let max_d2 = (max_corr_m * max_corr_m).min(f32::MAX as f64) as f32;
    let t32: Isometry3<f32> = nalgebra::convert(*t);
    let (src_hs, tgt_hs) = (inp.src_hs, inp.tgt_hs);
    // The intensity residuals' spread is only read by the photometric kernel.
    let spread_of = inp.photometric.filter(|_| s.photometric_huber > 0.0);

    // Pass 1: nearest neighbours.
    ws.pairs.par_chunks_mut(CHUNK).zip(ws.stats.par_iter_mut()).enumerate().for_each(|(ci, (pairs, st))| {
        *st = ChunkStats::default();
        // The neighbour found for the previous sample.
        let mut last = NO_MATCH;
        for (j, pair) in pairs.iter_mut().enumerate() {
            let i = (ci * CHUNK + j) * stride;
            let Some(q) = src_pts.get(i) else {
                pair.target = NO_MATCH;
                continue;
            };
            let moved = t32 * q;
            let query = [moved.x, moved.y, moved.z];
            // Through the target's neighbour lists from the sample's last neighbour, or from the
            // previous sample's (neighbouring samples have neighbouring neighbours), the nearer.
            let kept = hoods.and_then(|h| {
                let at = |j: u32| Some((j, distance_sq(&query, tgt_pts.get(j as usize)?)));
                let start = match (at(pair.target), at(last)) {
                    (Some(own), Some(previous)) if previous.1 < own.1 => previous,
                    (own, previous) => own.or(previous)?,
                };
                h.nearest(tgt_pts, &query, start)
            });
            let (idx, d2) = kept.unwrap_or_else(|| search.nearest(&query, approx));
            last = idx;
            if d2 > max_d2 {
                pair.target = NO_MATCH;
                st.energy += max_d2 as f64;
                continue;
            }
            st.energy += d2 as f64;
            st.dist2_sum += d2 as f64;
            pair.target = idx;
            pair.dist2 = d2;
            if let (Some(a), Some(b)) = (src_hs, tgt_hs) {
                let d = match (a.get(i), b.get(idx as usize)) {
                    (Some(x), Some(y)) => hs_difference(*x, *y),
                    _ => 0.0,
                };
                pair.hs_diff = d;
                st.hs_sum += d as f64;
            }
            if let (Some(ph), Some(p)) = (spread_of, tgt_pts.get(idx as usize))
                && let Some((r, _)) = ph.residual(i, idx as usize, &(moved - p).cast::<f64>())
            {
                st.photo_abs_sum += r.abs();
            }
            st.matched += 1;
        }
    });
    let mut matched = 0usize;
    let mut hs_sum = 0.0f64;
    let mut energy = 0.0f64;
    let mut photo_abs = 0.0f64;
    let mut dist2_sum = 0.0f64;
    for st in &ws.stats {
        photo_abs += st.photo_abs_sum;
        dist2_sum += st.dist2_sum;
        matched += st.matched;
        hs_sum += st.hs_sum;
        energy += st.energy;
    }
    let hs_mean = if matched > 0 { (hs_sum / matched as f64) as f32 } else { 0.0 };
    let hs_limit = if s.rejection.colour_hs { hs_mean } else { f32::INFINITY };
    let mut d2_limit = f32::INFINITY;
    if let Some(frac) = s.rejection.trimmed_fraction
        && matched > 0
    {
        ws.scratch.clear();
        ws.scratch.extend(ws.pairs.iter().filter(|p| p.target != NO_MATCH).map(|p| p.dist2));
        let keep = ((1.0 - frac as f64) * matched as f64).ceil() as usize;
        let k = keep.clamp(1, matched) - 1;
        let (_, nth, _) = ws.scratch.select_nth_unstable_by(k, |a, b| a.total_cmp(b));
        d2_limit = *nth;
    }
    let cos_limit = s.rejection.normal_max_angle_rad.map(|a| a.cos() as f64);
    let rot = t.rotation.to_rotation_matrix();
    let r = *rot.matrix();
    let colour_sigma = s.colour_weight_sigma.map(|v| v as f64);
    let kernel = s.kernel.at_spread(s.kernel_spread, dist2_sum, matched);
    let method = s.method;
    let tgt_normals = inp.tgt_normals;
    let photometric_weight = s.photometric_weight;
    let photometric_kernel = iteration_kernel(s.photometric_huber, photo_abs, matched);

    ws.limits = (d2_limit, hs_limit);
    ws.pose = *t;
    // Pass 2: rejection and accumulation.
    let accumulate = |ci: usize, pairs: &[Pair], nrm: &mut Normal, mom: &mut PairMoments| {
        *nrm = Normal::default();
        *mom = PairMoments::default();
        for (j, pair) in pairs.iter().enumerate() {
            if pair.target == NO_MATCH || pair.dist2 > d2_limit || pair.hs_diff > hs_limit {
                continue;
            }
            let i = (ci * CHUNK + j) * stride;
            let ti = pair.target as usize;
            let (Some(q), Some(p)) = (src_pts.get(i), tgt_pts.get(ti)) else { continue };
            let q = q.coords.cast::<f64>();
            let p = p.coords.cast::<f64>();
            if !inp.normals_agree(cos_limit, &r, i, ti) {
                continue;
            }
            let moved = r * q + t.translation.vector;
            let e = moved - p;
            let d2 = e.norm_squared();
            let mut w = 1.0;
            if let Some(sig) = colour_sigma {
                let x = pair.hs_diff as f64 / sig;
                w *= (-0.5 * x * x).exp();
            }
            nrm.count(&moved, d2);
            match method {
                Method::PointToPointSvd => {
                    w *= kernel.weight(d2);
                    mom.add(&p, &q, w);
                }
                Method::PointToPointGaussNewton => {
                    w *= kernel.weight(d2);
                    nrm.add_point(&moved, &e, w);
                }
                Method::PointToPlane => {
                    let Some(n) = tgt_normals.and_then(|v| v.get(ti)) else { continue };
                    let n = n.cast::<f64>();
                    let res = n.dot(&e);
                    w *= kernel.weight(res * res);
                    nrm.add_plane(&moved, &n, res, w);
                }
                Method::Gicp => {
                    let (Some(cs), Some(ct)) =
                        (inp.src_covs.and_then(|v| v.get(i)), inp.tgt_covs.and_then(|v| v.get(ti)))
                    else {
                        continue;
                    };
                    let Some(m) = combined_information(&r, cs, ct) else { continue };
                    w *= kernel.weight(d2);
                    nrm.add_mahalanobis(&moved, &e, &m, w);
                }
            }
            // Intensity along the target's surface: constrains sliding along textured planes.
            if let Some((r, g)) = inp.photometric.and_then(|ph| ph.residual(i, ti, &e)) {
                nrm.add_plane(&moved, &g, r, w * photometric_weight * photometric_kernel.weight(r * r));
            }
        }
    };
    ws.pairs
        .par_chunks(CHUNK)
        .zip(ws.normals.par_iter_mut())
        .zip(ws.moments.par_iter_mut())
        .enumerate()
        .for_each(|(ci, ((pairs, nrm), mom))| accumulate(ci, pairs, nrm, mom));

    let mut total = Normal::default();
    let mut moments = PairMoments::default();
    for (n, m) in ws.normals.iter().zip(&ws.moments) {
        total.merge(n);
        moments.merge(m);
    }
    // The closed form needs no information; the registration takes it from the last pairs.
    let (t_new, info_h, ok) = match method {
        Method::PointToPointSvd => match moments.solve() {
            Some(tn) => (tn, Matrix6::zeros(), true),
            None => (*t, Matrix6::zeros(), false),
        },
        _ => {
            let mut h = total.symmetric_h();
            let info_h = h;
            let mut b = total.b;
            add_pose_prior(&mut h, &mut b, t, initial_guess, s.prior_rotation_weight, s.prior_translation_weight);
            if total.inliers < 3 {
                (*t, info_h, false)
            } else {
                match solve_step(&h, &b) {
                    Some(d) if d.iter().all(|v| v.is_finite()) => (apply_update(t, &d), info_h, true),
                    _ => (*t, info_h, false),
                }
            }
        }
    };
    IterationOutcome { t_new, energy, stats: total, info: info_h, ok }
}

/// Which unweighted information [`pair_information`] sums.
#[derive(Clone, Copy, PartialEq)]
enum PairInformation {
    /// Point-to-plane on the target's normals (sees sliding directions that point-to-point and
    /// GICP information hide).
    Plane,
    /// Point-to-point, over the pairs the iteration accumulated (the normal-angle test
    /// included): the closed-form method's information.
    Point,
}

/// Unweighted information `sum J^T J` of the last correspondence search's inlier pairs (`ws`:
/// its pairs, limits and pose); `None` for the plane kind on a target without normals.
fn pair_information(
    inp: &Inputs<'_>,
    s: &RegistrationSettings,
    ws: &mut Workspace,
    kind: PairInformation,
) -> Option<Matrix6<f64>> {
    let normals = inp.tgt.normals.as_deref();
    if kind == PairInformation::Plane && normals.is_none() {
        return None;
    }
    let (d2_limit, hs_limit) = ws.limits;
    let t = ws.pose;
    let r = *t.rotation.to_rotation_matrix().matrix();
    let stride = s.sampling_stride;
    let (src_pts, tgt_pts) = (&inp.src.points, &inp.tgt.points);
    let cos_limit = s.rejection.normal_max_angle_rad.map(|a| a.cos() as f64);
    ws.pairs.par_chunks(CHUNK).zip(ws.info.par_iter_mut()).enumerate().for_each(|(ci, (pairs, info))| {
        *info = Normal::default();
        for (j, pair) in pairs.iter().enumerate() {
            if pair.target == NO_MATCH || pair.dist2 > d2_limit || pair.hs_diff > hs_limit {
                continue;
            }
            let (i, ti) = ((ci * CHUNK + j) * stride, pair.target as usize);
            let Some(q) = src_pts.get(i) else { continue };
            let moved = r * q.coords.cast::<f64>() + t.translation.vector;
            match kind {
                PairInformation::Plane => {
                    if let Some(n) = normals.and_then(|v| v.get(ti)) {
                        info.add_plane(&moved, &n.cast::<f64>(), 0.0, 1.0);
                    }
                }
                PairInformation::Point => {
                    let Some(p) = tgt_pts.get(ti) else { continue };
                    if !inp.normals_agree(cos_limit, &r, i, ti) {
                        continue;
                    }
                    info.add_point(&moved, &(moved - p.coords.cast::<f64>()), 1.0);
                }
            }
        }
    });
    let mut total = Normal::default();
    for i in &ws.info {
        total.merge(i);
    }
    Some(total.symmetric_h())
}

/// Registers `source` onto `target` from `initial_guess` (`T_target_source`).
pub fn register(
    source: &PreparedCloud,
    target: &PreparedCloud,
    initial_guess: &Isometry3<f64>,
    settings: &RegistrationSettings,
) -> Result<Registration> {
    register_with_workspace(source, target, initial_guess, settings, &mut Workspace::new())
}

/// As [`register`], reusing the buffers of `workspace`.
pub fn register_with_workspace(
    source: &PreparedCloud,
    target: &PreparedCloud,
    initial_guess: &Isometry3<f64>,
    settings: &RegistrationSettings,
    workspace: &mut Workspace,
) -> Result<Registration> {
    validate(settings)?;
    if !initial_guess.to_homogeneous().iter().all(|v| v.is_finite()) {
        return Err(Error::InvalidSettings("initial_guess has non-finite entries".into()));
    }
    let levels = if settings.use_pyramid { source.levels().len().min(target.levels().len()) } else { 1 };
    let mut t = *initial_guess;
    let mut iterations = 0;
    let mut converged = false;
    let mut last: Option<(Normal, Matrix6<f64>, usize)> = None;
    let mut plane_info = None;
    let mut point_info = None;
    let finest_voxel = source.finest().voxel_m.max(target.finest().voxel_m);
    for level in (0..levels).rev() {
        let (Some(src), Some(tgt)) = (source.levels().get(level), target.levels().get(level)) else { continue };
        let inputs = Inputs::new(src, tgt, settings)?;
        let samples = src.points.len().div_ceil(settings.sampling_stride);
        workspace.prepare(samples);
        let scale = if finest_voxel > 0.0 { (src.voxel_m.max(tgt.voxel_m) / finest_voxel) as f64 } else { 1.0 };
        let max_corr = settings.max_correspondence_m * scale.max(1.0);
        converged = false;
        // Anderson state: the plain step from the last accepted pose and its energy, kept
        // while `t` is an extrapolated pose not yet checked.
        let mut accel = (settings.method.is_point_to_point() && settings.anderson_depth > 0)
            .then(|| Anderson::new(settings.anderson_depth));
        let mut plain_step: Option<Isometry3<f64>> = None;
        let mut accepted_energy = f64::INFINITY;
        let mut last_jump: Option<Isometry3<f64>> = None;
        // The pose and search mode of the last accepted iteration.
        let (mut accepted_pose, mut approx_searched) = (t, false);
        for it in 0..settings.max_iterations {
            let approx = settings.approximate_nn && it >= 2;
            let out = iterate(&inputs, settings, workspace, &t, initial_guess, max_corr, approx);
            iterations += 1;
            if let (Some(acc), Some(plain)) = (accel.as_mut(), plain_step.take())
                && out.energy > accepted_energy
            {
                // The extrapolation made things worse: take the plain step instead.
                acc.reset();
                t = plain;
                last_jump = None;
                continue;
            }
            accepted_energy = out.energy;
            last = Some((out.stats, out.info, samples));
            (accepted_pose, approx_searched) = (t, approx);
            if !out.ok {
                break;
            }
            let small = |d: &Isometry3<f64>| {
                d.rotation.angle() < settings.rotation_eps_rad
                    && d.translation.vector.norm() < settings.translation_eps_m
            };
            // Converged when the plain update is small, and (accelerated) when the last
            // extrapolated move was small too: a long jump means the plain steps were creeping.
            if small(&(t.inverse() * out.t_new)) && last_jump.as_ref().is_none_or(small) {
                t = out.t_new;
                converged = true;
                break;
            }
            t = match accel.as_mut() {
                Some(acc) => {
                    plain_step = Some(out.t_new);
                    let next = from_params(&acc.step(&to_params(&t), &to_params(&out.t_new)));
                    last_jump = Some(t.inverse() * next);
                    next
                }
                None => out.t_new,
            };
        }
        // An extrapolated pose left unchecked at the iteration cap: return the plain step.
        if let Some(plain) = plain_step {
            t = plain;
        }
        if level == 0 && last.is_some() {
            // The information of the last accepted search's pairs: searched again when a
            // rejected extrapolation searched after it.
            if workspace.pose != accepted_pose {
                iterate(&inputs, settings, workspace, &accepted_pose, initial_guess, max_corr, approx_searched);
            }
            if settings.method != Method::PointToPlane {
                plane_info = pair_information(&inputs, settings, workspace, PairInformation::Plane);
            }
            if settings.method == Method::PointToPointSvd {
                point_info = pair_information(&inputs, settings, workspace, PairInformation::Point);
            }
        }
    }
    let (stats, information, samples) = last.unwrap_or((Normal::default(), Matrix6::zeros(), 1));
    let information = point_info.unwrap_or(information);
    let n = stats.inliers.max(1) as f64;
    let centroid = stats.point_sum / n;
    let rms_radius = (stats.point_sq_sum / n - centroid.norm_squared()).max(0.0).sqrt();
    let (eigenvalues, condition_ratio) = analyse(plane_info.as_ref().unwrap_or(&information), &centroid, rms_radius);
    let fitness = stats.inliers as f64 / samples.max(1) as f64;
    Ok(Registration {
        T_target_source: t,
        iterations,
        converged,
        fitness,
        rmse_m: (stats.sse_m2 / n).sqrt(),
        inlier_count: stats.inliers,
        information,
        eigenvalues,
        condition_ratio,
        degenerate: stats.inliers < 6 || condition_ratio < settings.degenerate_ratio,
        low_fitness: fitness < settings.min_fitness,
    })
}

/// Prepares a pair for one registration: the target with `prepare`, the source with only what
/// `settings` reads from it ([`PrepareSettings::for_source_of`]). The two run side by side, so
/// that their serial parts (voxel grid, ordering, trees) overlap when there is more than one
/// thread.
pub fn prepare_pair(
    source: &PointCloud,
    target: &PointCloud,
    prepare: &PrepareSettings,
    settings: &RegistrationSettings,
) -> Result<(PreparedCloud, PreparedCloud)> {
    let source_settings = prepare.for_source_of(settings);
    let (s, t) = rayon::join(
        || PreparedCloud::named(source, &source_settings, "source"),
        || PreparedCloud::named(target, prepare, "target"),
    );
    Ok((s?, t?))
}

/// One call: [`prepare_pair`], then [`register`].
pub fn register_clouds(
    source: &PointCloud,
    target: &PointCloud,
    initial_guess: &Isometry3<f64>,
    prepare: &PrepareSettings,
    settings: &RegistrationSettings,
) -> Result<Registration> {
    let (s, t) = prepare_pair(source, target, prepare, settings)?;
    register(&s, &t, initial_guess, settings)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point3;

    /// A smooth wavy surface of `n x n` points, 2 m across.
    fn surface(n: usize) -> PointCloud {
        let positions = (0..n * n)
            .map(|i| {
                let (x, y) = ((i % n) as f32 * 2.0 / n as f32 - 1.0, (i / n) as f32 * 2.0 / n as f32 - 1.0);
                Point3::new(x, y, 0.3 * (2.0 * x).sin() * (3.0 * y).cos() + 0.2 * x * x)
            })
            .collect();
        PointCloud { positions, ..PointCloud::default() }
    }

    /// `(source, target)`: the surface of `n x n` points as the target, and the source that
    /// `truth` (`T_target_source`) moves onto it.
    fn surface_pair(n: usize, truth: &Isometry3<f64>) -> (PointCloud, PointCloud) {
        let target = surface(n);
        let mut source = target.clone();
        source.transform(&truth.inverse());
        (source, target)
    }

    #[test]
    fn the_closed_form_reports_the_point_to_point_information_of_its_pairs() {
        // Taken from the last search's pairs after the loop (not summed every iteration): at
        // convergence it is sum J^T J over every source point and its nearest target point.
        let truth = Isometry3::new(Vector3::new(0.02, -0.01, 0.01), Vector3::new(0.01, 0.02, -0.02));
        let (source_cloud, target_cloud) = surface_pair(40, &truth);
        let prep = PrepareSettings { colour: false, normals: false, covariances: false, ..PrepareSettings::default() };
        let (source, target) =
            (PreparedCloud::new(&source_cloud, &prep).unwrap(), PreparedCloud::new(&target_cloud, &prep).unwrap());
        let s = RegistrationSettings {
            method: Method::PointToPointSvd,
            max_iterations: 100,
            rotation_eps_rad: 1e-12,
            translation_eps_m: 1e-12,
            ..RegistrationSettings::default()
        };
        let reg = register(&source, &target, &Isometry3::identity(), &s).unwrap();
        assert!(reg.converged);
        let t: Isometry3<f32> = nalgebra::convert(reg.T_target_source);
        let mut want = Normal::default();
        for q in source.points() {
            let moved = t * q;
            let nearest = target.points().iter().min_by(|a, b| (*a - moved).norm().total_cmp(&(*b - moved).norm()));
            let (moved, p) = (moved.coords.cast::<f64>(), nearest.unwrap().coords.cast::<f64>());
            want.add_point(&moved, &(moved - p), 1.0);
        }
        let want = want.symmetric_h();
        assert!((reg.information - want).norm() < 1e-6 * want.norm(), "{} against {}", reg.information, want);
        assert_eq!(reg.inlier_count, source.len());
    }

    #[test]
    fn neighbour_lists_leave_every_registration_unchanged() {
        // The lists (with their k-NN tree for what they cannot prove) only spare searches of
        // kiddo's tree: the same pairs, so the same poses bit for bit.
        let truth = Isometry3::new(Vector3::new(0.03, -0.02, 0.01), Vector3::new(0.02, 0.03, -0.04));
        let (source_cloud, target_cloud) = surface_pair(60, &truth);
        let prep = PrepareSettings { colour: false, ..PrepareSettings::default() };
        let source = PreparedCloud::new(&source_cloud, &prep).unwrap();
        let with_lists = PreparedCloud::new(&target_cloud, &prep).unwrap();
        let mut without = PreparedCloud::new(&target_cloud, &prep).unwrap();
        for level in &mut without.levels {
            assert!(level.neighbourhoods.is_some() && level.tree.is_none());
            level.neighbourhoods = None;
        }
        without.build_trees().unwrap();
        // A target without geometry (point-to-point) gets lists of its own.
        let bare = PrepareSettings { normals: false, covariances: false, ..prep.clone() };
        let bare_lists = PreparedCloud::new(&target_cloud, &bare).unwrap();
        let mut bare_without = PreparedCloud::new(&target_cloud, &bare).unwrap();
        for level in &mut bare_without.levels {
            assert!(level.neighbourhoods.is_some() && level.normals.is_none());
            level.neighbourhoods = None;
        }
        bare_without.build_trees().unwrap();
        let point = [Method::PointToPointSvd, Method::PointToPointGaussNewton];
        let all = [Method::PointToPointSvd, Method::PointToPointGaussNewton, Method::PointToPlane, Method::Gicp];
        let cases =
            all.map(|m| (m, &with_lists, &without)).into_iter().chain(point.map(|m| (m, &bare_lists, &bare_without)));
        for (method, lists, none) in cases {
            let s = RegistrationSettings { method, ..RegistrationSettings::default() };
            let a = register(&source, lists, &Isometry3::identity(), &s).unwrap();
            let b = register(&source, none, &Isometry3::identity(), &s).unwrap();
            assert_eq!(a.T_target_source, b.T_target_source, "{method:?}");
            assert_eq!((a.iterations, a.inlier_count), (b.iterations, b.inlier_count), "{method:?}");
        }
        // A source prepared without trees cannot be a target until it gets them.
        let lean = PrepareSettings { target_search: false, ..prep.clone() };
        let mut late = PreparedCloud::new(&target_cloud, &lean).unwrap();
        let s = RegistrationSettings::default();
        assert!(matches!(
            register(&source, &late, &Isometry3::identity(), &s),
            Err(Error::MissingAttribute { attribute: "kd-tree", .. })
        ));
        late.build_trees().unwrap();
        let a = register(&source, &late, &Isometry3::identity(), &s).unwrap();
        let b = register(&source, &without, &Isometry3::identity(), &s).unwrap();
        assert_eq!(a.T_target_source, b.T_target_source);
    }
}
