//! Pictures of shapes: a small software rasteriser (z-buffer, flat Lambert + ambient shading
//! under a fixed light, supersampled anti-aliasing, thin dark box edges) writing PNG.
//!
//! Pictures are grids of panels: one row per shape, one column per view. Within a view column all
//! shapes share one scale (unless `fit_each`), so before/after pictures compare sizes honestly.

mod camera;
mod demo;
mod image;
mod palette;
mod raster;
mod scene;
mod text;

pub use camera::{Camera, Front, View};
pub use demo::sample_chair;
pub use image::{encode_png, grid, save_png, RgbImage};
pub use palette::{palette_color, part_colors, ColorBy, NO_SOURCE_COLOR, PALETTE, SOURCE_COLORS};
pub use scene::{Geometry, Scene, IMPLIED_LIGHTEN};

use crate::error::{Error, Result};
use crate::geom::Vec3;
use crate::io::export::Rgb;
use crate::structure::Shape;
use raster::{rasterize, Raster, ScreenLine, ScreenTriangle};
use rayon::prelude::*;
use std::path::Path;

/// How to draw.
#[derive(Debug, Clone)]
pub struct RenderOptions {
    /// Size of each panel (one view of one shape) in pixels.
    pub panel_width: u32,
    /// Height of each panel in pixels (at least 16, like the width).
    pub panel_height: u32,
    /// The views, one column each.
    pub views: Vec<View>,
    /// Which way the shapes face.
    pub front: Front,
    /// Colours of shapes given without explicit colours.
    pub color_by: ColorBy,
    /// Whether parts are drawn as boxes, their meshes, or meshes with box wireframes.
    pub geometry: Geometry,
    /// Outline box edges.
    pub edges: bool,
    /// Outline width in output pixels.
    pub edge_width: f32,
    /// Supersampling factor per axis (1 = no anti-aliasing).
    pub supersample: u32,
    /// Write the shape id (or the item's caption) and view name in each panel.
    pub captions: bool,
    /// Frame each shape on its own instead of one scale per view for all shapes.
    pub fit_each: bool,
    /// Colour of the empty picture behind the shapes.
    pub background: Rgb,
}

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions {
            panel_width: 800,
            panel_height: 600,
            views: vec![View::ThreeQuarter],
            front: Front::PlusX,
            color_by: ColorBy::Part,
            geometry: Geometry::Auto,
            edges: true,
            edge_width: 1.0,
            supersample: 3,
            captions: false,
            fit_each: false,
            background: [255, 255, 255],
        }
    }
}

/// Largest picture side we make.
pub const MAX_SIDE: u32 = 16384;

impl RenderOptions {
    /// Small captioned panels for galleries of many shapes (300 x 260, 2x supersampling).
    pub fn gallery(views: Vec<View>) -> Self {
        RenderOptions {
            panel_width: 300,
            panel_height: 260,
            views,
            captions: true,
            supersample: 2,
            ..Default::default()
        }
    }

    fn check(&self, rows: usize) -> Result<()> {
        let bad = |m: String| Err(Error::invalid("render options", m));
        if self.panel_width < 16 || self.panel_height < 16 {
            return bad(format!(
                "panel size {}x{} is too small (at least 16x16)",
                self.panel_width, self.panel_height
            ));
        }
        if self.views.is_empty() {
            return bad("no views".into());
        }
        if !(1..=8).contains(&self.supersample) {
            return bad(format!(
                "supersampling {} must be between 1 and 8",
                self.supersample
            ));
        }
        if !(self.edge_width.is_finite() && self.edge_width >= 0.0) {
            return bad(format!(
                "edge width {} is not a non-negative number",
                self.edge_width
            ));
        }
        let (w, h) = (
            self.panel_width as u64 * self.views.len() as u64,
            self.panel_height as u64 * rows as u64,
        );
        if w > MAX_SIDE as u64 || h > MAX_SIDE as u64 {
            return bad(format!(
                "picture of {w}x{h} pixels is too large (at most {MAX_SIDE} a side)"
            ));
        }
        if self.panel_width as u64 * self.panel_height as u64 * (self.supersample as u64).pow(2) > 1 << 28 {
            return bad("panel size times supersampling is too large".into());
        }
        Ok(())
    }
}

