//! Navigation queries against a known scene.

use nalgebra::{Isometry3, Point3, Vector3};

use super::*;

/// A solid 2 m cube of points spanning [0, 2]^3, 10 cm apart (voxel centres of a 10 cm grid).
fn solid_cube() -> Vec<Point3<f32>> {
    let mut pts = Vec::new();
    for i in 0..20 {
        for j in 0..20 {
            for k in 0..20 {
                pts.push(Point3::new(i as f32 * 0.1 + 0.05, j as f32 * 0.1 + 0.05, k as f32 * 0.1 + 0.05));
            }
        }
    }
    pts
}

/// A wall at z in [5.0, 5.1], x and y in [-3, 3].
fn wall() -> Vec<Point3<f32>> {
    let mut pts = Vec::new();
    for i in -30..30 {
        for j in -30..30 {
            pts.push(Point3::new(i as f32 * 0.1 + 0.05, j as f32 * 0.1 + 0.05, 5.05));
        }
    }
    pts
}

#[test]
fn robot_collides_inside_the_box_and_not_outside() {
    let map = NavigationMap::from_points(&solid_cube(), 0.1).unwrap();
    let shapes = [
        RobotShape::Cuboid { half_extents_m: [0.3, 0.2, 0.4] },
        RobotShape::Cylinder { half_height_m: 0.5, radius_m: 0.3 },
        RobotShape::Capsule { half_height_m: 0.4, radius_m: 0.25 },
    ];
    for shape in &shapes {
        let inside = Isometry3::translation(1.0, 1.0, 1.0);
        assert!(map.in_collision(shape, &inside).unwrap(), "{shape:?} inside");
        let outside = Isometry3::translation(4.0, 1.0, 1.0);
        assert!(!map.in_collision(shape, &outside).unwrap(), "{shape:?} outside");
        // Just touching the face x = 2 from outside (0.05 m gap) is free; 0.05 m overlap is not.
        let r = match shape {
            RobotShape::Cuboid { half_extents_m } => half_extents_m[0] as f64,
            RobotShape::Cylinder { radius_m, .. } | RobotShape::Capsule { radius_m, .. } => *radius_m as f64,
        };
        assert!(!map.in_collision(shape, &Isometry3::translation(2.0 + r + 0.05, 1.0, 1.0)).unwrap());
        assert!(map.in_collision(shape, &Isometry3::translation(2.0 + r - 0.05, 1.0, 1.0)).unwrap());
    }
    // Orientation matters: a long thin box turned by 90° about y reaches the cube.
    let stick = RobotShape::Cuboid { half_extents_m: [0.05, 0.05, 1.0] };
    let beside = Isometry3::translation(2.6, 1.0, 1.0);
    assert!(!map.in_collision(&stick, &beside).unwrap());
    let turned = beside * Isometry3::rotation(Vector3::y() * std::f64::consts::FRAC_PI_2);
    assert!(map.in_collision(&stick, &turned).unwrap());
    assert!(map.in_collision(&RobotShape::Cylinder { half_height_m: 0.0, radius_m: 1.0 }, &beside).is_err());
}

#[test]
fn ray_cast_distance_equals_the_wall_distance() {
    let map = NavigationMap::from_points(&wall(), 0.1).unwrap();
    let origin = Point3::new(0.3, -0.2, 1.0);
    let t = map.cast_ray(&origin, &Vector3::z(), 100.0).unwrap();
    assert!((t - 4.0).abs() < 1e-4, "{t}");
    // Oblique in x-z (hits at x = 2.3, inside the wall): path length 4 * sqrt(1.25).
    let t = map.cast_ray(&origin, &Vector3::new(0.5, 0.0, 1.0), 100.0).unwrap();
    assert!((t - 4.0 * 1.25f32.sqrt()).abs() < 1e-3, "{t}");
    assert!(map.cast_ray(&origin, &-Vector3::z(), 100.0).is_none());
    assert!(map.cast_ray(&origin, &Vector3::z(), 3.0).is_none());
}

#[test]
fn range_image_sees_the_wall_at_its_depth() {
    let map = NavigationMap::from_points(&wall(), 0.1).unwrap();
    let cam = RangeCamera { width: 21, height: 11, fx: 20.0, fy: 20.0, cx: 10.0, cy: 5.0, max_range_m: 50.0 };
    let pose = Isometry3::translation(0.0, 0.0, 1.0);
    let img = map.range_image(&cam, &pose).unwrap();
    for v in 0..11 {
        for u in 0..21 {
            let (x, y) = ((u as f64 - 10.0) / 20.0, (v as f64 - 5.0) / 20.0);
            let expected = 4.0 * (1.0 + x * x + y * y).sqrt();
            let got = img[v * 21 + u] as f64;
            assert!((got - expected).abs() < 1e-3, "pixel ({u},{v}): {got} vs {expected}");
        }
    }
    // Looking away: nothing.
    let back = pose * Isometry3::rotation(Vector3::y() * std::f64::consts::PI);
    assert!(map.range_image(&cam, &back).unwrap().iter().all(|r| r.is_nan()));
}
