//! Scalar types of binary point cloud bodies and their decoding.

/// A fixed-size numeric type as PLY and PCD headers name it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    I64,
    U64,
    F32,
    F64,
}

impl Scalar {
    /// Size in bytes.
    pub(crate) fn size(self) -> usize {
        match self {
            Self::I8 | Self::U8 => 1,
            Self::I16 | Self::U16 => 2,
            Self::I32 | Self::U32 | Self::F32 => 4,
            Self::I64 | Self::U64 | Self::F64 => 8,
        }
    }

    /// Whether the type is floating point.
    pub(crate) fn is_float(self) -> bool {
        matches!(self, Self::F32 | Self::F64)
    }

    /// Decodes one value at the start of `b` (`None` when `b` is too short).
    #[inline]
    pub(crate) fn read(self, b: &[u8], big_endian: bool) -> Option<f64> {
        macro_rules! get {
            ($t:ty, $n:expr) => {{
                let arr: [u8; $n] = b.get(..$n)?.try_into().ok()?;
                if big_endian { <$t>::from_be_bytes(arr) } else { <$t>::from_le_bytes(arr) }
            }};
        }
        Some(match self {
            Self::I8 => f64::from(get!(i8, 1)),
            Self::U8 => f64::from(get!(u8, 1)),
            Self::I16 => f64::from(get!(i16, 2)),
            Self::U16 => f64::from(get!(u16, 2)),
            Self::I32 => f64::from(get!(i32, 4)),
            Self::U32 => f64::from(get!(u32, 4)),
            Self::I64 => get!(i64, 8) as f64,
            Self::U64 => get!(u64, 8) as f64,
            Self::F32 => f64::from(get!(f32, 4)),
            Self::F64 => get!(f64, 8),
        })
    }

    /// Decodes one value as raw 32-bit pattern (for packed `rgb` fields); `None` unless 4 bytes.
    #[inline]
    pub(crate) fn read_bits32(self, b: &[u8], big_endian: bool) -> Option<u32> {
        if self.size() != 4 {
            return None;
        }
        let arr: [u8; 4] = b.get(..4)?.try_into().ok()?;
        Some(if big_endian { u32::from_be_bytes(arr) } else { u32::from_le_bytes(arr) })
    }
}

/// Converts a colour channel value to 8 bits: integers are clamped, floats in `[0, 1]` scaled.
pub(crate) fn colour_channel(value: f64, ty: Scalar) -> u8 {
    let v = if ty.is_float() && value <= 1.0 { value * 255.0 } else { value };
    v.round().clamp(0.0, 255.0) as u8
}
