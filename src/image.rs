//! Output files (SPEC 4): the shaded PNG (8-bit sRGB) and PFM depth and normal images (rows
//! bottom to top, little-endian, scale −1.0), and a PFM reader for the tests.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

use crate::error::{Error, Result};

/// Writes the 8-bit RGB image as a PNG, compressed at `png`'s fast setting (its deflate tuned
/// for PNG): at 2048² the default setting took about 100 ms a frame on a built-in scene and
/// over half a second on the OpenVDB dragon, the fast one under 15 and 50 ms, for files 10–50%
/// larger.
pub fn write_png(path: &Path, width: u32, height: u32, rgb: &[[u8; 3]]) -> Result<()> {
    let io = |e| Error::io(path, e);
    let file = File::create(path).map_err(io)?;
    let mut enc = png::Encoder::new(BufWriter::new(file), width, height);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    enc.set_source_srgb(png::SrgbRenderingIntent::Perceptual);
    enc.set_compression(png::Compression::Fast);
    let png_err = |e: png::EncodingError| Error::Usage(format!("{}: {e}", path.display()));
    let mut w = enc.write_header().map_err(png_err)?;
    w.write_image_data(bytemuck::cast_slice(rgb))
        .map_err(png_err)?;
    w.finish().map_err(png_err)
}

/// `data` holds `channels` floats per pixel, rows top to bottom.
pub fn write_pfm(
    path: &Path,
    width: u32,
    height: u32,
    channels: usize,
    data: &[f32],
) -> Result<()> {
    assert!(channels == 1 || channels == 3);
    assert_eq!(data.len(), width as usize * height as usize * channels);
    let io = |e| Error::io(path, e);
    let mut w = BufWriter::new(File::create(path).map_err(io)?);
    let magic = if channels == 1 { "Pf" } else { "PF" };
    write!(w, "{magic}\n{width} {height}\n-1.0\n").map_err(io)?;
    let row = width as usize * channels;
    for r in (0..height as usize).rev() {
        for v in &data[r * row..(r + 1) * row] {
            w.write_all(&v.to_le_bytes()).map_err(io)?;
        }
    }
    w.flush().map_err(io)
}

/// A PFM image: `(width, height, channels, data)` with rows top to bottom.
pub fn read_pfm(path: &Path) -> Result<(u32, u32, usize, Vec<f32>)> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let bad = |m: &str| Error::Usage(format!("{}: not a PFM file: {m}", path.display()));
    let mut fields = Vec::new();
    let mut pos = 0;
    // Header: magic, width, height, scale, separated by white space, one byte before the data.
    while fields.len() < 4 {
        while pos < bytes.len() && bytes[pos].is_ascii_whitespace() {
            pos += 1;
        }
        let start = pos;
        while pos < bytes.len() && !bytes[pos].is_ascii_whitespace() {
            pos += 1;
        }
        if start == pos {
            return Err(bad("header ends early"));
        }
        fields.push(String::from_utf8_lossy(&bytes[start..pos]).into_owned());
    }
    pos += 1;
    let channels = match fields[0].as_str() {
        "Pf" => 1,
        "PF" => 3,
        _ => return Err(bad("magic is not Pf or PF")),
    };
    let width: u32 = fields[1].parse().map_err(|_| bad("width"))?;
    let height: u32 = fields[2].parse().map_err(|_| bad("height"))?;
    let scale: f32 = fields[3].parse().map_err(|_| bad("scale"))?;
    let n = (width as u64 * height as u64 * channels as u64) as usize;
    if bytes.len().saturating_sub(pos) != n * 4 {
        return Err(bad("data size does not match the header"));
    }
    let little = scale < 0.0;
    let row = width as usize * channels;
    let mut data = vec![0.0f32; n];
    for (i, c) in bytes[pos..].chunks_exact(4).enumerate() {
        let a = [c[0], c[1], c[2], c[3]];
        let v = if little {
            f32::from_le_bytes(a)
        } else {
            f32::from_be_bytes(a)
        };
        let (r, x) = (i / row, i % row);
        data[(height as usize - 1 - r) * row + x] = v;
    }
    Ok((width, height, channels, data))
}
