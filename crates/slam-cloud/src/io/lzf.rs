//! LZF decompression (the codec of PCD `binary_compressed` bodies).

/// Decompresses an LZF block into exactly `expected_len` bytes; `None` on corrupt input.
///
/// Format: a control byte `c < 32` starts a literal run of `c + 1` bytes; otherwise the
/// top three bits give a length `L` (7 means "add the next byte"), the match length is `L + 2`
/// and the back offset is `((c & 31) << 8 | next byte) + 1`.
pub(crate) fn decompress(input: &[u8], expected_len: usize) -> Option<Vec<u8>> {
    let mut out: Vec<u8> = Vec::with_capacity(expected_len);
    let mut i = 0usize;
    while i < input.len() {
        let ctrl = usize::from(*input.get(i)?);
        i += 1;
        if ctrl < 32 {
            let run = input.get(i..i + ctrl + 1)?;
            if out.len() + run.len() > expected_len {
                return None;
            }
            out.extend_from_slice(run);
            i += ctrl + 1;
        } else {
            let mut len = ctrl >> 5;
            if len == 7 {
                len += usize::from(*input.get(i)?);
                i += 1;
            }
            len += 2;
            let offset = ((ctrl & 0x1f) << 8 | usize::from(*input.get(i)?)) + 1;
            i += 1;
            if offset > out.len() || out.len() + len > expected_len {
                return None;
            }
            let start = out.len() - offset;
            // Overlapping copies repeat the pattern, so copy byte by byte.
            for k in 0..len {
                let b = *out.get(start + k)?;
                out.push(b);
            }
        }
    }
    (out.len() == expected_len).then_some(out)
}

/// Encodes `data` as LZF literal runs only (valid LZF that every decoder reads; no compression).
pub(crate) fn literal_only(data: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(data.len() + data.len() / 32 + 1);
    for chunk in data.chunks(32) {
        out.push((chunk.len() - 1) as u8);
        out.extend_from_slice(chunk);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hand_made_blocks() {
        // "abc" literal, then a back-reference of length 6 at offset 3 -> "abcabcabc".
        let block = [2, b'a', b'b', b'c', (4 << 5), 2];
        assert_eq!(decompress(&block, 9).unwrap(), b"abcabcabc");
        // Long match: 7 + extra 3 -> length 12, offset 1 -> run of one byte.
        let block = [0, b'z', (7 << 5), 3, 0];
        assert_eq!(decompress(&block, 13).unwrap(), vec![b'z'; 13]);
        assert!(decompress(&block, 12).is_none(), "length mismatch");
        assert!(decompress(&[(1 << 5), 5], 3).is_none(), "offset before start");
        assert!(decompress(&[5, 1, 2], 6).is_none(), "truncated literal");
        let data: Vec<u8> = (0..1000).map(|i| (i * 7 % 251) as u8).collect();
        assert_eq!(decompress(&literal_only(&data), data.len()).unwrap(), data);
    }
}
