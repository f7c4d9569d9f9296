//! Integer voxel keys and a fast hasher for voxel-hashed maps.

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

use nalgebra::Point3;

/// Integer voxel coordinates `floor(p / voxel_m)`.
pub type VoxelKey = [i32; 3];

/// The key of the voxel containing `p` (coordinates clamped to the `i32` range), on the voxels
/// slam-cloud's downsampling uses (a point on a decimal voxel boundary falls into the voxel at
/// it), so that a frame keyed on the map's grid and the map agree on every voxel.
#[inline]
pub fn voxel_key(p: &Point3<f32>, inv_voxel_m: f32) -> VoxelKey {
    // `as` saturates for out-of-range floats; NaN maps to 0 (callers filter non-finite points).
    let axis = |v: f32| slam_cloud::voxel::voxel_coordinate(v, inv_voxel_m).floor() as i32;
    [axis(p.x), axis(p.y), axis(p.z)]
}

/// Centre of a voxel, metres.
#[inline]
pub fn voxel_center(key: &VoxelKey, voxel_m: f32) -> Point3<f32> {
    Point3::new((key[0] as f32 + 0.5) * voxel_m, (key[1] as f32 + 0.5) * voxel_m, (key[2] as f32 + 0.5) * voxel_m)
}

/// A multiplicative hasher for integer keys (the default SipHash is several times slower).
#[derive(Debug, Default, Clone, Copy)]
pub struct VoxelHasher(u64);

impl Hasher for VoxelHasher {
    #[inline]
    fn finish(&self) -> u64 {
        self.0
    }

    #[inline]
    fn write(&mut self, bytes: &[u8]) {
        for b in bytes {
            self.write_u64(u64::from(*b));
        }
    }

    #[inline]
    fn write_i32(&mut self, v: i32) {
        self.write_u64(v as u32 as u64);
    }

    #[inline]
    fn write_u64(&mut self, v: u64) {
        self.0 = (self.0.rotate_left(5) ^ v).wrapping_mul(0x51_7c_c1_b7_27_22_0a_95);
    }

    #[inline]
    fn write_usize(&mut self, v: usize) {
        self.write_u64(v as u64);
    }
}

/// A hash map keyed by voxel.
pub type VoxelHashMap<V> = HashMap<VoxelKey, V, BuildHasherDefault<VoxelHasher>>;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn map_keys_are_the_downsampling_voxels() {
        // Millimetre-rounded coordinates against 15 cm voxels put points exactly on voxel
        // boundaries; the map's keys and slam-cloud's downsampling must group them alike.
        let positions: Vec<Point3<f32>> = (-3000i32..3000)
            .map(|i| {
                let mm = |k: i32| format!("{:.3}", f64::from(k) / 1000.0).parse::<f32>().unwrap();
                Point3::new(mm(i), mm((i * 7) % 3001), mm((i * 13) % 2999))
            })
            .collect();
        let voxel = 0.15f32;
        let keys: std::collections::BTreeSet<VoxelKey> = positions.iter().map(|p| voxel_key(p, 1.0 / voxel)).collect();
        let exact: std::collections::BTreeSet<[i32; 3]> = positions
            .iter()
            .map(|p| [p.x, p.y, p.z].map(|v| ((f64::from(v) * 1000.0).round() as i32).div_euclid(150)))
            .collect();
        assert_eq!(keys, exact);
        let downsampled = slam_cloud::voxel::voxel_centroids(&positions, voxel).unwrap();
        assert_eq!(downsampled.len(), keys.len());
        for c in &downsampled {
            assert!(keys.contains(&voxel_key(c, 1.0 / voxel)), "centroid {c:?} outside the map's voxels");
        }
    }
}
