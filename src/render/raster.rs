//! The z-buffer rasteriser: filled triangles with optional outlined edges, thick lines, and a
//! box-filter downsample for supersampled anti-aliasing.
//!
//! Coordinates are pixels of the supersampled picture, y down; depth grows toward the viewer.
//! The picture is made in bands of rows, each drawn and downsampled on its own (in parallel),
//! so the supersampled buffers stay small enough for the cache.

use super::image::RgbImage;
use rayon::prelude::*;

/// A triangle ready to draw: screen vertices `[x, y, depth]`, fill colour, and which of its
/// edges (bit k: vertex k to vertex k+1) to outline in `edge_color`.
pub struct ScreenTriangle {
    pub v: [[f32; 3]; 3],
    pub color: [u8; 3],
    pub edge_color: [u8; 3],
    pub edges: u8,
}

/// A line from `a` to `b` (screen `[x, y, depth]`).
pub struct ScreenLine {
    pub a: [f32; 3],
    pub b: [f32; 3],
    pub color: [u8; 3],
}

/// What to make: output size, supersampling factor and the widths (in supersampled pixels).
pub struct Raster {
    pub width: usize,
    pub height: usize,
    pub supersample: usize,
    pub background: [u8; 3],
    /// Outlines cover pixels this close to outlined edges.
    pub edge_width: f32,
    pub line_width: f32,
    /// Lines show where they are at most this far behind what is drawn.
    pub line_bias: f32,
}

/// Output rows per band.
const BAND_ROWS: usize = 8;

/// A triangle prepared for filling: barycentric weights as linear functions of the pixel,
/// depth per vertex, and per-edge outline thresholds.
struct Setup {
    /// Weight k = `w[k].0 * x + w[k].1 * y + w[k].2`.
    w: [(f32, f32, f32); 3],
    z: [f32; 3],
    /// Pixels with weight k below `outline[k]` lie on an outlined edge (negative: none).
    outline: [f32; 3],
    x_range: (f32, f32),
    y_range: (usize, usize),
    color: u32,
    edge_color: u32,
}

impl Setup {
    fn new(t: &ScreenTriangle, edge_width: f32) -> Option<Setup> {
        let [a, b, c] = t.v;
        let area = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
        if area.abs() < 1e-12 || !area.is_finite() {
            return None;
        }
        let inv_area = 1.0 / area;
        // Weight k is zero on the edge opposite vertex k and one at vertex k.
        let edge = |p: [f32; 3], q: [f32; 3]| {
            let (dx, dy) = (q[0] - p[0], q[1] - p[1]);
            // cross(q - p, (x, y) - p), scaled to a barycentric weight.
            (-dy * inv_area, dx * inv_area, (p[0] * dy - p[1] * dx) * inv_area)
        };
        let length = |p: [f32; 3], q: [f32; 3]| ((q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2)).sqrt();
        // Distance to the edge opposite vertex k is its weight times the height from vertex k;
        // bit k of `edges` outlines edge (k, k+1), which is opposite vertex k+2.
        let threshold = |bit: u8, p: [f32; 3], q: [f32; 3]| {
            if t.edges & bit != 0 {
                edge_width * length(p, q) / area.abs()
            } else {
                -1.0
            }
        };
        let min_y = a[1].min(b[1]).min(c[1]).floor().max(0.0) as usize;
        let max_y = a[1].max(b[1]).max(c[1]).ceil().max(0.0) as usize;
        Some(Setup {
            w: [edge(b, c), edge(c, a), edge(a, b)],
            z: [a[2], b[2], c[2]],
            outline: [threshold(2, b, c), threshold(4, c, a), threshold(1, a, b)],
            x_range: (a[0].min(b[0]).min(c[0]), a[0].max(b[0]).max(c[0])),
            y_range: (min_y, max_y),
            color: pack(t.color),
            edge_color: pack(t.edge_color),
        })
    }

    /// Fills the part of the triangle in rows `y0..y1` of a band whose buffers start at row `y0`.
    fn fill(&self, color: &mut [u32], depth: &mut [f32], width: usize, y0: usize, y1: usize) {
        let (ys, ye) = (self.y_range.0.max(y0), self.y_range.1.min(y1));
        let w = &self.w;
        for y in ys..ye {
            let py = y as f32 + 0.5;
            // Weight k at this row is a_k * x + c_k: intersect the three half-lines w_k >= 0.
            let mut lo = self.x_range.0;
            let mut hi = self.x_range.1;
            for (a, b, c) in w {
                let c = b * py + c;
                if *a > 0.0 {
                    lo = lo.max(-c / a);
                } else if *a < 0.0 {
                    hi = hi.min(-c / a);
                } else if c < 0.0 {
                    hi = f32::NEG_INFINITY;
                }
            }
            // Pixel centers x + 0.5 in [lo, hi], one pixel of slack each side (tested below).
            let xs = (lo - 1.5).max(0.0) as usize;
            let xe = ((hi + 0.5).max(0.0) as usize + 1).min(width);
            let row = (y - y0) * width;
            for x in xs..xe {
                let px = x as f32 + 0.5;
                let w0 = w[0].0 * px + w[0].1 * py + w[0].2;
                let w1 = w[1].0 * px + w[1].1 * py + w[1].2;
                let w2 = 1.0 - w0 - w1;
                if w0 < 0.0 || w1 < 0.0 || w2 < 0.0 {
                    continue;
                }
                let z = w0 * self.z[0] + w1 * self.z[1] + w2 * self.z[2];
                let i = row + x;
                if z <= depth[i] {
                    continue;
                }
                depth[i] = z;
                let on_edge = w0 < self.outline[0] || w1 < self.outline[1] || w2 < self.outline[2];
                color[i] = if on_edge { self.edge_color } else { self.color };
            }
        }
    }
}

