//! A small PNG encoder: 8-bit RGB, adaptive per-row filters, zlib stream compressed with
//! LZ77 + the fixed Huffman code of DEFLATE (RFC 1950, 1951; PNG spec §§ 5–10).
//!
//! Figures are mostly flat background and smooth gradients, so hash-chain LZ77 over filtered
//! rows with the fixed code already compresses them 10–50×; no dynamic Huffman tables needed.

/// CRC-32 (IEEE, reflected polynomial 0xEDB88320) of `bytes`, as PNG chunks use it.
pub(crate) fn crc32(bytes: &[u8]) -> u32 {
    static TABLE: std::sync::OnceLock<[u32; 256]> = std::sync::OnceLock::new();
    let table = TABLE.get_or_init(|| {
        let mut t = [0u32; 256];
        for (n, entry) in t.iter_mut().enumerate() {
            let mut c = n as u32;
            for _ in 0..8 {
                c = if c & 1 == 1 { 0xEDB8_8320 ^ (c >> 1) } else { c >> 1 };
            }
            *entry = c;
        }
        t
    });
    let mut c = 0xFFFF_FFFFu32;
    for &b in bytes {
        c = table[((c ^ u32::from(b)) & 0xFF) as usize] ^ (c >> 8);
    }
    c ^ 0xFFFF_FFFF
}

/// Adler-32 checksum of `bytes` (the zlib trailer).
pub(crate) fn adler32(bytes: &[u8]) -> u32 {
    const MOD: u32 = 65_521;
    let (mut a, mut b) = (1u32, 0u32);
    // 5552 is the largest run for which b cannot overflow before the reduction.
    for chunk in bytes.chunks(5552) {
        for &x in chunk {
            a += u32::from(x);
            b += a;
        }
        a %= MOD;
        b %= MOD;
    }
    (b << 16) | a
}

/// LSB-first bit sink, as DEFLATE packs its fields.
struct BitWriter {
    out: Vec<u8>,
    acc: u64,
    n: u32,
}

impl BitWriter {
    fn put(&mut self, value: u32, bits: u32) {
        self.acc |= u64::from(value) << self.n;
        self.n += bits;
        while self.n >= 8 {
            self.out.push(self.acc as u8);
            self.acc >>= 8;
            self.n -= 8;
        }
    }

    /// A Huffman code is sent most significant bit first.
    fn put_code(&mut self, code: u32, len: u32) {
        self.put(code.reverse_bits() >> (32 - len), len);
    }

    fn finish(mut self) -> Vec<u8> {
        if self.n > 0 {
            self.out.push(self.acc as u8);
        }
        self.out
    }
}

/// The fixed literal/length code of RFC 1951 §3.2.6.
fn put_litlen(w: &mut BitWriter, symbol: u32) {
    match symbol {
        0..=143 => w.put_code(0x30 + symbol, 8),
        144..=255 => w.put_code(0x190 + symbol - 144, 9),
        256..=279 => w.put_code(symbol - 256, 7),
        _ => w.put_code(0xC0 + symbol - 280, 8),
    }
}

/// Base lengths of length codes 257..=285 and their extra bits.
const LENGTH_BASE: [u16; 29] = [
    3, 4, 5, 6, 7, 8, 9, 10, 11, 13, 15, 17, 19, 23, 27, 31, 35, 43, 51, 59, 67, 83, 99, 115, 131, 163, 195,
    227, 258,
];
const LENGTH_EXTRA: [u8; 29] =
    [0, 0, 0, 0, 0, 0, 0, 0, 1, 1, 1, 1, 2, 2, 2, 2, 3, 3, 3, 3, 4, 4, 4, 4, 5, 5, 5, 5, 0];
/// Base distances of distance codes 0..=29 and their extra bits.
const DIST_BASE: [u16; 30] = [
    1, 2, 3, 4, 5, 7, 9, 13, 17, 25, 33, 49, 65, 97, 129, 193, 257, 385, 513, 769, 1025, 1537, 2049, 3073,
    4097, 6145, 8193, 12289, 16385, 24577,
];
const DIST_EXTRA: [u8; 30] =
    [0, 0, 0, 0, 1, 1, 2, 2, 3, 3, 4, 4, 5, 5, 6, 6, 7, 7, 8, 8, 9, 9, 10, 10, 11, 11, 12, 12, 13, 13];

