//! CDR (XCDR1) serialisation as ROS 2 uses it: a 4-byte encapsulation header (`00 01` little
//! endian, `00 00` big endian, two option bytes), then the fields, each primitive aligned to its
//! own size relative to the start of the payload (the byte after the header).
//!
//! [`CdrReader`] decodes over a borrowed slice and never panics: every read is bounds-checked
//! and returns a [`CdrError`] naming the field. [`CdrWriter`] writes little-endian CDR.

use std::fmt;

/// A CDR decoding failure: which field, at which payload offset, and why.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CdrError {
    /// The field being read (e.g. `"Image.data"`).
    pub field: &'static str,
    /// Payload offset (bytes after the encapsulation header) where reading failed.
    pub offset: usize,
    /// What went wrong.
    pub reason: String,
}

impl fmt::Display for CdrError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "CDR field {} at payload offset {}: {}", self.field, self.offset, self.reason)
    }
}

/// Result of CDR decoding.
pub type CdrResult<T> = std::result::Result<T, CdrError>;

/// Reads CDR fields from a borrowed message buffer.
#[derive(Debug, Clone)]
pub struct CdrReader<'a> {
    payload: &'a [u8],
    pos: usize,
    little_endian: bool,
}

impl<'a> CdrReader<'a> {
    /// Parses the encapsulation header (`CDR_BE` 0x0000 / `CDR_LE` 0x0001, also the
    /// parameter-list variants 0x0002 / 0x0003 which ROS 2 never emits for plain messages).
    pub fn new(message: &'a [u8]) -> CdrResult<Self> {
        let Some((header, payload)) = message.split_first_chunk::<4>() else {
            return Err(CdrError {
                field: "encapsulation header",
                offset: 0,
                reason: format!("message is {} bytes, shorter than the 4-byte CDR header", message.len()),
            });
        };
        let little_endian = match (header[0], header[1]) {
            (0, 0) | (0, 2) => false,
            (0, 1) | (0, 3) => true,
            (a, b) => {
                return Err(CdrError {
                    field: "encapsulation header",
                    offset: 0,
                    reason: format!("unknown CDR representation 0x{a:02x}{b:02x} (expected 0x0000 or 0x0001)"),
                });
            }
        };
        Ok(Self { payload, pos: 0, little_endian })
    }

    /// Whether the payload is little endian.
    pub fn is_little_endian(&self) -> bool {
        self.little_endian
    }

    /// Current offset in the payload.
    pub fn position(&self) -> usize {
        self.pos
    }

    /// Bytes left after the current position.
    pub fn remaining(&self) -> usize {
        self.payload.len().saturating_sub(self.pos)
    }

    fn err(&self, field: &'static str, reason: impl Into<String>) -> CdrError {
        CdrError { field, offset: self.pos, reason: reason.into() }
    }

    fn align(&mut self, size: usize, field: &'static str) -> CdrResult<()> {
        let pad = (size - self.pos % size) % size;
        if self.remaining() < pad {
            return Err(self.err(field, "message ends inside alignment padding (truncated message?)"));
        }
        self.pos += pad;
        Ok(())
    }