/// One shape to draw: its file's folder (for part meshes), optional explicit colours by part
/// index, and an optional caption (else its id).
#[derive(Debug, Clone)]
pub struct RenderItem<'a> {
    /// The shape to draw.
    pub shape: &'a Shape,
    /// Folder that part mesh paths are relative to; `None` fails on a part with a mesh unless
    /// the geometry is `Geometry::Boxes`.
    pub folder: Option<&'a Path>,
    /// Colour per part index (missing parts grey); `None` colours by `RenderOptions::color_by`.
    pub colors: Option<Vec<Rgb>>,
    /// Caption text; `None` uses the shape id.
    pub caption: Option<String>,
}

impl<'a> RenderItem<'a> {
    /// An item with the default colours and caption.
    pub fn new(shape: &'a Shape, folder: Option<&'a Path>) -> Self {
        RenderItem {
            shape,
            folder,
            colors: None,
            caption: None,
        }
    }
}

/// Draws one shape in every view of `opts`.
pub fn render_shape(shape: &Shape, folder: Option<&Path>, opts: &RenderOptions) -> Result<RgbImage> {
    render_items(&[RenderItem::new(shape, folder)], opts)
}

/// Draws several shapes, one row each, coloured by `opts.color_by`.
pub fn render_shapes(shapes: &[(&Shape, Option<&Path>)], opts: &RenderOptions) -> Result<RgbImage> {
    let items: Vec<RenderItem> = shapes.iter().map(|(s, f)| RenderItem::new(s, *f)).collect();
    render_items(&items, opts)
}

/// Screen-space extent of a scene in a view: min and max of screen x and y.
fn extent(scene: &Scene, cam: &Camera) -> Option<[f64; 4]> {
    scene.points().fold(None, |acc, p| {
        let [x, y, _] = cam.project(p);
        Some(match acc {
            None => [x, x, y, y],
            Some([a, b, c, d]) => [a.min(x), b.max(x), c.min(y), d.max(y)],
        })
    })
}

/// Fixed light, in camera coordinates (right, up, toward the viewer): from above and a little
/// right of the viewer, so in the 3/4 view a box's top, front and side get distinct shades
/// (about 0.86, 0.73 and 0.50 of full), the front (a chair's seat and back) the brighter side.
const LIGHT: [f64; 3] = [0.15, 0.45, 0.88];
const AMBIENT: f64 = 0.35;
/// Share of the panel left free on each side.
const MARGIN: f64 = 0.06;
/// Caption font scale: 16-pixel letters, or 8 in narrow panels.
fn caption_scale(opts: &RenderOptions) -> u32 {
    if opts.panel_width >= 480 {
        2
    } else {
        1
    }
}
const CAPTION_COLOR: Rgb = [60, 60, 60];

/// Placement of a scene in a panel: screen point `center` goes to the middle of the drawing
/// area, `scale` output pixels per shape unit.
struct Frame {
    center: [f64; 2],
    scale: f64,
    /// Rows kept free at the top (captions).
    top: f64,
}

fn caption_band(opts: &RenderOptions) -> f64 {
    if opts.captions {
        (text::GLYPH * caption_scale(opts) + 8) as f64
    } else {
        0.0
    }
}

fn draw_panel(scene: &Scene, cam: &Camera, frame: &Frame, opts: &RenderOptions) -> RgbImage {
    let ss = opts.supersample as usize;
    let (w, h) = (opts.panel_width as usize, opts.panel_height as usize);
    let k = frame.scale * ss as f64;
    let mid_x = w as f64 * ss as f64 / 2.0;
    let mid_y = (frame.top + (h as f64 - frame.top) / 2.0) * ss as f64;
    let to_screen = |p: &Vec3, lift: f64| -> [f32; 3] {
        let [x, y, z] = cam.project(p);
        [
            (mid_x + (x - frame.center[0]) * k) as f32,
            (mid_y - (y - frame.center[1]) * k) as f32,
            // Depth in output pixels, so biases are in pixels too.
            ((z + lift) * frame.scale) as f32,
        ]
    };
    let light = {
        let l = cam.right * LIGHT[0] + cam.up * LIGHT[1] + cam.toward * LIGHT[2];
        l.normalize()
    };
    // Coplanar faces of different parts: a later part wins by a hair (1e-3 px per layer).
    let layer_lift = 1e-3 / frame.scale;
    let edge_width = if opts.edges {
        opts.edge_width * ss as f32
    } else {
        0.0
    };
    let mut tris = Vec::with_capacity(scene.triangles.len());
    for t in &scene.triangles {
        let facing = t.normal.dot(&cam.toward);
        if t.closed && facing <= 0.0 {
            continue;
        }
        // Two-sided: meshes from files may be wound either way.
        let n = if facing < 0.0 { -t.normal } else { t.normal };
        let lambert = n.dot(&light).max(0.0);
        let shade = AMBIENT + (1.0 - AMBIENT) * lambert;
        let color = scene::darken(t.color, shade);
        let lift = t.layer as f64 * layer_lift;
        tris.push(ScreenTriangle {
            v: [
                to_screen(&t.p[0], lift),
                to_screen(&t.p[1], lift),
                to_screen(&t.p[2], lift),
            ],
            color,
            edge_color: scene::darken(color, 0.35),
            edges: if t.outline && opts.edges { 0b011 } else { 0 },
        });
    }
    let lines: Vec<ScreenLine> = scene
        .lines
        .iter()
        .map(|l| ScreenLine {
            a: to_screen(&l.a, 0.0),
            b: to_screen(&l.b, 0.0),
            color: l.color,
        })
        .collect();
    let raster = Raster {
        width: w,
        height: h,
        supersample: ss,
        background: opts.background,
        edge_width,
        line_width: opts.edge_width.max(0.5) * ss as f32,
        // Lines on a surface are not hidden by it (depths are in output pixels).
        line_bias: 2.0,
    };
    rasterize(&raster, &tris, &lines)
}

