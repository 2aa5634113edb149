//! PNG encoding (ISO/IEC 15948) with its own zlib stream (RFC 1950/1951).
//!
//! Plots are mostly flat colour, so after PNG row filtering the data is long
//! runs of zeros and repeats; LZ77 with a small hash-chain matcher and the fixed
//! Huffman code of RFC 1951 section 3.2.6 already compresses them by one to two
//! orders of magnitude, without the code-length machinery of dynamic blocks.
//! Incompressible data falls back to stored blocks (whichever is shorter).
//! Every choice (filter per row, match search, block type) is a pure function of
//! the pixels, so the same canvas always gives the same bytes.

use super::canvas::Canvas;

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

/// CRC-32 (ISO 3309, reflected polynomial 0xEDB88320, init and final xor !0).
pub fn crc32(data: &[u8]) -> u32 {
    !data.iter().fold(!0u32, |c, &b| {
        CRC_TABLE[((c ^ b as u32) & 0xFF) as usize] ^ (c >> 8)
    })
}

/// Adler-32: `a = 1 + sum bytes`, `b = sum of the running a`, both mod 65521;
/// the checksum is `b << 16 | a`.
pub fn adler32(data: &[u8]) -> u32 {
    let (mut a, mut b) = (1u32, 0u32);
    for chunk in data.chunks(5552) {
        // 5552 is the largest n for which b cannot overflow u32 before the modulo.
        for &x in chunk {
            a += x as u32;
            b += a;
        }
        a %= 65521;
        b %= 65521;
    }
    b << 16 | a
}

/// LSB-first bit packer (RFC 1951 section 3.1.1).
struct Bits {
    out: Vec<u8>,
    acc: u64,
    n: u32,
}

impl Bits {
    fn put(&mut self, v: u32, len: u32) {
        self.acc |= (v as u64) << self.n;
        self.n += len;
        while self.n >= 8 {
            self.out.push(self.acc as u8);
            self.acc >>= 8;
            self.n -= 8;
        }
    }

    /// A Huffman code is sent most significant bit first.
    fn code(&mut self, code: u32, len: u32) {
        self.put(code.reverse_bits() >> (32 - len), len);
    }

    fn finish(mut self) -> Vec<u8> {
        if self.n > 0 {
            self.out.push(self.acc as u8);
        }
        self.out
    }
}

const LEN_BASE: [u16; 29] = [
    3, 4, 5, 6, 7, 8, 9, 10, 11, 13, 15, 17, 19, 23, 27, 31, 35, 43, 51, 59, 67, 83, 99, 115, 131,
    163, 195, 227, 258,
];
const LEN_EXTRA: [u8; 29] = [
    0, 0, 0, 0, 0, 0, 0, 0, 1, 1, 1, 1, 2, 2, 2, 2, 3, 3, 3, 3, 4, 4, 4, 4, 5, 5, 5, 5, 0,
];
const DIST_BASE: [u16; 30] = [
    1, 2, 3, 4, 5, 7, 9, 13, 17, 25, 33, 49, 65, 97, 129, 193, 257, 385, 513, 769, 1025, 1537,
    2049, 3073, 4097, 6145, 8193, 12289, 16385, 24577,
];
const DIST_EXTRA: [u8; 30] = [
    0, 0, 0, 0, 1, 1, 2, 2, 3, 3, 4, 4, 5, 5, 6, 6, 7, 7, 8, 8, 9, 9, 10, 10, 11, 11, 12, 12, 13,
    13,
];

/// Fixed literal/length code of symbol `s` (0..=287): (code, bit length).
fn fixed_code(s: u32) -> (u32, u32) {
    match s {
        0..=143 => (0x30 + s, 8),
        144..=255 => (0x190 + s - 144, 9),
        256..=279 => (s - 256, 7),
        _ => (0xC0 + s - 280, 8),
    }
}

const WINDOW: usize = 32768;
const MIN_MATCH: usize = 3;
const MAX_MATCH: usize = 258;
const HASH_BITS: u32 = 15;
const MAX_CHAIN: usize = 64;
const NONE: u32 = u32::MAX;