impl Setup {
    fn rows(&self) -> (usize, usize) {
        self.y_range
    }
}

/// Stamps the part of a line within supersampled rows `y0..y1` into a band.
fn stamp_line(
    l: &ScreenLine,
    r: &Raster,
    color: &mut [u32],
    depth: &mut [f32],
    width: usize,
    y0: usize,
    y1: usize,
) {
    let (a, b) = (l.a, l.b);
    let len = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
    if !len.is_finite() {
        return;
    }
    let half = (r.line_width * 0.5).max(0.5);
    // Only the stretch of the line whose stamps reach these rows.
    let (lo, hi) = (y0 as f32 - half - 1.0, y1 as f32 + half + 1.0);
    let dy = b[1] - a[1];
    let (t0, t1) = if dy.abs() < 1e-6 {
        if a[1] < lo || a[1] > hi {
            return;
        }
        (0.0, 1.0)
    } else {
        let (ta, tb) = ((lo - a[1]) / dy, (hi - a[1]) / dy);
        (ta.min(tb).max(0.0), ta.max(tb).min(1.0))
    };
    if t0 > t1 {
        return;
    }
    let steps = (len * (t1 - t0) * 2.0).ceil().max(1.0) as usize;
    let packed = pack(l.color);
    for s in 0..=steps {
        let t = t0 + (t1 - t0) * s as f32 / steps as f32;
        let p = [0, 1, 2].map(|k| a[k] + (b[k] - a[k]) * t);
        let xs = (p[0] - half).round().max(0.0) as usize;
        let xe = ((p[0] + half).round().max(0.0) as usize).min(width);
        let ys = ((p[1] - half).round().max(0.0) as usize).max(y0);
        let ye = ((p[1] + half).round().max(0.0) as usize).min(y1);
        for y in ys..ye {
            for x in xs..xe {
                let i = (y - y0) * width + x;
                if p[2] + r.line_bias >= depth[i] {
                    color[i] = packed;
                }
            }
        }
    }
}

/// Draws triangles (depth-tested, in order) and then lines, and downsamples to the output size.
pub fn rasterize(r: &Raster, tris: &[ScreenTriangle], lines: &[ScreenLine]) -> RgbImage {
    let f = r.supersample.max(1);
    let (w, h) = (r.width, r.height);
    let sw = w * f;
    let setups: Vec<Setup> = tris.iter().filter_map(|t| Setup::new(t, r.edge_width)).collect();
    let mut pixels = vec![0u8; w * h * 3];
    let n = (f * f) as u32;
    let bg = pack(r.background);
    pixels
        .par_chunks_mut((BAND_ROWS * w * 3).max(1))
        .enumerate()
        .for_each_init(
            || (Vec::new(), Vec::new()),
            |(color, depth), (band, out)| {
                let out_rows = out.len() / (w * 3).max(1);
                let (y0, y1) = (band * BAND_ROWS * f, (band * BAND_ROWS + out_rows) * f);
                let size = (y1 - y0) * sw;
                color.clear();
                color.resize(size, bg);
                depth.clear();
                depth.resize(size, f32::NEG_INFINITY);
                for s in &setups {
                    let (ys, ye) = s.rows();
                    if ys < y1 && ye > y0 {
                        s.fill(color, depth, sw, y0, y1);
                    }
                }
                for l in lines {
                    stamp_line(l, r, color, depth, sw, y0, y1);
                }
                downsample_rows(color, sw, f, n, out, w);
            },
        );
    RgbImage {
        width: w as u32,
        height: h as u32,
        pixels,
    }
}

/// Averages `f` x `f` blocks of a band of packed colours into output rows.
fn downsample_rows(color: &[u32], sw: usize, f: usize, n: u32, out: &mut [u8], w: usize) {
    let mut sums = vec![0u32; w * 3];
    for (oy, out_row) in out.chunks_exact_mut(w * 3).enumerate() {
        sums.iter_mut().for_each(|s| *s = 0);
        for dy in 0..f {
            let row = &color[(oy * f + dy) * sw..][..w * f];
            for (block, s) in row.chunks_exact(f).zip(sums.chunks_exact_mut(3)) {
                for &c in block {
                    s[0] += c >> 16;
                    s[1] += (c >> 8) & 0xff;
                    s[2] += c & 0xff;
                }
            }
        }
        for (o, s) in out_row.iter_mut().zip(&sums) {
            *o = ((s + n / 2) / n) as u8;
        }
    }
}