/// Draws several shapes (rows) in every view of `opts` (columns).
pub fn render_items(items: &[RenderItem], opts: &RenderOptions) -> Result<RgbImage> {
    if items.is_empty() {
        return Err(Error::invalid("render", "no shapes to draw"));
    }
    opts.check(items.len())?;
    let scenes: Vec<Scene> = items
        .par_iter()
        .map(|it| {
            let colors = it
                .colors
                .clone()
                .unwrap_or_else(|| part_colors(it.shape, &opts.color_by));
            Scene::build(it.shape, it.folder, &colors, opts.geometry)
        })
        .collect::<Result<_>>()?;
    let cams: Vec<Camera> = opts.views.iter().map(|v| Camera::new(*v, opts.front)).collect();
    let top = caption_band(opts);
    let avail_w = opts.panel_width as f64 * (1.0 - 2.0 * MARGIN);
    let avail_h = (opts.panel_height as f64 - top) * (1.0 - 2.0 * MARGIN);
    // extents[view][item]
    let extents: Vec<Vec<[f64; 4]>> = cams
        .iter()
        .map(|cam| {
            scenes
                .iter()
                .map(|s| extent(s, cam).unwrap_or([0.0; 4]))
                .collect()
        })
        .collect();
    let fit =
        |e: &[f64; 4]| (avail_w / (e[1] - e[0]).max(1e-12)).min(avail_h.max(1.0) / (e[3] - e[2]).max(1e-12));
    // scales[view][item]
    let scales: Vec<Vec<f64>> = extents
        .iter()
        .map(|col| {
            let common = col.iter().map(fit).fold(f64::INFINITY, f64::min);
            col.iter()
                .map(|e| if opts.fit_each { fit(e) } else { common })
                .collect()
        })
        .collect();
    let jobs: Vec<(usize, usize)> = (0..items.len())
        .flat_map(|i| (0..cams.len()).map(move |j| (i, j)))
        .collect();
    let panels: Vec<RgbImage> = jobs
        .par_iter()
        .map(|&(i, j)| {
            let e = extents[j][i];
            let frame = Frame {
                center: [(e[0] + e[1]) / 2.0, (e[2] + e[3]) / 2.0],
                scale: scales[j][i],
                top,
            };
            draw_panel(&scenes[i], &cams[j], &frame, opts)
        })
        .collect();
    let (pw, ph) = (opts.panel_width, opts.panel_height);
    let mut out = RgbImage::filled(pw * cams.len() as u32, ph * items.len() as u32, opts.background);
    for (&(i, j), panel) in jobs.iter().zip(&panels) {
        let (x, y) = (j as u32 * pw, i as u32 * ph);
        out.blit(panel, x, y);
        if opts.captions {
            let mut caption = items[i]
                .caption
                .clone()
                .unwrap_or_else(|| items[i].shape.id.clone());
            if cams.len() > 1 {
                caption = format!("{caption} - {}", opts.views[j].name());
            }
            // Keep the caption inside its panel.
            let fits = (pw.saturating_sub(16) / (text::GLYPH * caption_scale(opts))) as usize;
            let caption: String = caption.chars().take(fits).collect();
            text::draw_text(
                &mut out,
                x as i64 + 8,
                y as i64 + 6,
                &caption,
                caption_scale(opts),
                CAPTION_COLOR,
            );
        }
    }
    Ok(out)
}
