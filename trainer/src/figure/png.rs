//! PNG encoder for 8-bit RGB images, and the CRC-32 its chunks carry.
//!
//! File layout: the 8-byte signature, then chunks, each `length (u32 BE) | type (4 ASCII)
//! | data | CRC-32 (u32 BE) of type and data`:
//!
//! ```text
//! 89 50 4E 47 0D 0A 1A 0A
//! IHDR  width u32 | height u32 | bit depth 8 | colour type 2 (RGB) | 0 | 0 | 0 (no interlace)
//! IDAT  zlib stream of the filtered scanlines: per row, filter type (0 None, 1 Sub, 2 Up) then the row
//! IEND  (empty)
//! ```
//!
//! Rows stay unfiltered unless Sub or Up shrinks them a lot (by `FILTER_GAIN`, 32 times).
//! The CRC is CRC-32/ISO-HDLC (the IEEE 802.3 polynomial, reflected `0xEDB88320`).

use super::deflate::zlib_compress;

/// PNG file signature.
pub const SIGNATURE: [u8; 8] = [0x89, b'P', b'N', b'G', 0x0d, 0x0a, 0x1a, 0x0a];

const CRC_TABLE: [u32; 256] = crc_table();

const fn crc_table() -> [u32; 256] {
    let mut t = [0u32; 256];
    let mut n = 0;
    while n < 256 {
        let mut c = n as u32;
        let mut k = 0;
        while k < 8 {
            c = if c & 1 == 1 {
                0xEDB8_8320 ^ (c >> 1)
            } else {
                c >> 1
            };
            k += 1;
        }
        t[n] = c;
        n += 1;
    }
    t
}

/// CRC-32 (IEEE) of `data`.
pub fn crc32(data: &[u8]) -> u32 {
    !data.iter().fold(!0u32, |c, &b| {
        CRC_TABLE[((c ^ u32::from(b)) & 0xff) as usize] ^ (c >> 8)
    })
}

/// A PNG file of an 8-bit RGB image, `rgb.len() == 3 * width * height`, rows top to
/// bottom. Panics if the buffer length does not match.
pub fn encode_rgb(width: u32, height: u32, rgb: &[u8]) -> Vec<u8> {
    assert_eq!(
        rgb.len(),
        3 * width as usize * height as usize,
        "RGB buffer size"
    );
    let mut ihdr = Vec::with_capacity(13);
    ihdr.extend_from_slice(&width.to_be_bytes());
    ihdr.extend_from_slice(&height.to_be_bytes());
    ihdr.extend_from_slice(&[8, 2, 0, 0, 0]);
    let idat = zlib_compress(&filter_rows(width as usize, height as usize, rgb));
    let mut out = Vec::with_capacity(idat.len() + 64);
    out.extend_from_slice(&SIGNATURE);
    chunk(&mut out, b"IHDR", &ihdr);
    chunk(&mut out, b"IDAT", &idat);
    chunk(&mut out, b"IEND", &[]);
    out
}

fn chunk(out: &mut Vec<u8>, kind: &[u8; 4], data: &[u8]) {
    out.extend_from_slice(&(data.len() as u32).to_be_bytes());
    let start = out.len();
    out.extend_from_slice(kind);
    out.extend_from_slice(data);
    let crc = crc32(&out[start..]);
    out.extend_from_slice(&crc.to_be_bytes());
}

/// A row is filtered only when its filter shrinks the sum of absolute residuals by
/// this factor; otherwise it stays unfiltered. Flat colour and anti-aliased edges repeat
/// exactly along and across rows, which LZ77 matches best unfiltered; smooth gradients
/// (a colour bar) are left to the filters.
const FILTER_GAIN: u64 = 32;

/// Bytes per pixel.
const BPP: usize = 3;

/// Sums of absolute residuals (as signed bytes) of the None, Sub and Up filters.
fn filter_costs(row: &[u8], up: &[u8]) -> [u64; 3] {
    let mag = |v: u8| u64::from((v as i8).unsigned_abs());
    let none: u64 = row.iter().map(|&x| mag(x)).sum();
    let head: u64 = row.iter().take(BPP).map(|&x| mag(x)).sum();
    let sub = head
        + row
            .iter()
            .skip(BPP)
            .zip(row)
            .map(|(&x, &a)| mag(x.wrapping_sub(a)))
            .sum::<u64>();
    let upc: u64 = row
        .iter()
        .zip(up)
        .map(|(&x, &b)| mag(x.wrapping_sub(b)))
        .sum();
    [none, sub, upc]
}

/// The scanlines, each prefixed with its filter type (0 None, 1 Sub, 2 Up) and filtered.
pub(crate) fn filter_rows(width: usize, height: usize, rgb: &[u8]) -> Vec<u8> {
    let stride = BPP * width;
    let mut out = Vec::with_capacity((stride + 1) * height);
    let zero = vec![0u8; stride];
    for y in 0..height {
        let row = &rgb[y * stride..(y + 1) * stride];
        let up = if y == 0 {
            &zero[..]
        } else {
            &rgb[(y - 1) * stride..y * stride]
        };
        let [none, sub, upc] = filter_costs(row, up);
        let (kind, cost) = if sub <= upc { (1u8, sub) } else { (2u8, upc) };
        let kind = if cost * FILTER_GAIN < none { kind } else { 0 };
        out.push(kind);
        match kind {
            1 => {
                out.extend_from_slice(&row[..BPP.min(stride)]);
                out.extend(
                    row.iter()
                        .skip(BPP)
                        .zip(row)
                        .map(|(&x, &a)| x.wrapping_sub(a)),
                );
            }
            2 => out.extend(row.iter().zip(up).map(|(&x, &b)| x.wrapping_sub(b))),
            _ => out.extend_from_slice(row),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc_known_value() {
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
        assert_eq!(crc32(b""), 0);
        assert_eq!(crc32(b"IEND"), 0xAE42_6082);
    }
}