fn pack(c: [u8; 3]) -> u32 {
    (c[0] as u32) << 16 | (c[1] as u32) << 8 | c[2] as u32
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

    fn raster(width: usize, height: usize, supersample: usize, edge_width: f32) -> Raster {
        Raster {
            width,
            height,
            supersample,
            background: WHITE,
            edge_width,
            line_width: 1.0,
            line_bias: 0.0,
        }
    }

    #[test]
    fn nearer_triangle_wins_in_either_order() {
        let far = || tri([[0.0, 0.0, 0.0], [20.0, 0.0, 0.0], [0.0, 20.0, 0.0]], RED, 0);
        // Wound the other way round: both orientations fill.
        let near = || tri([[2.0, 2.0, 1.0], [2.0, 12.0, 1.0], [12.0, 2.0, 1.0]], BLUE, 0);
        for tris in [vec![far(), near()], vec![near(), far()]] {
            let img = rasterize(&raster(20, 20, 1, 0.0), &tris, &[]);
            assert_eq!(img.get(4, 4), BLUE);
            assert_eq!(img.get(15, 2), RED);
            assert_eq!(img.get(19, 19), WHITE);
        }
    }

    #[test]
    fn triangles_spanning_bands_fill_without_gaps() {
        // A tall thin sliver crosses many bands; every row must be filled.
        let t = tri([[9.0, 0.0, 0.0], [12.0, 0.0, 0.0], [9.0, 100.0, 0.0]], RED, 0);
        let img = rasterize(&raster(20, 100, 1, 0.0), &[t], &[]);
        // Column 9's centre (9.5) is inside while 12 - 3y/100 > 9.5.
        for y in 0..83 {
            assert_eq!(img.get(9, y), RED, "row {y}");
        }
        assert_eq!(img.get(9, 85), WHITE);
        assert_eq!(img.get(12, 5), WHITE);
    }

    #[test]
    fn outlines_only_flagged_edges() {
        // Right triangle: edge 0 (a-b) along y = 0, edge 1 (b-c) the hypotenuse, edge 2 (c-a) x = 0.
        let t = tri([[0.0, 0.0, 0.0], [40.0, 0.0, 0.0], [0.0, 40.0, 0.0]], RED, 1);
        let img = rasterize(&raster(40, 40, 1, 2.0), &[t], &[]);
        assert_eq!(img.get(10, 0), BLACK);
        assert_eq!(img.get(10, 1), BLACK);
        assert_eq!(img.get(10, 3), RED);
        assert_eq!(img.get(0, 10), RED); // edge 2 not flagged
        assert_eq!(img.get(19, 19), RED); // hypotenuse not flagged
    }

    #[test]
    fn lines_respect_depth() {
        let t = tri([[0.0, 0.0, 0.0], [20.0, 0.0, 0.0], [0.0, 20.0, 0.0]], RED, 0);
        let line = |y: f32, z: f32| ScreenLine {
            a: [0.0, y, z],
            b: [20.0, y, z],
            color: BLUE,
        };
        // A steep line crossing all bands.
        let steep = ScreenLine {
            a: [19.0, 0.0, 1.0],
            b: [19.0, 20.0, 1.0],
            color: BLUE,
        };
        let img = rasterize(
            &raster(20, 20, 1, 0.0),
            &[t],
            &[line(15.0, -1.0), line(2.0, 1.0), steep],
        );
        assert_eq!(img.get(2, 15), RED); // behind the triangle
        assert_eq!(img.get(17, 15), BLUE); // over the background
        assert_eq!(img.get(5, 2), BLUE); // in front
        for y in 1..19 {
            assert_eq!(img.get(19, y), BLUE, "row {y}");
        }
    }

    #[test]
    fn supersampling_averages_blocks() {
        let tris = [
            tri([[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [2.0, 2.0, 0.0]], BLACK, 0),
            tri([[0.0, 0.0, 0.0], [2.0, 2.0, 0.0], [0.0, 2.0, 0.0]], BLACK, 0),
            // Covers the left half of output pixel (1, 0).
            tri([[2.0, 0.0, 0.0], [3.0, 0.0, 0.0], [3.0, 2.0, 0.0]], BLACK, 0),
            tri([[2.0, 0.0, 0.0], [3.0, 2.0, 0.0], [2.0, 2.0, 0.0]], BLACK, 0),
        ];
        let img = rasterize(&raster(3, 1, 2, 0.0), &tris, &[]);
        assert_eq!((img.width, img.height), (3, 1));
        assert_eq!(img.get(0, 0), BLACK);
        assert_eq!(img.get(1, 0), [128, 128, 128]);
        assert_eq!(img.get(2, 0), WHITE);
    }
}
