//! Built-in scenes replicating the experiments of the original stereo-ICP work (an indoor
//! robot with a 0.12 m stereo camera, scene 1-6 m away), plus a corridor.
//!
//! World frame = first camera frame: x right, y down (floor at y = +1 m, ceiling at y = -1.5 m),
//! z forward.

use std::f64::consts::TAU;

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use slam_camera::{Pose, StereoRig};

use crate::error::{Error, Result};
use crate::scene::{Scene, SceneObject};
use crate::sequence::{RenderSettings, Sequence};
use crate::texture::Material;

/// Height of the camera above the floor, metres (the floor is the plane y = +this).
pub const CAMERA_HEIGHT_M: f64 = 1.0;
/// Height of the ceiling above the camera, metres (the ceiling is the plane y = -this).
pub const CEILING_ABOVE_CAMERA_M: f64 = 1.5;
const WALL_THICKNESS_M: f64 = 0.2;

/// Settings shared by all presets.
#[derive(Debug, Clone, PartialEq)]
pub struct SimConfig {
    /// Image width, pixels (the focal length scales with it: 500 px at 640).
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Number of frames, overriding the preset's own count (the path stays the same).
    pub frames: Option<usize>,
    /// Gaussian image noise, standard deviation in 8-bit grey levels.
    pub noise_sigma: f64,
    /// Seed of the scene layout, textures and image noise.
    pub seed: u64,
    /// Stereo baseline, metres.
    pub baseline_m: f64,
    /// Whether frames carry the right-view occlusion mask.
    pub occlusion_mask: bool,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            width: 640,
            height: 480,
            frames: None,
            noise_sigma: 1.5,
            seed: 42,
            baseline_m: 0.12,
            occlusion_mask: false,
        }
    }
}

impl SimConfig {
    /// The rig of this configuration: fx = fy = 500 px * width / 640, principal point at the
    /// image centre ((w - 1) / 2, (h - 1) / 2), the configured baseline.
    pub fn rig(&self) -> Result<StereoRig> {
        if self.width == 0 || self.height == 0 {
            return Err(Error::ZeroImageSize { width: self.width, height: self.height });
        }
        let f = 500.0 * f64::from(self.width) / 640.0;
        let cx = (f64::from(self.width) - 1.0) / 2.0;
        let cy = (f64::from(self.height) - 1.0) / 2.0;
        Ok(StereoRig::new(f, f, cx, cy, self.baseline_m, self.width, self.height)?)
    }

    fn frames_or(&self, default: usize) -> Result<usize> {
        match self.frames {
            Some(0) => Err(Error::InvalidConfig("frames must be at least 1".into())),
            Some(n) => Ok(n),
            None => Ok(default),
        }
    }

    fn settings(&self) -> RenderSettings {
        RenderSettings {
            noise_sigma: self.noise_sigma,
            noise_seed: self.seed ^ 0xA5A5_5A5A,
            frame_interval_s: 0.1,
            occlusion_mask: self.occlusion_mask,
        }
    }
}

/// The built-in scenes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Preset {
    /// 2.0 m sideways (camera +x) in 76 frames, facing a furnished wall 6 m away.
    Lateral,
    /// 1.5 m forward (camera +z) in 60 frames towards a furnished wall.
    Frontal,
    /// Two laps of a 3 m diameter circle looking outward at a furnished room, 181 frames
    /// (4 degrees and 10.5 cm per frame); frames 0, 90 and 180 share a pose.
    Circle,
    /// 5 m forward in 101 frames along a 2 m wide, 24 m long corridor (degenerate for ICP).
    Corridor,
}

impl Preset {
    /// Every preset, in a fixed order.
    pub const ALL: [Preset; 4] = [Preset::Lateral, Preset::Frontal, Preset::Circle, Preset::Corridor];

