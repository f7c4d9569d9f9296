//! A scene of textured boxes and cylinders, ray cast with parry3d.
//!
//! parry3d works in `f32` glam types; objects keep their poses in `f64` nalgebra and rays are
//! brought into each object's own frame in `f64` before the `f32` cast, so precision does not
//! depend on how far the scene lies from the world origin.

use nalgebra::{Isometry3, Point3, Unit, Vector3};
use parry3d::math::Vector as PVec;
use parry3d::query::{PointQuery, Ray, RayCast};
use parry3d::shape::{Cuboid, Cylinder};

use slam_camera::StereoRig;

use crate::error::{Error, Result};
use crate::texture::{Material, Rgb};

/// The geometry of one object, in its own frame (centred on the origin).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ShapeKind {
    /// A box with the given half extents along the object's x, y, z axes, metres.
    Cuboid {
        /// Half extents, metres.
        half_extents_m: Vector3<f64>,
    },
    /// A cylinder around the object's y axis.
    Cylinder {
        /// Radius, metres.
        radius_m: f64,
        /// Half its length along y, metres.
        half_height_m: f64,
    },
}

impl ShapeKind {
    /// Half extents of the object-frame bounding box, metres.
    fn local_half_extents(&self) -> Vector3<f64> {
        match *self {
            Self::Cuboid { half_extents_m } => half_extents_m,
            Self::Cylinder { radius_m, half_height_m } => Vector3::new(radius_m, half_height_m, radius_m),
        }
    }
}

/// One textured object of a scene.
#[allow(non_snake_case)]
#[derive(Debug, Clone, PartialEq)]
pub struct SceneObject {
    /// Geometry in the object frame.
    pub shape: ShapeKind,
    /// Object-to-world pose.
    pub T_world_object: Isometry3<f64>,
    /// Surface texture, evaluated at object-frame points.
    pub material: Material,
}

impl SceneObject {
    /// A box of full size `size_m` (x, y, z) centred at `centre`, axis aligned.
    pub fn cuboid(centre: Point3<f64>, size_m: Vector3<f64>, material: Material) -> Self {
        Self {
            shape: ShapeKind::Cuboid { half_extents_m: size_m * 0.5 },
            T_world_object: Isometry3::translation(centre.x, centre.y, centre.z),
            material,
        }
    }

    /// A cylinder of radius `radius_m` and length `height_m` along the world y axis.
    pub fn vertical_cylinder(centre: Point3<f64>, radius_m: f64, height_m: f64, material: Material) -> Self {
        Self {
            shape: ShapeKind::Cylinder { radius_m, half_height_m: 0.5 * height_m },
            T_world_object: Isometry3::translation(centre.x, centre.y, centre.z),
            material,
        }
    }
}

/// The parry shape an object is cast against.
#[derive(Debug, Clone, Copy)]
enum Collider {
    Cuboid(Cuboid),
    Cylinder(Cylinder),
}

/// Per-object data precomputed for ray casting.
#[allow(non_snake_case)]
#[derive(Debug, Clone)]
struct Compiled {
    collider: Collider,
    T_object_world: Isometry3<f64>,
    aabb_min: Point3<f64>,
    aabb_max: Point3<f64>,
}

/// Where a ray met the scene.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// Ray parameter of the hit: point = origin + t * dir (units of `dir`).
    pub t: f64,
    /// Hit point, world frame.
    pub point_world: Point3<f64>,
    /// Hit point, frame of the object that was hit (where its texture is evaluated).
    pub point_object: Point3<f64>,
    /// Unit surface normal, world frame.
    pub normal_world: Vector3<f64>,
    /// Index of the object hit, in [`Scene::objects`].
    pub object: usize,
}

/// A set of textured objects and a fixed directional light.
#[derive(Debug, Clone)]
pub struct Scene {
    objects: Vec<SceneObject>,
    compiled: Vec<Compiled>,
    /// Unit vector pointing towards the light, world frame.
    light_dir_world: Unit<Vector3<f64>>,
    /// Fraction of the brightness that does not depend on the light (0..1).
    ambient: f64,
}

impl Default for Scene {
    fn default() -> Self {
        Self::new()
    }
}

impl Scene {
    /// An empty scene lit from above and slightly in front (world y points down).
    pub fn new() -> Self {
        Self {
            objects: Vec::new(),
            compiled: Vec::new(),
            light_dir_world: Unit::new_normalize(Vector3::new(0.3, -1.0, -0.5)),
            ambient: 0.7,
        }
    }

