//! Caption text in the public-domain 8x8 bitmap font of `font8x8`.

use super::image::RgbImage;
use font8x8::{UnicodeFonts, BASIC_FONTS, LATIN_FONTS};

/// Glyph cell size before scaling.
pub const GLYPH: u32 = 8;

fn glyph(c: char) -> [u8; 8] {
    BASIC_FONTS
        .get(c)
        .or_else(|| LATIN_FONTS.get(c))
        .or_else(|| BASIC_FONTS.get('?'))
        .unwrap_or([0; 8])
}

/// Draws `text` with its top-left corner at (`x`, `y`), each font pixel a `scale` square;
/// whatever falls outside the picture is clipped.
pub fn draw_text(img: &mut RgbImage, x: i64, y: i64, text: &str, scale: u32, color: [u8; 3]) {
    let s = scale.max(1) as i64;
    for (i, c) in text.chars().enumerate() {
        let x0 = x + i as i64 * GLYPH as i64 * s;
        if x0 >= img.width as i64 {
            break;
        }
        for (row, bits) in glyph(c).iter().enumerate() {
            for col in 0..8 {
                if bits >> col & 1 == 0 {
                    continue;
                }
                for dy in 0..s {
                    for dx in 0..s {
                        img.put(x0 + col * s + dx, y + row as i64 * s + dy, color);
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_glyph_pixels() {
        let mut img = RgbImage::filled(40, 20, [255; 3]);
        draw_text(&mut img, 0, 0, "I", 2, [0; 3]);
        let dark = img.pixels.chunks(3).filter(|p| p[0] == 0).count();
        // At scale 2 each font pixel is 4 picture pixels.
        assert_eq!(
            dark,
            4 * glyph('I').iter().map(|b| b.count_ones() as usize).sum::<usize>()
        );
        assert!(dark > 0);
        // Clipped text does not panic.
        draw_text(&mut img, 35, 15, "xyz\u{1F600}", 3, [0; 3]);
    }
}