const WINDOW: usize = 32_768;
const MAX_MATCH: usize = 258;
const MIN_MATCH: usize = 3;
/// Candidates examined per position; more compresses slightly better, slower.
const MAX_CHAIN: usize = 24;

fn put_match(w: &mut BitWriter, len: usize, dist: usize) {
    let li = LENGTH_BASE.partition_point(|&b| usize::from(b) <= len) - 1;
    put_litlen(w, 257 + li as u32);
    w.put((len - usize::from(LENGTH_BASE[li])) as u32, u32::from(LENGTH_EXTRA[li]));
    let di = DIST_BASE.partition_point(|&b| usize::from(b) <= dist) - 1;
    w.put_code(di as u32, 5);
    w.put((dist - usize::from(DIST_BASE[di])) as u32, u32::from(DIST_EXTRA[di]));
}

/// One final DEFLATE block with the fixed code.
pub(crate) fn deflate(data: &[u8]) -> Vec<u8> {
    let mut w = BitWriter { out: Vec::with_capacity(data.len() / 4 + 16), acc: 0, n: 0 };
    w.put(1, 1); // BFINAL
    w.put(1, 2); // BTYPE = fixed Huffman
    const HASH_BITS: u32 = 15;
    let mut head = vec![usize::MAX; 1 << HASH_BITS];
    let mut prev = vec![usize::MAX; WINDOW];
    let hash = |i: usize| -> usize {
        let v = u32::from(data[i]) | u32::from(data[i + 1]) << 8 | u32::from(data[i + 2]) << 16;
        (v.wrapping_mul(0x9E37_79B1) >> (32 - HASH_BITS)) as usize
    };
    let insert = |i: usize, head: &mut [usize], prev: &mut [usize]| {
        if i + MIN_MATCH <= data.len() {
            let h = hash(i);
            prev[i % WINDOW] = head[h];
            head[h] = i;
        }
    };
    let mut i = 0;
    while i < data.len() {
        let (mut best_len, mut best_dist) = (0, 0);
        if i + MIN_MATCH <= data.len() {
            let mut candidate = head[hash(i)];
            let limit = (data.len() - i).min(MAX_MATCH);
            for _ in 0..MAX_CHAIN {
                if candidate == usize::MAX || i - candidate > WINDOW - 1 {
                    break;
                }
                let len =
                    data[candidate..].iter().zip(&data[i..i + limit]).take_while(|(a, b)| a == b).count();
                if len > best_len {
                    (best_len, best_dist) = (len, i - candidate);
                    if len == limit {
                        break;
                    }
                }
                let next = prev[candidate % WINDOW];
                if next == usize::MAX || next >= candidate {
                    break;
                }
                candidate = next;
            }
        }
        if best_len >= MIN_MATCH {
            put_match(&mut w, best_len, best_dist);
            for j in i..i + best_len {
                insert(j, &mut head, &mut prev);
            }
            i += best_len;
        } else {
            put_litlen(&mut w, u32::from(data[i]));
            insert(i, &mut head, &mut prev);
            i += 1;
        }
    }
    put_litlen(&mut w, 256);
    w.finish()
}

/// The zlib stream (header, DEFLATE data, Adler-32) of `data`.
pub(crate) fn zlib(data: &[u8]) -> Vec<u8> {
    let mut out = vec![0x78, 0x01];
    out.extend(deflate(data));
    out.extend(adler32(data).to_be_bytes());
    out
}

fn paeth(a: u8, b: u8, c: u8) -> u8 {
    let p = i16::from(a) + i16::from(b) - i16::from(c);
    let (pa, pb, pc) = ((p - i16::from(a)).abs(), (p - i16::from(b)).abs(), (p - i16::from(c)).abs());
    if pa <= pb && pa <= pc {
        a
    } else if pb <= pc {
        b
    } else {
        c
    }
}