/// One fixed-Huffman block over `data`: greedy LZ77, candidates from a hash chain
/// of earlier positions with the same next three bytes (at most `MAX_CHAIN`).
fn deflate_fixed(data: &[u8]) -> Vec<u8> {
    let mut bits = Bits {
        out: Vec::with_capacity(data.len() / 8 + 16),
        acc: 0,
        n: 0,
    };
    bits.put(0b011, 3); // BFINAL = 1, BTYPE = 01 (fixed Huffman)
    let mut head = vec![NONE; 1 << HASH_BITS];
    let mut prev = vec![NONE; WINDOW];
    let hash = |i: usize| {
        let v = (data[i] as u32) << 16 | (data[i + 1] as u32) << 8 | data[i + 2] as u32;
        (v.wrapping_mul(0x9E37_79B1) >> (32 - HASH_BITS)) as usize
    };
    let insert = |i: usize, head: &mut [u32], prev: &mut [u32]| {
        if i + MIN_MATCH <= data.len() {
            let h = hash(i);
            prev[i % WINDOW] = head[h];
            head[h] = i as u32;
        }
    };
    let mut i = 0;
    while i < data.len() {
        let (mut best, mut dist) = (0, 0);
        if i + MIN_MATCH <= data.len() {
            let limit = MAX_MATCH.min(data.len() - i);
            let mut cand = head[hash(i)];
            let mut chain = MAX_CHAIN;
            while cand != NONE && chain > 0 && i - cand as usize <= WINDOW {
                let c = cand as usize;
                if best < limit && data[c + best] == data[i + best] {
                    let l = (0..limit)
                        .find(|&k| data[c + k] != data[i + k])
                        .unwrap_or(limit);
                    if l > best {
                        (best, dist) = (l, i - c);
                        if l == limit {
                            break;
                        }
                    }
                }
                let next = prev[c % WINDOW];
                if next == NONE || next >= cand {
                    break;
                }
                cand = next;
                chain -= 1;
            }
        }
        if best >= MIN_MATCH {
            let lc = LEN_BASE.partition_point(|&b| b as usize <= best) - 1;
            let (code, len) = fixed_code(257 + lc as u32);
            bits.code(code, len);
            bits.put((best - LEN_BASE[lc] as usize) as u32, LEN_EXTRA[lc] as u32);
            let dc = DIST_BASE.partition_point(|&b| b as usize <= dist) - 1;
            bits.code(dc as u32, 5);
            bits.put(
                (dist - DIST_BASE[dc] as usize) as u32,
                DIST_EXTRA[dc] as u32,
            );
            for k in i..i + best {
                insert(k, &mut head, &mut prev);
            }
            i += best;
        } else {
            let (code, len) = fixed_code(data[i] as u32);
            bits.code(code, len);
            insert(i, &mut head, &mut prev);
            i += 1;
        }
    }
    let (code, len) = fixed_code(256);
    bits.code(code, len);
    bits.finish()
}

/// Stored blocks of at most 65535 bytes each (RFC 1951 section 3.2.4).
fn deflate_stored(data: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(data.len() + 5 * (data.len() / 65535 + 1));
    let mut chunks: Vec<&[u8]> = data.chunks(65535).collect();
    if chunks.is_empty() {
        chunks.push(&[]);
    }
    let last = chunks.len() - 1;
    for (k, c) in chunks.iter().enumerate() {
        out.push((k == last) as u8); // BFINAL, BTYPE = 00, padded to the byte
        let n = c.len() as u16;
        out.extend_from_slice(&n.to_le_bytes());
        out.extend_from_slice(&(!n).to_le_bytes());
        out.extend_from_slice(c);
    }
    out
}

/// A raw DEFLATE stream of `data`: fixed Huffman with LZ77, or stored blocks when shorter.
pub fn deflate(data: &[u8]) -> Vec<u8> {
    let fixed = deflate_fixed(data);
    if fixed.len() <= data.len() + 5 * (data.len() / 65535 + 1) {
        fixed
    } else {
        deflate_stored(data)
    }
}

/// A zlib stream (RFC 1950): header 0x78 0x01 (deflate, 32 KiB window, header
/// check `(CMF * 256 + FLG) % 31 == 0`), DEFLATE data, Adler-32 big-endian.
pub fn zlib_compress(data: &[u8]) -> Vec<u8> {
    let mut out = vec![0x78, 0x01];
    out.extend(deflate(data));
    out.extend_from_slice(&adler32(data).to_be_bytes());
    out
}

/// Paeth predictor (PNG section 9.4): whichever of a (left), b (up), c (up-left)
/// is closest to `a + b - c`, ties in the order a, b, c.
fn paeth(a: u8, b: u8, c: u8) -> u8 {
    let p = a as i16 + b as i16 - c as i16;
    let (pa, pb, pc) = (
        (p - a as i16).abs(),
        (p - b as i16).abs(),
        (p - c as i16).abs(),
    );
    if pa <= pb && pa <= pc {
        a
    } else if pb <= pc {
        b
    } else {
        c
    }
}

