//! The binary glTF container (glTF 2.0 § 4.4): a 12-byte header, the JSON chunk padded
//! with spaces, the BIN chunk padded with zeros, each chunk 4-byte aligned.

use crate::GltfError;

const MAGIC: u32 = 0x4654_6C67; // "glTF"
const VERSION: u32 = 2;
const CHUNK_JSON: u32 = 0x4E4F_534A; // "JSON"
const CHUNK_BIN: u32 = 0x004E_4942; // "BIN\0"

fn padded(mut bytes: Vec<u8>, pad: u8) -> Vec<u8> {
    while !bytes.len().is_multiple_of(4) {
        bytes.push(pad);
    }
    bytes
}

/// The GLB file of `json` (the glTF document) and `bin` (its one buffer).
pub fn container(json: Vec<u8>, bin: Vec<u8>) -> Result<Vec<u8>, GltfError> {
    let json = padded(json, b' ');
    let bin = padded(bin, 0);
    let total = 12 + 8 + json.len() + if bin.is_empty() { 0 } else { 8 + bin.len() };
    let len = |n: usize| u32::try_from(n).map_err(|_| GltfError::TooLarge(n));
    let mut out = Vec::with_capacity(total);
    for word in [MAGIC, VERSION, len(total)?, len(json.len())?, CHUNK_JSON] {
        out.extend_from_slice(&word.to_le_bytes());
    }
    out.extend_from_slice(&json);
    if !bin.is_empty() {
        out.extend_from_slice(&len(bin.len())?.to_le_bytes());
        out.extend_from_slice(&CHUNK_BIN.to_le_bytes());
        out.extend_from_slice(&bin);
    }
    Ok(out)
}

/// The JSON chunk of a GLB file (for tests and readers of our own output).
pub fn json_chunk(glb: &[u8]) -> Option<&[u8]> {
    let word = |at: usize| {
        glb.get(at..at + 4)
            .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    };
    if word(0)? != MAGIC || word(4)? != VERSION || word(16)? != CHUNK_JSON {
        return None;
    }
    let n = word(12)? as usize;
    glb.get(20..20usize.checked_add(n)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chunks_are_aligned_padded_and_the_length_is_the_file_s() {
        let glb = container(b"{\"a\":1}".to_vec(), vec![1, 2, 3, 4, 5]).unwrap();
        assert_eq!(&glb[0..4], b"glTF");
        assert_eq!(
            u32::from_le_bytes(glb[8..12].try_into().unwrap()) as usize,
            glb.len()
        );
        assert_eq!(glb.len() % 4, 0);
        let json = json_chunk(&glb).unwrap();
        assert_eq!(json, b"{\"a\":1} ");
        let bin_at = 20 + json.len();
        assert_eq!(&glb[bin_at + 4..bin_at + 8], b"BIN\0");
        assert_eq!(&glb[bin_at + 8..], &[1, 2, 3, 4, 5, 0, 0, 0]);
        assert_eq!(json_chunk(b"nope"), None);
        assert_eq!(json_chunk(&glb[..18]), None);
    }
}
