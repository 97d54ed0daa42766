//! The z-buffer rasteriser: filled triangles with optional outlined edges, thick lines, and a
//! box-filter downsample for supersampled anti-aliasing.
//!
//! Coordinates are pixels of the (supersampled) canvas, y down; depth grows toward the viewer.

use super::image::RgbImage;

/// A colour and depth buffer.
pub struct Canvas {
    pub width: usize,
    pub height: usize,
    color: Vec<[u8; 3]>,
    depth: Vec<f32>,
}

/// A triangle ready to draw: screen vertices `[x, y, depth]`, fill colour, and which of its
/// edges (bit k: vertex k to vertex k+1) to outline in `edge_color`.
pub struct ScreenTriangle {
    pub v: [[f32; 3]; 3],
    pub color: [u8; 3],
    pub edge_color: [u8; 3],
    pub edges: u8,
}

impl Canvas {
    pub fn new(width: usize, height: usize, background: [u8; 3]) -> Canvas {
        Canvas {
            width,
            height,
            color: vec![background; width * height],
            depth: vec![f32::NEG_INFINITY; width * height],
        }
    }

    /// Draws a triangle with depth test (nearer wins). Outlined edges cover the pixels within
    /// `edge_width` of them, inside the triangle, so outlines are hidden exactly like faces.
    pub fn triangle(&mut self, t: &ScreenTriangle, edge_width: f32) {
        let [a, b, c] = t.v;
        let area = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
        if area.abs() < 1e-12 || !area.is_finite() {
            return;
        }
        let inv_area = 1.0 / area;
        let min_x = a[0].min(b[0]).min(c[0]).floor().max(0.0) as usize;
        let min_y = a[1].min(b[1]).min(c[1]).floor().max(0.0) as usize;
        let max_x = (a[0].max(b[0]).max(c[0]).ceil() as usize).min(self.width);
        let max_y = (a[1].max(b[1]).max(c[1]).ceil() as usize).min(self.height);
        if min_x >= max_x || min_y >= max_y {
            return;
        }
        // Edge function k is zero on the edge opposite vertex k; divided by the area it is the
        // barycentric weight of vertex k.
        let edge = |p: [f32; 3], q: [f32; 3]| {
            let (dx, dy) = (q[0] - p[0], q[1] - p[1]);
            // w(x, y) = cross(q - p, (x, y) - p), scaled to a barycentric weight.
            (-dy * inv_area, dx * inv_area, (p[0] * dy - p[1] * dx) * inv_area)
        };
        let e = [edge(b, c), edge(c, a), edge(a, b)];
        // Distance to the edge opposite vertex k is w_k times the height from vertex k.
        let length = |p: [f32; 3], q: [f32; 3]| ((q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2)).sqrt();
        let height = [
            area.abs() / length(b, c).max(1e-12),
            area.abs() / length(c, a).max(1e-12),
            area.abs() / length(a, b).max(1e-12),
        ];
        // Bit k outlines edge (k, k+1), which is opposite vertex k+2.
        let outlined = [t.edges & 2 != 0, t.edges & 4 != 0, t.edges & 1 != 0];
        let any_edge = t.edges & 7 != 0;
        for y in min_y..max_y {
            let py = y as f32 + 0.5;
            let row = y * self.width;
            for x in min_x..max_x {
                let px = x as f32 + 0.5;
                let w0 = e[0].0 * px + e[0].1 * py + e[0].2;
                let w1 = e[1].0 * px + e[1].1 * py + e[1].2;
                let w2 = 1.0 - w0 - w1;
                if w0 < 0.0 || w1 < 0.0 || w2 < 0.0 {
                    continue;
                }
                let z = w0 * a[2] + w1 * b[2] + w2 * c[2];
                let i = row + x;
                if z <= self.depth[i] {
                    continue;
                }
                self.depth[i] = z;
                let on_edge = any_edge
                    && [w0, w1, w2]
                        .iter()
                        .zip(height)
                        .zip(outlined)
                        .any(|((w, h), o)| o && w * h < edge_width);
                self.color[i] = if on_edge { t.edge_color } else { t.color };
            }
        }
    }

    /// Draws a line of `width` pixels from `a` to `b` where it is not behind what is drawn
    /// (depths are compared after adding `bias`).
    pub fn line(&mut self, a: [f32; 3], b: [f32; 3], color: [u8; 3], width: f32, bias: f32) {
        let len = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
        if !len.is_finite() {
            return;
        }
        let steps = (len * 2.0).ceil().max(1.0) as usize;
        let r = (width * 0.5).max(0.5);
        for s in 0..=steps {
            let t = s as f32 / steps as f32;
            let p = [0, 1, 2].map(|k| a[k] + (b[k] - a[k]) * t);
            let x0 = (p[0] - r).round().max(0.0) as usize;
            let y0 = (p[1] - r).round().max(0.0) as usize;
            let x1 = ((p[0] + r).round().max(0.0) as usize).min(self.width);
            let y1 = ((p[1] + r).round().max(0.0) as usize).min(self.height);
            for y in y0..y1 {
                for x in x0..x1 {
                    let i = y * self.width + x;
                    if p[2] + bias >= self.depth[i] {
                        self.color[i] = color;
                    }
                }
            }
        }
    }

