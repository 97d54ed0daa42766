//! An 8-bit RGB picture and its PNG encoding.

use crate::error::{Error, Result};
use std::path::Path;

/// An RGB picture, rows top to bottom, 3 bytes per pixel (sRGB).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RgbImage {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width * height * 3` bytes: R, G, B of each pixel, row by row from the top left.
    pub pixels: Vec<u8>,
}

impl RgbImage {
    /// A picture filled with one colour.
    pub fn filled(width: u32, height: u32, color: [u8; 3]) -> Self {
        let n = width as usize * height as usize;
        let mut pixels = Vec::with_capacity(n * 3);
        for _ in 0..n {
            pixels.extend_from_slice(&color);
        }
        RgbImage {
            width,
            height,
            pixels,
        }
    }

    /// The pixel at column `x`, row `y` (panics outside the picture).
    pub fn get(&self, x: u32, y: u32) -> [u8; 3] {
        let i = (y as usize * self.width as usize + x as usize) * 3;
        [self.pixels[i], self.pixels[i + 1], self.pixels[i + 2]]
    }

    /// Sets a pixel; coordinates outside the picture are ignored.
    pub fn put(&mut self, x: i64, y: i64, color: [u8; 3]) {
        if x < 0 || y < 0 || x >= self.width as i64 || y >= self.height as i64 {
            return;
        }
        let i = (y as usize * self.width as usize + x as usize) * 3;
        self.pixels[i..i + 3].copy_from_slice(&color);
    }

    /// Copies `other` into this picture with its top-left corner at (`x`, `y`), clipped.
    pub fn blit(&mut self, other: &RgbImage, x: u32, y: u32) {
        let w = other.width.min(self.width.saturating_sub(x)) as usize;
        for row in 0..other.height.min(self.height.saturating_sub(y)) as usize {
            let src = row * other.width as usize * 3;
            let dst = ((y as usize + row) * self.width as usize + x as usize) * 3;
            self.pixels[dst..dst + w * 3].copy_from_slice(&other.pixels[src..src + w * 3]);
        }
    }
}

/// Pictures of one size laid out left to right, `per_row` a row, top to bottom (white gaps
/// where the last row is short). `None` for no pictures.
pub fn grid(tiles: &[RgbImage], per_row: usize) -> Option<RgbImage> {
    let first = tiles.first()?;
    let per_row = per_row.clamp(1, tiles.len());
    let (w, h) = (first.width, first.height);
    let rows = tiles.len().div_ceil(per_row) as u32;
    let mut out = RgbImage::filled(w * per_row as u32, h * rows, [255, 255, 255]);
    for (i, t) in tiles.iter().enumerate() {
        out.blit(t, (i % per_row) as u32 * w, (i / per_row) as u32 * h);
    }
    Some(out)
}

/// The PNG file bytes of a picture.
pub fn encode_png(image: &RgbImage) -> Result<Vec<u8>> {
    let mut bytes = Vec::new();
    let fail = |e: png::EncodingError| Error::invalid("png", e.to_string());
    let mut enc = png::Encoder::new(&mut bytes, image.width, image.height);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    // Fast deflate: High took about as long as drawing the picture, for somewhat smaller files.
    enc.set_compression(png::Compression::Fast);
    let mut w = enc.write_header().map_err(fail)?;
    w.write_image_data(&image.pixels).map_err(fail)?;
    w.finish().map_err(fail)?;
    Ok(bytes)
}

/// Writes a picture as PNG, creating the folder.
pub fn save_png(image: &RgbImage, path: &Path) -> Result<()> {
    let bytes = encode_png(image).map_err(|e| e.in_file(path))?;
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(|e| crate::error::Error::io(parent, e))?;
    }
    crate::io::staged::write_file_atomic(path, &bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_lays_tiles_out_in_rows() {
        let tiles: Vec<RgbImage> = (0..3u8).map(|k| RgbImage::filled(2, 1, [k, k, k])).collect();
        let g = grid(&tiles, 2).unwrap();
        assert_eq!((g.width, g.height), (4, 2));
        assert_eq!(g.get(0, 0), [0, 0, 0]);
        assert_eq!(g.get(2, 0), [1, 1, 1]);
        assert_eq!(g.get(1, 1), [2, 2, 2]);
        // The short last row is padded white.
        assert_eq!(g.get(3, 1), [255, 255, 255]);
        assert!(grid(&[], 3).is_none());
    }
}