    /// `n` raw bytes, no alignment.
    pub fn bytes(&mut self, n: usize, field: &'static str) -> CdrResult<&'a [u8]> {
        let end = self.pos.checked_add(n).filter(|&e| e <= self.payload.len()).ok_or_else(|| {
            self.err(field, format!("needs {n} bytes but only {} remain (truncated message?)", self.remaining()))
        })?;
        let out = self.payload.get(self.pos..end).ok_or_else(|| self.err(field, "out of range"))?;
        self.pos = end;
        Ok(out)
    }

    fn array<const N: usize>(&mut self, field: &'static str) -> CdrResult<[u8; N]> {
        self.align(N, field)?;
        let b = self.bytes(N, field)?;
        let mut out = [0u8; N];
        out.copy_from_slice(b);
        if !self.little_endian {
            out.reverse();
        }
        Ok(out)
    }

    /// One byte (`uint8`, `char`, `bool`).
    pub fn u8(&mut self, field: &'static str) -> CdrResult<u8> {
        Ok(self.array::<1>(field)?[0])
    }

    /// `uint16`.
    pub fn u16(&mut self, field: &'static str) -> CdrResult<u16> {
        Ok(u16::from_le_bytes(self.array(field)?))
    }

    /// `uint32`.
    pub fn u32(&mut self, field: &'static str) -> CdrResult<u32> {
        Ok(u32::from_le_bytes(self.array(field)?))
    }

    /// `int32`.
    pub fn i32(&mut self, field: &'static str) -> CdrResult<i32> {
        Ok(i32::from_le_bytes(self.array(field)?))
    }

    /// `float32`.
    pub fn f32(&mut self, field: &'static str) -> CdrResult<f32> {
        Ok(f32::from_le_bytes(self.array(field)?))
    }

    /// `float64`.
    pub fn f64(&mut self, field: &'static str) -> CdrResult<f64> {
        Ok(f64::from_le_bytes(self.array(field)?))
    }

    /// `bool` (any non-zero byte is true).
    pub fn bool(&mut self, field: &'static str) -> CdrResult<bool> {
        Ok(self.u8(field)? != 0)
    }

    /// A sequence length (`uint32`), checked against the bytes left for `element_size`-byte elements.
    pub fn sequence_len(&mut self, element_size: usize, field: &'static str) -> CdrResult<usize> {
        let n = self.u32(field)? as usize;
        if n.saturating_mul(element_size.max(1)) > self.remaining() {
            return Err(self.err(
                field,
                format!(
                    "sequence of {n} elements does not fit in the {} bytes left (corrupt length?)",
                    self.remaining()
                ),
            ));
        }
        Ok(n)
    }

    /// `string`: `uint32` length including the terminating NUL, bytes, NUL.
    pub fn string(&mut self, field: &'static str) -> CdrResult<&'a str> {
        let n = self.sequence_len(1, field)?;
        let raw = self.bytes(n, field)?;
        let text = match raw.split_last() {
            Some((0, body)) => body,
            Some(_) => raw, // tolerate a missing terminator
            None => raw,
        };
        std::str::from_utf8(text).map_err(|e| self.err(field, format!("string is not UTF-8: {e}")))
    }

    /// `uint8[]` / `byte[]`: a borrowed slice.
    pub fn byte_sequence(&mut self, field: &'static str) -> CdrResult<&'a [u8]> {
        let n = self.sequence_len(1, field)?;
        self.bytes(n, field)
    }

    /// `float64[]`.
    pub fn f64_sequence(&mut self, field: &'static str) -> CdrResult<Vec<f64>> {
        let n = self.sequence_len(8, field)?;
        (0..n).map(|_| self.f64(field)).collect()
    }

    /// `float64[N]`.
    pub fn f64_array<const N: usize>(&mut self, field: &'static str) -> CdrResult<[f64; N]> {
        let mut out = [0.0; N];
        for v in &mut out {
            *v = self.f64(field)?;
        }
        Ok(out)
    }
}

/// Writes little-endian CDR (the encapsulation header is written by [`CdrWriter::new`]).
#[derive(Debug, Clone, Default)]
pub struct CdrWriter {
    buf: Vec<u8>,
}

impl CdrWriter {
    /// Starts a message with the `CDR_LE` header.
    pub fn new() -> Self {
        Self::with_capacity(64)
    }

    /// Starts a message with room for `capacity` payload bytes.
    pub fn with_capacity(capacity: usize) -> Self {
        let mut buf = Vec::with_capacity(capacity + 4);
        buf.extend_from_slice(&[0, 1, 0, 0]);
        Self { buf }
    }

    fn align(&mut self, size: usize) {
        let pos = self.buf.len() - 4;
        let pad = (size - pos % size) % size;
        self.buf.resize(self.buf.len() + pad, 0);
    }

    /// `uint8` / `int8` / `bool` byte.
    pub fn u8(&mut self, v: u8) -> &mut Self {
        self.buf.push(v);
        self
    }

    /// `uint32`.
    pub fn u32(&mut self, v: u32) -> &mut Self {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
        self
    }

    /// `int32`.
    pub fn i32(&mut self, v: i32) -> &mut Self {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
        self
    }

    /// `float32`.
    pub fn f32(&mut self, v: f32) -> &mut Self {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
        self
    }

    /// `float64`.
    pub fn f64(&mut self, v: f64) -> &mut Self {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
        self
    }

    /// `string` (length with NUL, bytes, NUL).
    pub fn string(&mut self, s: &str) -> &mut Self {
        self.u32(s.len() as u32 + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
        self
    }

    /// `uint8[]` / `int8[]` (length, bytes).
    pub fn bytes(&mut self, data: &[u8]) -> &mut Self {
        self.u32(data.len() as u32);
        self.buf.extend_from_slice(data);
        self
    }

    /// A sequence length prefix.
    pub fn sequence_len(&mut self, n: usize) -> &mut Self {
        self.u32(n as u32)
    }

    /// The finished message.
    pub fn finish(self) -> Vec<u8> {
        self.buf
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn alignment_is_relative_to_payload_start() {
        // header(4) | u8 @0 | pad 3 | u32 @4 | pad 0 | f64 @8 (not @12 as from the buffer start)
        let mut w = CdrWriter::new();
        w.u8(7).u32(0xdead_beef).f64(1.5);
        let msg = w.finish();
        assert_eq!(msg.len(), 4 + 16);
        let mut r = CdrReader::new(&msg).unwrap();
        assert_eq!(r.u8("a").unwrap(), 7);
        assert_eq!(r.u32("b").unwrap(), 0xdead_beef);
        assert_eq!(r.f64("c").unwrap(), 1.5);
        assert_eq!(r.remaining(), 0);
    }

    #[test]
    fn big_endian_is_decoded() {
        // Hand-written big-endian payload: u32 1, string "ab", f64 2.0 (aligned to 8 at offset 16).
        let mut msg = vec![0, 0, 0, 0];
        msg.extend_from_slice(&1u32.to_be_bytes());
        msg.extend_from_slice(&3u32.to_be_bytes());
        msg.extend_from_slice(b"ab\0");
        msg.extend_from_slice(&[0; 5]); // offset 11 -> 16
        msg.extend_from_slice(&2.0f64.to_be_bytes());
        let mut r = CdrReader::new(&msg).unwrap();
        assert!(!r.is_little_endian());
        assert_eq!(r.u32("n").unwrap(), 1);
        assert_eq!(r.string("s").unwrap(), "ab");
        assert_eq!(r.f64("x").unwrap(), 2.0);
    }

    #[test]
    fn garbage_lengths_are_errors() {
        let mut w = CdrWriter::new();
        w.u32(u32::MAX);
        let msg = w.finish();
        let err = CdrReader::new(&msg).unwrap().byte_sequence("Image.data").unwrap_err();
        assert_eq!(err.field, "Image.data");
        assert!(CdrReader::new(&[0, 1]).is_err());
        assert!(CdrReader::new(&[9, 9, 0, 0]).is_err());
    }
}