    /// The preset's name, as [`Preset::from_name`] parses it.
    pub fn name(self) -> &'static str {
        match self {
            Self::Lateral => "lateral",
            Self::Frontal => "frontal",
            Self::Circle => "circle",
            Self::Corridor => "corridor",
        }
    }

    /// Parses "lateral", "frontal", "circle" or "corridor" (case-insensitive).
    pub fn from_name(name: &str) -> Result<Self> {
        let wanted = name.trim().to_ascii_lowercase();
        Self::ALL.into_iter().find(|p| p.name() == wanted).ok_or_else(|| Error::UnknownPreset {
            name: name.to_string(),
            valid: Self::ALL.map(Preset::name).join(", "),
        })
    }

    /// Number of frames when [`SimConfig::frames`] does not override it.
    pub fn default_frames(self) -> usize {
        match self {
            Self::Lateral => 76,
            Self::Frontal => 60,
            Self::Circle => 181,
            Self::Corridor => 101,
        }
    }

    /// Builds the preset's sequence.
    pub fn sequence(self, config: &SimConfig) -> Result<Sequence> {
        match self {
            Self::Lateral => lateral(config),
            Self::Frontal => frontal(config),
            Self::Circle => circle(config),
            Self::Corridor => corridor(config),
        }
    }
}

impl std::str::FromStr for Preset {
    type Err = Error;

    fn from_str(s: &str) -> Result<Self> {
        Self::from_name(s)
    }
}

impl std::fmt::Display for Preset {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Fractions 0..=1 of the path for `n` frames (a single frame sits at the start).
fn path_fractions(n: usize) -> impl Iterator<Item = f64> {
    let steps = n.saturating_sub(1).max(1) as f64;
    (0..n).map(move |i| i as f64 / steps)
}

/// `lateral`: the camera slides 2.0 m to its right facing a wall 6 m away with furniture
/// 2.2-5 m away.
pub fn lateral(config: &SimConfig) -> Result<Sequence> {
    let rig = config.rig()?;
    let n = config.frames_or(Preset::Lateral.default_frames())?;
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed ^ 0x1A7E_0001);
    let mut scene = Scene::new();
    add_room(&mut scene, &mut rng, (-4.5, 6.5), (-3.0, 6.0))?;
    add_furniture(&mut scene, &mut rng, 12, &|rng: &mut ChaCha8Rng| {
        Point3::new(rng.random_range(-2.8..4.8), 0.0, rng.random_range(2.2..5.2))
    })?;
    let poses: Vec<Pose> = path_fractions(n).map(|s| Isometry3::translation(2.0 * s, 0.0, 0.0)).collect();
    Sequence::new(Preset::Lateral.name(), rig, scene, &poses, config.settings())
}

/// `frontal`: the camera moves 1.5 m forward towards a wall 7.5 m away with furniture
/// 3.2-6.5 m away (at least 1.2 m ahead at the end).
pub fn frontal(config: &SimConfig) -> Result<Sequence> {
    let rig = config.rig()?;
    let n = config.frames_or(Preset::Frontal.default_frames())?;
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed ^ 0xF2_0002);
    let mut scene = Scene::new();
    add_room(&mut scene, &mut rng, (-3.5, 3.5), (-3.0, 7.5))?;
    add_furniture(&mut scene, &mut rng, 10, &|rng: &mut ChaCha8Rng| {
        Point3::new(rng.random_range(-2.6..2.6), 0.0, rng.random_range(3.2..6.5))
    })?;
    let poses: Vec<Pose> = path_fractions(n).map(|s| Isometry3::translation(0.0, 0.0, 1.5 * s)).collect();
    Sequence::new(Preset::Frontal.name(), rig, scene, &poses, config.settings())
}

/// Radius of the `circle` path, metres.
pub const CIRCLE_RADIUS_M: f64 = 1.5;

/// `circle`: two laps of a 3 m diameter circle, the camera looking outward (away from the
/// centre) at the walls of a 9 x 9 m room and objects 3.0-3.7 m from the centre.
pub fn circle(config: &SimConfig) -> Result<Sequence> {
    let rig = config.rig()?;
    let n = config.frames_or(Preset::Circle.default_frames())?;
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed ^ 0xC1C1_0003);
    let r = CIRCLE_RADIUS_M;
    let centre = Vector3::new(0.0, 0.0, -r);
    let mut scene = Scene::new();
    add_room(&mut scene, &mut rng, (centre.x - 4.5, centre.x + 4.5), (centre.z - 4.5, centre.z + 4.5))?;
    add_furniture(&mut scene, &mut rng, 14, &move |rng: &mut ChaCha8Rng| {
        let a = rng.random_range(0.0..TAU);
        let d = rng.random_range(3.0..3.7);
        Point3::new(centre.x + d * a.sin(), 0.0, centre.z + d * a.cos())
    })?;
    let poses: Vec<Pose> = path_fractions(n)
        .map(|s| {
            let theta = 2.0 * TAU * s;
            let position = centre + r * Vector3::new(theta.sin(), 0.0, theta.cos());
            Isometry3::from_parts(
                Translation3::from(position),
                UnitQuaternion::from_axis_angle(&Vector3::y_axis(), theta),
            )
        })
        .collect();
    Sequence::new(Preset::Circle.name(), rig, scene, &poses, config.settings())
}