    /// Adds an object; its sizes must be finite and positive.
    pub fn push(&mut self, object: SceneObject) -> Result<()> {
        let half = object.shape.local_half_extents();
        if !half.iter().all(|h| h.is_finite() && *h > 0.0) {
            return Err(Error::InvalidConfig(format!(
                "scene object {} has a non-positive or non-finite size {:?}",
                self.objects.len(),
                object.shape
            )));
        }
        let t = object.T_world_object;
        if !(t.translation.vector.iter().all(|v| v.is_finite()) && t.rotation.coords.iter().all(|v| v.is_finite())) {
            return Err(Error::InvalidConfig(format!("scene object {} has a non-finite pose", self.objects.len())));
        }
        let collider = match object.shape {
            ShapeKind::Cuboid { half_extents_m: h } => {
                Collider::Cuboid(Cuboid::new(PVec::new(h.x as f32, h.y as f32, h.z as f32)))
            }
            ShapeKind::Cylinder { radius_m, half_height_m } => {
                Collider::Cylinder(Cylinder::new(half_height_m as f32, radius_m as f32))
            }
        };
        let rot = t.rotation.to_rotation_matrix();
        let world_half = rot.matrix().abs() * half;
        let centre = Point3::from(t.translation.vector);
        self.compiled.push(Compiled {
            collider,
            T_object_world: t.inverse(),
            aabb_min: centre - world_half,
            aabb_max: centre + world_half,
        });
        self.objects.push(object);
        Ok(())
    }

    /// The objects, in the order they were added.
    pub fn objects(&self) -> &[SceneObject] {
        &self.objects
    }

    /// Unit vector towards the light, world frame.
    pub fn light_dir_world(&self) -> Unit<Vector3<f64>> {
        self.light_dir_world
    }

    /// The same scene with every pose (and the light) re-expressed by `T_new_world`.
    #[allow(non_snake_case)]
    pub fn transformed(&self, T_new_world: &Isometry3<f64>) -> Result<Self> {
        let mut out = Self {
            objects: Vec::with_capacity(self.objects.len()),
            compiled: Vec::with_capacity(self.objects.len()),
            light_dir_world: Unit::new_normalize(T_new_world.rotation * self.light_dir_world.into_inner()),
            ambient: self.ambient,
        };
        for o in &self.objects {
            let mut moved = o.clone();
            moved.T_world_object = T_new_world * o.T_world_object;
            out.push(moved)?;
        }
        Ok(out)
    }

    /// The nearest hit of the ray `origin + t * dir`, `0 < t <= max_t` (`dir` need not be unit).
    pub fn cast_ray(&self, origin: &Point3<f64>, dir: &Vector3<f64>, max_t: f64) -> Option<Hit> {
        self.cast_ray_among(0..self.compiled.len(), origin, dir, max_t)
    }

    /// The objects a camera at `T_world_camera` with image size and intrinsics of `rig` can
    /// see (bounding box inside the viewing frustum), nearest bounding box first: casting
    /// against them in this order lets near hits prune far objects early.
    #[allow(non_snake_case)]
    pub(crate) fn view_candidates(&self, rig: &StereoRig, T_world_camera: &Isometry3<f64>) -> Vec<usize> {
        let (w, h) = (f64::from(rig.width), f64::from(rig.height));
        let (x0, x1) = ((-0.5 - rig.cx) / rig.fx, (w - 0.5 - rig.cx) / rig.fx);
        let (y0, y1) = ((-0.5 - rig.cy) / rig.fy, (h - 0.5 - rig.cy) / rig.fy);
        let (y0, y1) = (y0.min(y1), y0.max(y1));
        // Inward normals of the frustum's side planes and its z >= 0 plane, camera frame.
        let normals = [
            Vector3::new(1.0, 0.0, -x0),
            Vector3::new(-1.0, 0.0, x1),
            Vector3::new(0.0, 1.0, -y0),
            Vector3::new(0.0, -1.0, y1),
            Vector3::new(0.0, 0.0, 1.0),
        ]
        .map(|n| T_world_camera.rotation * n);
        let eye = Point3::from(T_world_camera.translation.vector);
        let mut seen: Vec<(f64, usize)> = self
            .compiled
            .iter()
            .enumerate()
            .filter(|(_, c)| {
                normals.iter().all(|n| {
                    // The box corner farthest along n (the "positive vertex").
                    let p = Point3::new(
                        if n.x >= 0.0 { c.aabb_max.x } else { c.aabb_min.x },
                        if n.y >= 0.0 { c.aabb_max.y } else { c.aabb_min.y },
                        if n.z >= 0.0 { c.aabb_max.z } else { c.aabb_min.z },
                    );
                    n.dot(&(p - eye)) >= -1e-9
                })
            })
            .map(|(i, c)| {
                let nearest =
                    eye.coords.zip_zip_map(&c.aabb_min.coords, &c.aabb_max.coords, |e, lo, hi| e.clamp(lo, hi));
                ((nearest - eye.coords).norm(), i)
            })
            .collect();
        seen.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        seen.into_iter().map(|(_, i)| i).collect()
    }