/// Filtered scanlines: each row prefixed by the filter (None, Sub, Up, Paeth) whose output has
/// the smallest sum of absolute values as signed bytes (the heuristic of the PNG spec §12.8).
fn filter_rows(rgb: &[u8], width: usize, height: usize) -> Vec<u8> {
    let stride = 3 * width;
    let mut out = Vec::with_capacity((stride + 1) * height);
    let zero = vec![0u8; stride];
    let mut candidates = [vec![0u8; stride], vec![0u8; stride], vec![0u8; stride], vec![0u8; stride]];
    for y in 0..height {
        let row = &rgb[y * stride..(y + 1) * stride];
        let up = if y == 0 { &zero[..] } else { &rgb[(y - 1) * stride..y * stride] };
        for x in 0..stride {
            let a = if x >= 3 { row[x - 3] } else { 0 };
            let c = if x >= 3 { up[x - 3] } else { 0 };
            candidates[0][x] = row[x];
            candidates[1][x] = row[x].wrapping_sub(a);
            candidates[2][x] = row[x].wrapping_sub(up[x]);
            candidates[3][x] = row[x].wrapping_sub(paeth(a, up[x], c));
        }
        let cost = |v: &[u8]| v.iter().map(|&b| u64::from((b as i8).unsigned_abs())).sum::<u64>();
        let (best, _) = [0u8, 1, 2, 4]
            .iter()
            .zip(&candidates)
            .map(|(&f, v)| (f, cost(v)))
            .min_by_key(|&(_, c)| c)
            .unwrap_or((0, 0));
        out.push(best);
        let index = match best {
            0 => 0,
            1 => 1,
            2 => 2,
            _ => 3,
        };
        out.extend_from_slice(&candidates[index]);
    }
    out
}

fn chunk(out: &mut Vec<u8>, kind: &[u8; 4], body: &[u8]) {
    out.extend((body.len() as u32).to_be_bytes());
    let start = out.len();
    out.extend_from_slice(kind);
    out.extend_from_slice(body);
    let crc = crc32(&out[start..]);
    out.extend(crc.to_be_bytes());
}