/// Filters each row with the type (None, Sub, Up, Paeth) of least sum of
/// |byte as i8| (libpng's heuristic), the lowest type on ties.
fn filter_rows(px: &[u8], stride: usize) -> Vec<u8> {
    let mut out = Vec::with_capacity(px.len() + px.len() / stride);
    let zero = vec![0u8; stride];
    let mut cand = vec![vec![0u8; stride]; 4];
    for (r, row) in px.chunks_exact(stride).enumerate() {
        let up = if r == 0 {
            &zero[..]
        } else {
            &px[(r - 1) * stride..r * stride]
        };
        for x in 0..stride {
            let a = if x >= 3 { row[x - 3] } else { 0 };
            let c = if x >= 3 { up[x - 3] } else { 0 };
            cand[0][x] = row[x];
            cand[1][x] = row[x].wrapping_sub(a);
            cand[2][x] = row[x].wrapping_sub(up[x]);
            cand[3][x] = row[x].wrapping_sub(paeth(a, up[x], c));
        }
        let cost = |v: &Vec<u8>| {
            v.iter()
                .map(|&b| (b as i8).unsigned_abs() as u64)
                .sum::<u64>()
        };
        let best = (0..4).min_by_key(|&k| (cost(&cand[k]), k)).unwrap_or(0);
        out.push([0u8, 1, 2, 4][best]);
        out.extend_from_slice(&cand[best]);
    }
    out
}

fn chunk(out: &mut Vec<u8>, kind: &[u8; 4], body: &[u8]) {
    out.extend_from_slice(&(body.len() as u32).to_be_bytes());
    let start = out.len();
    out.extend_from_slice(kind);
    out.extend_from_slice(body);
    let crc = crc32(&out[start..]);
    out.extend_from_slice(&crc.to_be_bytes());
}

/// The canvas as a PNG file: 8-bit RGB, no interlace, one IDAT chunk.
pub fn encode_png(canvas: &Canvas) -> Vec<u8> {
    let (w, h) = (canvas.width(), canvas.height());
    let idat = zlib_compress(&filter_rows(canvas.pixels(), 3 * w));
    let mut out = b"\x89PNG\r\n\x1a\n".to_vec();
    let mut ihdr = Vec::with_capacity(13);
    ihdr.extend_from_slice(&(w as u32).to_be_bytes());
    ihdr.extend_from_slice(&(h as u32).to_be_bytes());
    ihdr.extend_from_slice(&[8, 2, 0, 0, 0]); // depth 8, RGB, deflate, adaptive, no interlace
    chunk(&mut out, b"IHDR", &ihdr);
    chunk(&mut out, b"IDAT", &idat);
    chunk(&mut out, b"IEND", &[]);
    out
}

#[cfg(test)]
mod tests {
    use super::super::canvas::Rgb;
    use super::*;

    /// An independent inflater for stored and fixed-Huffman blocks, decoding the
    /// fixed code by its code ranges (RFC 1951 section 3.2.6) rather than by table.
    fn inflate(src: &[u8]) -> Result<Vec<u8>, String> {
        let mut pos = 0usize; // bit position
        let bit = |pos: &mut usize| -> Result<u32, String> {
            let b = *src.get(*pos / 8).ok_or("truncated")?;
            *pos += 1;
            Ok(((b >> ((*pos - 1) % 8)) & 1) as u32)
        };
        let mut out = Vec::new();
        loop {
            let last = bit(&mut pos)?;
            let kind = bit(&mut pos)? | bit(&mut pos)? << 1;
            if kind == 0 {
                let p = pos.div_ceil(8);
                let len = u16::from_le_bytes([src[p], src[p + 1]]) as usize;
                let nlen = u16::from_le_bytes([src[p + 2], src[p + 3]]) as usize;
                if len != !nlen & 0xFFFF {
                    return Err("bad stored length".into());
                }
                out.extend_from_slice(src.get(p + 4..p + 4 + len).ok_or("truncated")?);
                pos = 8 * (p + 4 + len);
            } else if kind == 1 {
                let extra = |pos: &mut usize, n: u8| -> Result<usize, String> {
                    (0..n).try_fold(0usize, |v, k| Ok(v | (bit(pos)? as usize) << k))
                };
                loop {
                    let mut code = 0u32;
                    for _ in 0..7 {
                        code = code << 1 | extra(&mut pos, 1)? as u32;
                    }
                    let sym = if code <= 0x17 {
                        256 + code
                    } else {
                        code = code << 1 | extra(&mut pos, 1)? as u32;
                        match code {
                            0x30..=0xBF => code - 0x30,
                            0xC0..=0xC7 => 280 + code - 0xC0,
                            _ => 144 + ((code << 1 | extra(&mut pos, 1)? as u32) - 0x190),
                        }
                    };
                    if sym < 256 {
                        out.push(sym as u8);
                        continue;
                    }
                    if sym == 256 {
                        break;
                    }
                    let k = (sym - 257) as usize;
                    let len = LEN_BASE[k] as usize + extra(&mut pos, LEN_EXTRA[k])?;
                    let mut dc = 0usize;
                    for _ in 0..5 {
                        dc = dc << 1 | extra(&mut pos, 1)?;
                    }
                    let dist = DIST_BASE[dc] as usize + extra(&mut pos, DIST_EXTRA[dc])?;
                    if dist > out.len() {
                        return Err("distance too far back".into());
                    }
                    for _ in 0..len {
                        out.push(out[out.len() - dist]);
                    }
                }
            } else {
                return Err(format!("unsupported block type {kind}"));
            }
            if last == 1 {
                return Ok(out);
            }
        }
    }