    /// [`Scene::cast_ray`] restricted to the objects `candidates` (indices, tried in order).
    pub(crate) fn cast_ray_among(
        &self,
        candidates: impl IntoIterator<Item = usize>,
        origin: &Point3<f64>,
        dir: &Vector3<f64>,
        max_t: f64,
    ) -> Option<Hit> {
        let inv_dir = Vector3::new(1.0 / dir.x, 1.0 / dir.y, 1.0 / dir.z);
        let mut best: Option<(f64, usize, Vector3<f64>)> = None;
        for index in candidates {
            let Some(c) = self.compiled.get(index) else { continue };
            let limit = best.map_or(max_t, |b| b.0);
            if !ray_hits_aabb(origin, &inv_dir, &c.aabb_min, &c.aabb_max, limit) {
                continue;
            }
            let o = c.T_object_world * origin;
            let d = c.T_object_world.rotation * dir;
            let hit = match &c.collider {
                Collider::Cuboid(s) => {
                    let ray = Ray::new(
                        PVec::new(o.x as f32, o.y as f32, o.z as f32),
                        PVec::new(d.x as f32, d.y as f32, d.z as f32),
                    );
                    s.cast_local_ray_and_get_normal(&ray, limit as f32, false).map(|h| {
                        let n = Vector3::new(f64::from(h.normal.x), f64::from(h.normal.y), f64::from(h.normal.z));
                        (f64::from(h.time_of_impact), n)
                    })
                }
                // parry casts rays on cylinders with GJK, to about 1e-4 m and at several times
                // the cost of a box: an exact f64 intersection is both faster and exact.
                Collider::Cylinder(s) => {
                    let (r, hh) = (f64::from(s.radius), f64::from(s.half_height));
                    cylinder_ray(&o, &d, r, hh).map(|t| (t, cylinder_normal(&(o + d * t), hh)))
                }
            };
            if let Some((t, n)) = hit
                && t > 0.0
                && t <= limit
            {
                best = Some((t, index, n));
            }
        }
        let (t, object, normal_object) = best?;
        let compiled = self.compiled.get(object)?;
        let point_world = origin + dir * t;
        let point_object = compiled.T_object_world * point_world;
        let n = compiled.T_object_world.rotation.inverse() * normal_object;
        let normal_world = n.try_normalize(1e-12).unwrap_or_else(|| -dir.normalize());
        Some(Hit { t, point_world, point_object, normal_world, object })
    }

    /// Distance in metres from a world point to the surface of object `index` (parry point
    /// projection, independent of the ray cast); `None` for a bad index.
    pub fn distance_to_surface(&self, index: usize, point_world: &Point3<f64>) -> Option<f64> {
        let c = self.compiled.get(index)?;
        let p = c.T_object_world * point_world;
        let p = PVec::new(p.x as f32, p.y as f32, p.z as f32);
        let proj = match &c.collider {
            Collider::Cuboid(s) => s.project_local_point(p, false),
            Collider::Cylinder(s) => s.project_local_point(p, false),
        };
        Some(f64::from((proj.point - p).length()))
    }

    /// Colour of a hit seen with one pixel covering `footprint_m` metres: the material's
    /// texture times a mild Lambertian term.
    pub fn shade(&self, hit: &Hit, footprint_m: f64) -> Rgb {
        let Some(object) = self.objects.get(hit.object) else {
            return [0.0; 3];
        };
        let p = hit.point_object;
        let albedo = object.material.colour_at([p.x, p.y, p.z], footprint_m);
        let lambert = hit.normal_world.dot(&self.light_dir_world).abs();
        let light = self.ambient + (1.0 - self.ambient) * lambert;
        albedo.map(|a| (a * light).clamp(0.0, 1.0))
    }
}

