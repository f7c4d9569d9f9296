//! Integer voxel keys and a fast hasher for voxel-hashed maps.

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

use nalgebra::Point3;

/// Integer voxel coordinates `floor(p / voxel_m)`.
pub type VoxelKey = [i32; 3];

/// The key of the voxel containing `p` (coordinates clamped to the `i32` range).
#[inline]
pub fn voxel_key(p: &Point3<f32>, inv_voxel_m: f32) -> VoxelKey {
    // `as` saturates for out-of-range floats; NaN maps to 0 (callers filter non-finite points).
    [(p.x * inv_voxel_m).floor() as i32, (p.y * inv_voxel_m).floor() as i32, (p.z * inv_voxel_m).floor() as i32]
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