    /// Splits a PNG into (IHDR, concatenated IDAT), checking signature and CRCs.
    fn parse_png(png: &[u8]) -> (Vec<u8>, Vec<u8>) {
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
        let (mut p, mut ihdr, mut idat) = (8, vec![], vec![]);
        while p < png.len() {
            let n = u32::from_be_bytes(png[p..p + 4].try_into().unwrap()) as usize;
            let body = &png[p + 8..p + 8 + n];
            let crc = u32::from_be_bytes(png[p + 8 + n..p + 12 + n].try_into().unwrap());
            assert_eq!(crc, crc32(&png[p + 4..p + 8 + n]), "chunk CRC");
            match &png[p + 4..p + 8] {
                b"IHDR" => ihdr = body.to_vec(),
                b"IDAT" => idat.extend_from_slice(body),
                b"IEND" => assert_eq!(p + 12, png.len(), "data after IEND"),
                _ => {}
            }
            p += 12 + n;
        }
        (ihdr, idat)
    }

    fn unfilter(raw: &[u8], stride: usize) -> Vec<u8> {
        let mut out: Vec<u8> = Vec::new();
        for (r, line) in raw.chunks_exact(stride + 1).enumerate() {
            let base = out.len();
            for x in 0..stride {
                let a = if x >= 3 { out[base + x - 3] } else { 0 };
                let b = if r > 0 { out[base - stride + x] } else { 0 };
                let c = if r > 0 && x >= 3 {
                    out[base - stride + x - 3]
                } else {
                    0
                };
                let pred = match line[0] {
                    0 => 0,
                    1 => a,
                    2 => b,
                    3 => ((a as u16 + b as u16) / 2) as u8,
                    4 => paeth(a, b, c),
                    f => panic!("bad filter {f}"),
                };
                out.push(line[1 + x].wrapping_add(pred));
            }
        }
        out
    }

    /// A deterministic pseudo-random byte stream (xorshift), for incompressible data.
    fn noise(n: usize, mut s: u64) -> Vec<u8> {
        (0..n)
            .map(|_| {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                (s >> 24) as u8
            })
            .collect()
    }

    fn sample_canvas() -> Canvas {
        let mut cv = Canvas::new(157, 61, Rgb::WHITE).unwrap();
        cv.fill_circle(40.0, 30.0, 22.0, Rgb::BLUE);
        cv.line(0.0, 60.0, 156.0, 3.0, 2.5, Rgb::RED);
        cv.text(70, 10, "CRC-32 = ok", 2, Rgb::BLACK);
        for (k, b) in noise(300, 7).iter().enumerate() {
            cv.set(
                100 + (k % 50) as i64,
                40 + (k / 50) as i64,
                Rgb(*b, b.wrapping_mul(3), 9),
            );
        }
        cv
    }

    #[test]
    fn checksums_match_known_values() {
        assert_eq!(crc32(b""), 0);
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
        assert_eq!(crc32(b"IEND"), 0xAE42_6082);
        assert_eq!(adler32(b""), 1);
        assert_eq!(adler32(b"Wikipedia"), 0x11E6_0398);
        // 2^16 bytes of 0xFF: exercises the deferred modulo (value from zlib.adler32).
        assert_eq!(adler32(&[0xFF; 65536]), 0x7797_0EF2);
    }