/// The first intersection (t > 0) of the ray `o + t d` with the surface of a y-axis cylinder of
/// radius `r` and half height `hh`, object frame, exact in f64.
fn cylinder_ray(o: &Point3<f64>, d: &Vector3<f64>, r: f64, hh: f64) -> Option<f64> {
    let mut best: Option<f64> = None;
    let mut consider = |t: f64| {
        if t.is_finite() && t > 1e-12 && best.is_none_or(|b| t < b) {
            best = Some(t);
        }
    };
    // Side: (ox + t dx)^2 + (oz + t dz)^2 = r^2 with |y| <= hh.
    let a = d.x * d.x + d.z * d.z;
    if a > 0.0 {
        let b = o.x * d.x + o.z * d.z;
        let c = o.x * o.x + o.z * o.z - r * r;
        let disc = b * b - a * c;
        if disc >= 0.0 {
            // Numerically stable pair of roots.
            let q = -(b + b.signum() * disc.sqrt());
            let second = if q != 0.0 { c / q } else { -b / a };
            for t in [q / a, second] {
                if (o.y + t * d.y).abs() <= hh {
                    consider(t);
                }
            }
        }
    }
    // Caps: y = +-hh with x^2 + z^2 <= r^2.
    if d.y != 0.0 {
        for y in [hh, -hh] {
            let t = (y - o.y) / d.y;
            let (x, z) = (o.x + t * d.x, o.z + t * d.z);
            if x * x + z * z <= r * r {
                consider(t);
            }
        }
    }
    best
}

/// Outward normal of a y-axis cylinder at surface point `p` (object frame).
fn cylinder_normal(p: &Point3<f64>, hh: f64) -> Vector3<f64> {
    let radial = Vector3::new(p.x, 0.0, p.z);
    let radial_norm = radial.norm();
    if p.y.abs() >= hh * (1.0 - 1e-7) || radial_norm == 0.0 {
        Vector3::new(0.0, p.y.signum(), 0.0)
    } else {
        radial / radial_norm
    }
}

/// Slab test: does the ray enter the box before `max_t`? NaN cases count as a hit (the exact
/// cast decides).
fn ray_hits_aabb(o: &Point3<f64>, inv_dir: &Vector3<f64>, min: &Point3<f64>, max: &Point3<f64>, max_t: f64) -> bool {
    let mut t_enter = 0.0f64;
    let mut t_exit = max_t;
    for k in 0..3 {
        let t1 = (min[k] - o[k]) * inv_dir[k];
        let t2 = (max[k] - o[k]) * inv_dir[k];
        t_enter = t_enter.max(t1.min(t2));
        t_exit = t_exit.min(t1.max(t2));
    }
    // Tolerance for f32 round-off of the exact cast near box faces.
    t_enter <= t_exit * (1.0 + 1e-6) + 1e-6
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn material() -> Material {
        Material::random(&mut rand_chacha::ChaCha8Rng::seed_from_u64(3))
    }

    #[test]
    fn ray_hits_box_face_at_hand_computed_distance() {
        let mut scene = Scene::new();
        scene.push(SceneObject::cuboid(Point3::new(0.0, 0.0, 5.0), Vector3::new(2.0, 2.0, 1.0), material())).unwrap();
        let hit = scene.cast_ray(&Point3::origin(), &Vector3::new(0.1, 0.0, 1.0), 100.0).unwrap();
        // Front face at z = 4.5; the direction has z = 1 so t = 4.5.
        assert!((hit.t - 4.5).abs() < 1e-5, "{}", hit.t);
        assert!((hit.point_world - Point3::new(0.45, 0.0, 4.5)).norm() < 1e-5);
        assert!((hit.normal_world - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-6);
        assert!(scene.cast_ray(&Point3::origin(), &Vector3::new(0.0, 0.0, -1.0), 100.0).is_none());
    }

    #[test]
    fn nearest_of_two_objects_wins_and_cylinder_distance_is_exact() {
        let mut scene = Scene::new();
        scene.push(SceneObject::cuboid(Point3::new(0.0, 0.0, 6.0), Vector3::new(4.0, 4.0, 0.2), material())).unwrap();
        scene.push(SceneObject::vertical_cylinder(Point3::new(0.0, 0.0, 3.0), 0.5, 2.0, material())).unwrap();
        let hit = scene.cast_ray(&Point3::origin(), &Vector3::new(0.0, 0.0, 1.0), 100.0).unwrap();
        assert_eq!(hit.object, 1);
        assert!((hit.t - 2.5).abs() < 1e-4, "{}", hit.t);
        // A ray past the cylinder's side reaches the wall at z = 5.9.
        let hit = scene.cast_ray(&Point3::origin(), &Vector3::new(0.3, 0.0, 1.0), 100.0).unwrap();
        assert_eq!(hit.object, 0);
        assert!((hit.t - 5.9).abs() < 1e-5);
        let d = scene.distance_to_surface(1, &Point3::new(1.5, 0.0, 3.0)).unwrap();
        assert!((d - 1.0).abs() < 1e-6, "{d}");
    }

    #[test]
    fn bad_sizes_are_rejected() {
        let mut scene = Scene::new();
        let bad = SceneObject::cuboid(Point3::origin(), Vector3::new(1.0, 0.0, 1.0), material());
        assert!(scene.push(bad).is_err());
    }
}