    /// Averages `factor` x `factor` blocks into one pixel.
    pub fn downsample(&self, factor: usize) -> RgbImage {
        let f = factor.max(1);
        let (w, h) = (self.width / f, self.height / f);
        let mut pixels = Vec::with_capacity(w * h * 3);
        let n = (f * f) as u32;
        for y in 0..h {
            for x in 0..w {
                let mut sum = [0u32; 3];
                for dy in 0..f {
                    let row = (y * f + dy) * self.width + x * f;
                    for c in &self.color[row..row + f] {
                        for k in 0..3 {
                            sum[k] += c[k] as u32;
                        }
                    }
                }
                pixels.extend(sum.map(|s| ((s + n / 2) / n) as u8));
            }
        }
        RgbImage {
            width: w as u32,
            height: h as u32,
            pixels,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const RED: [u8; 3] = [255, 0, 0];
    const BLUE: [u8; 3] = [0, 0, 255];
    const BLACK: [u8; 3] = [0, 0, 0];
    const WHITE: [u8; 3] = [255, 255, 255];

    fn tri(v: [[f32; 3]; 3], color: [u8; 3], edges: u8) -> ScreenTriangle {
        ScreenTriangle {
            v,
            color,
            edge_color: BLACK,
            edges,
        }
    }

    #[test]
    fn nearer_triangle_wins_in_either_order() {
        let far = tri([[0.0, 0.0, 0.0], [20.0, 0.0, 0.0], [0.0, 20.0, 0.0]], RED, 0);
        // Wound the other way round: both orientations fill.
        let near = tri([[2.0, 2.0, 1.0], [2.0, 12.0, 1.0], [12.0, 2.0, 1.0]], BLUE, 0);
        for order in [[&far, &near], [&near, &far]] {
            let mut c = Canvas::new(20, 20, WHITE);
            for t in order {
                c.triangle(t, 0.0);
            }
            let img = c.downsample(1);
            assert_eq!(img.get(4, 4), BLUE);
            assert_eq!(img.get(15, 2), RED);
            assert_eq!(img.get(19, 19), WHITE);
        }
    }

    #[test]
    fn outlines_only_flagged_edges() {
        let mut c = Canvas::new(40, 40, WHITE);
        // Right triangle: edge 0 (a-b) along y = 0, edge 1 (b-c) the hypotenuse, edge 2 (c-a) x = 0.
        c.triangle(
            &tri([[0.0, 0.0, 0.0], [40.0, 0.0, 0.0], [0.0, 40.0, 0.0]], RED, 1),
            2.0,
        );
        let img = c.downsample(1);
        assert_eq!(img.get(10, 0), BLACK);
        assert_eq!(img.get(10, 1), BLACK);
        assert_eq!(img.get(10, 3), RED);
        assert_eq!(img.get(0, 10), RED); // edge 2 not flagged
        assert_eq!(img.get(19, 19), RED); // hypotenuse not flagged
    }

    #[test]
    fn lines_respect_depth() {
        let mut c = Canvas::new(20, 20, WHITE);
        c.triangle(
            &tri([[0.0, 0.0, 0.0], [20.0, 0.0, 0.0], [0.0, 20.0, 0.0]], RED, 0),
            0.0,
        );
        c.line([0.0, 15.0, -1.0], [20.0, 15.0, -1.0], BLUE, 1.0, 0.0);
        c.line([0.0, 2.0, 1.0], [20.0, 2.0, 1.0], BLUE, 1.0, 0.0);
        let img = c.downsample(1);
        assert_eq!(img.get(2, 15), RED); // behind the triangle
        assert_eq!(img.get(18, 15), BLUE); // over the background
        assert_eq!(img.get(5, 2), BLUE); // in front
    }

    #[test]
    fn downsample_averages_blocks() {
        let mut c = Canvas::new(4, 2, WHITE);
        c.triangle(
            &tri([[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [2.0, 2.0, 0.0]], BLACK, 0),
            0.0,
        );
        c.triangle(
            &tri([[0.0, 0.0, 0.0], [2.0, 2.0, 0.0], [0.0, 2.0, 0.0]], BLACK, 0),
            0.0,
        );
        let img = c.downsample(2);
        assert_eq!((img.width, img.height), (2, 1));
        assert_eq!(img.get(0, 0), BLACK);
        assert_eq!(img.get(1, 0), WHITE);
    }
}