/// `corridor`: 5 m forward along a corridor 2 m wide and 2.5 m high ending in a wall 24 m
/// ahead: long parallel walls, little to fix the motion along them.
pub fn corridor(config: &SimConfig) -> Result<Sequence> {
    let rig = config.rig()?;
    let n = config.frames_or(Preset::Corridor.default_frames())?;
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed ^ 0xC022_0004);
    let mut scene = Scene::new();
    add_room(&mut scene, &mut rng, (-1.0, 1.0), (-2.0, 24.0))?;
    let poses: Vec<Pose> = path_fractions(n).map(|s| Isometry3::translation(0.0, 0.0, 5.0 * s)).collect();
    Sequence::new(Preset::Corridor.name(), rig, scene, &poses, config.settings())
}

/// Floor, ceiling and four walls whose inner faces bound `x` and `z` (metres).
fn add_room(scene: &mut Scene, rng: &mut ChaCha8Rng, x: (f64, f64), z: (f64, f64)) -> Result<()> {
    let t = WALL_THICKNESS_M;
    let (floor_y, ceil_y) = (CAMERA_HEIGHT_M, -CEILING_ABOVE_CAMERA_M);
    let (mx, my, mz) = (0.5 * (x.0 + x.1), 0.5 * (floor_y + ceil_y), 0.5 * (z.0 + z.1));
    let (sx, sy, sz) = (x.1 - x.0 + 2.0 * t, floor_y - ceil_y + 2.0 * t, z.1 - z.0 + 2.0 * t);
    let slabs = [
        (Point3::new(mx, floor_y + 0.5 * t, mz), Vector3::new(sx, t, sz)),
        (Point3::new(mx, ceil_y - 0.5 * t, mz), Vector3::new(sx, t, sz)),
        (Point3::new(x.0 - 0.5 * t, my, mz), Vector3::new(t, sy, sz)),
        (Point3::new(x.1 + 0.5 * t, my, mz), Vector3::new(t, sy, sz)),
        (Point3::new(mx, my, z.0 - 0.5 * t), Vector3::new(sx, sy, t)),
        (Point3::new(mx, my, z.1 + 0.5 * t), Vector3::new(sx, sy, t)),
    ];
    for (centre, size) in slabs {
        scene.push(SceneObject::cuboid(centre, size, Material::random(rng)))?;
    }
    Ok(())
}

/// `count` boxes and cylinders standing on the floor around points drawn by `place` (only
/// x and z of the drawn point are used).
fn add_furniture(
    scene: &mut Scene,
    rng: &mut ChaCha8Rng,
    count: usize,
    place: &dyn Fn(&mut ChaCha8Rng) -> Point3<f64>,
) -> Result<()> {
    let floor_y = CAMERA_HEIGHT_M;
    for k in 0..count {
        let at = place(rng);
        let material = Material::random(rng);
        if k % 3 == 2 {
            let radius = rng.random_range(0.12..0.3);
            let height = rng.random_range(0.8..CAMERA_HEIGHT_M + CEILING_ABOVE_CAMERA_M);
            let centre = Point3::new(at.x, floor_y - 0.5 * height, at.z);
            scene.push(SceneObject::vertical_cylinder(centre, radius, height, material))?;
        } else {
            let size = Vector3::new(rng.random_range(0.3..0.7), rng.random_range(0.4..1.6), rng.random_range(0.3..0.7));
            let yaw = rng.random_range(-0.6..0.6);
            let centre = Vector3::new(at.x, floor_y - 0.5 * size.y, at.z);
            let mut object = SceneObject::cuboid(Point3::origin(), size, material);
            object.T_world_object = Isometry3::from_parts(
                Translation3::from(centre),
                UnitQuaternion::from_axis_angle(&Vector3::y_axis(), yaw),
            );
            scene.push(object)?;
        }
    }
    Ok(())
}
