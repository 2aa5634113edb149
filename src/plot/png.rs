//! PNG encoding through the `png` crate: 8-bit RGB, not interlaced, nothing but
//! IHDR, IDAT and IEND (no time, no text chunks).
//!
//! The settings are fixed, so the bytes are a pure function of the pixels and of
//! the versions pinned in Cargo.lock: the filter is the crate's adaptive
//! per-row choice (a heuristic over the row's bytes), the DEFLATE level 6 of
//! `flate2` (zlib's default). Which DEFLATE implementation `flate2` uses is
//! decided by Cargo's feature unification over the whole build (zlib-rs here,
//! because parquet asks for it; its output does not depend on the CPU's SIMD
//! features), so a dependency change can change the bytes, never the pixels.
//! Measured on a report's 800x500 chart: level 6 gives 20 KB in 5 ms, level 9
//! 18 KB in 80 ms, the crate's fdeflate mode 30 KB in under 1 ms.

use super::canvas::Canvas;

/// The canvas as a PNG file.
pub fn encode_png(canvas: &Canvas) -> Vec<u8> {
    let mut out = Vec::new();
    // The only ways `png` can fail are a zero side, a buffer that is not
    // 3 * width * height bytes, and a failing writer; a Canvas has sides in
    // 1..=MAX_SIDE and exactly that many bytes, and a Vec does not fail.
    write(canvas, &mut out).expect("a Canvas always encodes into a Vec");
    out
}

fn write(canvas: &Canvas, out: &mut Vec<u8>) -> Result<(), ::png::EncodingError> {
    let (w, h) = (canvas.width() as u32, canvas.height() as u32);
    let mut enc = ::png::Encoder::new(out, w, h);
    enc.set_color(::png::ColorType::Rgb);
    enc.set_depth(::png::BitDepth::Eight);
    enc.set_deflate_compression(::png::DeflateCompression::Level(6));
    enc.set_filter(::png::Filter::Adaptive);
    let mut writer = enc.write_header()?;
    writer.write_image_data(canvas.pixels())?;
    writer.finish()
}

#[cfg(test)]
mod tests {
    use super::super::canvas::Rgb;
    use super::*;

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
        cv.text(70, 4, "PNG = ok λ", 2, Rgb::BLACK);
        for (k, b) in noise(300, 7).iter().enumerate() {
            cv.set(
                100 + (k % 50) as i64,
                40 + (k / 50) as i64,
                Rgb(*b, b.wrapping_mul(3), 9),
            );
        }
        cv
    }

    fn noisy_canvas() -> Canvas {
        let mut cv = Canvas::new(64, 48, Rgb::WHITE).unwrap();
        for (k, b) in noise(64 * 48 * 3, 5).chunks(3).enumerate() {
            cv.set((k % 64) as i64, (k / 64) as i64, Rgb(b[0], b[1], b[2]));
        }
        cv
    }

    /// The chunk types of a PNG file, in order, checking its signature and lengths.
    fn chunk_types(png: &[u8]) -> Vec<String> {
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
        let (mut p, mut kinds) = (8, vec![]);
        while p < png.len() {
            let n = u32::from_be_bytes(png[p..p + 4].try_into().unwrap()) as usize;
            kinds.push(String::from_utf8_lossy(&png[p + 4..p + 8]).into_owned());
            p += 12 + n;
        }
        assert_eq!(p, png.len(), "data after the last chunk");
        kinds
    }

    /// Extra to the Python check below: a round trip through the `png` crate's decoder.
    #[test]
    fn png_round_trips_through_the_crates_decoder() {
        for cv in [
            sample_canvas(),
            noisy_canvas(),
            Canvas::new(1, 1, Rgb::RED).unwrap(),
        ] {
            let bytes = encode_png(&cv);
            let mut reader = ::png::Decoder::new(std::io::Cursor::new(&bytes))
                .read_info()
                .unwrap();
            let mut buf = vec![0; reader.output_buffer_size().unwrap()];
            let frame = reader.next_frame(&mut buf).unwrap();
            assert_eq!(
                (frame.width, frame.height),
                (cv.width() as u32, cv.height() as u32)
            );
            assert_eq!(frame.color_type, ::png::ColorType::Rgb);
            assert_eq!(frame.bit_depth, ::png::BitDepth::Eight);
            assert_eq!(&buf[..frame.buffer_size()], cv.pixels());
            let kinds = chunk_types(&bytes);
            assert_eq!(kinds.first().map(String::as_str), Some("IHDR"));
            assert_eq!(kinds.last().map(String::as_str), Some("IEND"));
            assert!(
                kinds[1..kinds.len() - 1].iter().all(|k| k == "IDAT"),
                "{kinds:?}"
            );
        }
    }

    #[test]
    fn png_bytes_are_a_function_of_the_pixels() {
        let cv = sample_canvas();
        let first = encode_png(&cv);
        assert_eq!(first, encode_png(&cv));
        assert_eq!(first, encode_png(&sample_canvas()));
        // Flat plots compress well: the drawn canvas is mostly white.
        let raw = 3 * cv.width() * cv.height();
        assert!(first.len() < raw / 2, "{} of {raw} bytes", first.len());
    }

    /// Decodes lp's PNGs with an independent decoder, Python's zlib plus the PNG
    /// row filters written out in tests/python/png_check.py, and with Pillow, and
    /// compares every pixel with the canvas.
    #[test]
    fn png_decodes_in_python_to_the_same_pixels() {
        for (name, cv) in [("drawn", sample_canvas()), ("noisy", noisy_canvas())] {
            let dir = std::env::temp_dir();
            let stem = format!("lp_plot_{}_{name}", std::process::id());
            let (png, raw) = (
                dir.join(format!("{stem}.png")),
                dir.join(format!("{stem}.rgb")),
            );
            std::fs::write(&png, encode_png(&cv)).unwrap();
            let args = [
                png.display().to_string(),
                "--pixels".into(),
                raw.display().to_string(),
            ];
            let out = crate::testing::python_reference("png_check.py", &args);
            let decoded = std::fs::read(&raw).unwrap();
            let _ = (std::fs::remove_file(&png), std::fs::remove_file(&raw));
            let v: serde_json::Value = serde_json::from_str(&out).unwrap();
            assert_eq!(v["width"], cv.width(), "{name}");
            assert_eq!(v["height"], cv.height(), "{name}");
            assert!(
                decoded == cv.pixels(),
                "{name}: Python decodes other pixels"
            );
            assert_eq!(
                v["pil_agrees"], true,
                "{name}: Pillow missing or disagrees: {out}"
            );
        }
    }
}