/// The PNG file of an 8-bit RGB image stored row-major, top row first.
pub(crate) fn encode_rgb(rgb: &[u8], width: usize, height: usize) -> Vec<u8> {
    let mut out = vec![0x89, b'P', b'N', b'G', 0x0D, 0x0A, 0x1A, 0x0A];
    let mut ihdr = Vec::with_capacity(13);
    ihdr.extend((width as u32).to_be_bytes());
    ihdr.extend((height as u32).to_be_bytes());
    ihdr.extend([8, 2, 0, 0, 0]); // depth 8, colour type RGB, deflate, adaptive filters, no interlace
    chunk(&mut out, b"IHDR", &ihdr);
    chunk(&mut out, b"IDAT", &zlib(&filter_rows(rgb, width, height)));
    chunk(&mut out, b"IEND", &[]);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A test-only inflater for the fixed-code blocks `deflate` writes, to check it round-trips.
    fn inflate_fixed(bytes: &[u8]) -> Vec<u8> {
        let mut pos = 0usize; // bit position
        let bit = |pos: &mut usize| -> u32 {
            let b = (bytes[*pos / 8] >> (*pos % 8)) & 1;
            *pos += 1;
            u32::from(b)
        };
        let bits = |pos: &mut usize, n: u32| -> u32 { (0..n).map(|i| bit(pos) << i).sum() };
        let code = |pos: &mut usize, n: u32| -> u32 { (0..n).fold(0, |acc, _| (acc << 1) | bit(pos)) };
        assert_eq!(bits(&mut pos, 1), 1, "final block");
        assert_eq!(bits(&mut pos, 2), 1, "fixed code");
        let mut out: Vec<u8> = Vec::new();
        loop {
            // Read 7 bits, extend to 8 or 9 as the fixed code's ranges require.
            let mut c = code(&mut pos, 7);
            let symbol = if c <= 0x17 {
                c + 256
            } else {
                c = (c << 1) | bit(&mut pos);
                if (0x30..=0xBF).contains(&c) {
                    c - 0x30
                } else if (0xC0..=0xC7).contains(&c) {
                    c - 0xC0 + 280
                } else {
                    c = (c << 1) | bit(&mut pos);
                    c - 0x190 + 144
                }
            };
            match symbol {
                0..=255 => out.push(symbol as u8),
                256 => return out,
                _ => {
                    let li = (symbol - 257) as usize;
                    let len =
                        usize::from(LENGTH_BASE[li]) + bits(&mut pos, u32::from(LENGTH_EXTRA[li])) as usize;
                    let di = code(&mut pos, 5) as usize;
                    let dist =
                        usize::from(DIST_BASE[di]) + bits(&mut pos, u32::from(DIST_EXTRA[di])) as usize;
                    let start = out.len() - dist;
                    for j in 0..len {
                        out.push(out[start + j]);
                    }
                }
            }
        }
    }

    /// Undoes the per-row filters, as a decoder would.
    fn unfilter(raw: &[u8], width: usize, height: usize) -> Vec<u8> {
        let stride = 3 * width;
        let mut out = vec![0u8; stride * height];
        for y in 0..height {
            let filter = raw[y * (stride + 1)];
            for x in 0..stride {
                let v = raw[y * (stride + 1) + 1 + x];
                let a = if x >= 3 { out[y * stride + x - 3] } else { 0 };
                let b = if y > 0 { out[(y - 1) * stride + x] } else { 0 };
                let c = if x >= 3 && y > 0 { out[(y - 1) * stride + x - 3] } else { 0 };
                out[y * stride + x] = match filter {
                    0 => v,
                    1 => v.wrapping_add(a),
                    2 => v.wrapping_add(b),
                    4 => v.wrapping_add(paeth(a, b, c)),
                    f => panic!("unexpected filter {f}"),
                };
            }
        }
        out
    }

    #[test]
    fn checksums_match_their_standard_check_values() {
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
        assert_eq!(adler32(b"Wikipedia"), 0x11E6_0398);
        assert_eq!(adler32(&[]), 1);
    }

    #[test]
    fn deflate_round_trips_and_compresses_repetition() {
        let mut data = Vec::new();
        for i in 0..20_000u32 {
            data.push((i % 251) as u8);
            if i % 7 == 0 {
                data.extend_from_slice(b"opsurf opsurf");
            }
        }
        data.extend(std::iter::repeat_n(0u8, 70_000));
        let packed = deflate(&data);
        assert_eq!(inflate_fixed(&packed), data);
        assert!(packed.len() * 4 < data.len(), "{} bytes from {}", packed.len(), data.len());
        for small in [&b""[..], b"a", b"ab", b"abcabcabcabcabca"] {
            assert_eq!(inflate_fixed(&deflate(small)), small);
        }
    }

    #[test]
    fn png_has_valid_structure() {
        let (w, h) = (5, 3);
        let rgb: Vec<u8> = (0..w * h * 3).map(|i| (i * 17) as u8).collect();
        let png = encode_rgb(&rgb, w, h);
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
        // Walk the chunks and check each CRC.
        let mut p = 8;
        let mut kinds = Vec::new();
        while p < png.len() {
            let len = u32::from_be_bytes(png[p..p + 4].try_into().expect("valid test input")) as usize;
            let body = &png[p + 4..p + 8 + len];
            let crc =
                u32::from_be_bytes(png[p + 8 + len..p + 12 + len].try_into().expect("valid test input"));
            assert_eq!(crc32(body), crc);
            kinds.push(String::from_utf8(body[..4].to_vec()).expect("valid test input"));
            if &body[..4] == b"IDAT" {
                let z = &body[4..];
                let raw = inflate_fixed(&z[2..z.len() - 4]);
                assert_eq!(raw.len(), h * (3 * w + 1));
                assert_eq!(
                    u32::from_be_bytes(z[z.len() - 4..].try_into().expect("valid test input")),
                    adler32(&raw)
                );
                assert_eq!(unfilter(&raw, w, h), rgb);
            }
            p += 12 + len;
        }
        assert_eq!(kinds, ["IHDR", "IDAT", "IEND"]);
    }
}