    #[test]
    fn deflate_round_trips_through_an_independent_inflater() {
        let mut runs = vec![0u8; 100_000];
        runs[50_000..60_000].fill(7);
        let cases: Vec<Vec<u8>> = vec![
            vec![],
            b"a".to_vec(),
            b"abcabcabcabcabcabcabcabd the quick brown fox".repeat(40),
            runs,
            noise(200_000, 1), // stored blocks, several of them
            [noise(5000, 2), noise(5000, 2)].concat(), // a match 5000 bytes back
            [noise(40_000, 3), noise(300, 3)].concat(), // repeat beyond the window
        ];
        for data in &cases {
            let z = deflate(data);
            assert_eq!(inflate(&z).as_deref(), Ok(&data[..]), "len {}", data.len());
        }
        // Runs need one maximal match (length code 285, distance code 0: 13 bits)
        // per 258 bytes: 100000 / 258 * 13 / 8 = 630 bytes; a weaker matcher is longer.
        let n = deflate(&cases[3]).len();
        assert!((600..660).contains(&n), "runs compressed to {n} bytes");
        assert_eq!(
            deflate(&cases[4])[0] & 0b110,
            0,
            "noise should use stored blocks"
        );
        let z = zlib_compress(b"hello");
        assert_eq!((z[0] as u16 * 256 + z[1] as u16) % 31, 0);
        assert_eq!(&z[z.len() - 4..], &adler32(b"hello").to_be_bytes());
    }

    #[test]
    fn png_decodes_back_to_the_canvas() {
        let cv = sample_canvas();
        let png = encode_png(&cv);
        assert_eq!(png, encode_png(&cv), "deterministic");
        let (ihdr, idat) = parse_png(&png);
        assert_eq!(&ihdr[..8], &[0, 0, 0, 157, 0, 0, 0, 61]);
        assert_eq!(&ihdr[8..], &[8, 2, 0, 0, 0]);
        let raw = inflate(&idat[2..idat.len() - 4]).unwrap();
        assert_eq!(&idat[idat.len() - 4..], &adler32(&raw).to_be_bytes());
        assert_eq!(unfilter(&raw, 3 * 157), cv.pixels());
        let filters: std::collections::BTreeSet<u8> =
            raw.chunks(3 * 157 + 1).map(|l| l[0]).collect();
        assert!(
            filters.len() >= 2,
            "expected several filter types, got {filters:?}"
        );
    }

    /// Decodes our PNGs with Python's zlib (tests/python/png_check.py), which also
    /// uses PIL when installed, and compares size and pixel CRC with the canvas.
    #[test]
    fn png_decodes_in_python() {
        let Ok(python) = std::env::var("LP_PYTHON") else {
            assert!(
                std::env::var("CI").is_err(),
                "CI is set but LP_PYTHON is not"
            );
            eprintln!("note: LP_PYTHON unset, skipping the Python PNG check");
            return;
        };
        let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/python/png_check.py");
        let mut noisy = Canvas::new(64, 48, Rgb::WHITE).unwrap();
        for (k, b) in noise(64 * 48 * 3, 5).chunks(3).enumerate() {
            noisy.set((k % 64) as i64, (k / 64) as i64, Rgb(b[0], b[1], b[2]));
        }
        for (name, cv) in [("drawn", sample_canvas()), ("noisy", noisy)] {
            let path =
                std::env::temp_dir().join(format!("lp_plot_{}_{name}.png", std::process::id()));
            std::fs::write(&path, encode_png(&cv)).unwrap();
            let out = std::process::Command::new(&python)
                .arg(script)
                .arg(&path)
                .output()
                .unwrap();
            let _ = std::fs::remove_file(&path);
            let text = String::from_utf8_lossy(&out.stdout);
            assert!(
                out.status.success(),
                "{name}: {}",
                String::from_utf8_lossy(&out.stderr)
            );
            let field = |k: &str| -> String {
                let at = text
                    .find(&format!("\"{k}\": "))
                    .unwrap_or_else(|| panic!("{k} in {text}"));
                let rest = &text[at + k.len() + 4..];
                rest[..rest.find([',', '}']).unwrap()].trim().to_string()
            };
            assert_eq!(field("width"), cv.width().to_string(), "{name}");
            assert_eq!(field("height"), cv.height().to_string(), "{name}");
            assert_eq!(field("crc32"), crc32(cv.pixels()).to_string(), "{name}");
            assert_ne!(
                field("pil_agrees"),
                "false",
                "{name}: PIL decodes differently"
            );
        }
    }
}
