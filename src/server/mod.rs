//! The interactive tool: a local web page to pick parts of two shapes, compose them and look at
//! the result. [`respond`] answers one request (so it is tested without sockets); [`serve`] runs
//! it behind a small HTTP server bound to the address given (127.0.0.1 by default in the CLI).

use crate::compose::{ComposeOptions, Source};
use crate::error::{Error, Result};
use crate::geom::Vec3;
use crate::model::Model;
use crate::render::{
    encode_png, palette_color, part_colors, render_items, ColorBy, RenderItem, RenderOptions, View,
};
use crate::structure::{Part, Shape};
use axum::response::IntoResponse;
use serde::Deserialize;
use std::collections::{HashMap, VecDeque};
use std::sync::Mutex;

/// Results kept for download (oldest dropped first).
const KEPT_RESULTS: usize = 16;

/// Shape pictures kept for the gallery (about 20 kB each; the cache starts over when full).
const KEPT_THUMBNAILS: usize = 512;

/// A kept result: its number, the before/after picture (PNG bytes) and the composed shape (JSON).
struct Kept {
    n: u64,
    png: Vec<u8>,
    json: String,
    /// The shape after each iteration (the input first), with the energies: the page replays
    /// the composition from it.
    history: String,
    /// The composed shape (with provenance) and its sources with their mesh folders: the GLB
    /// download is built from them when asked for ([`result_glb`]), not on every composition.
    composed: Shape,
    sources: Vec<(Shape, Option<std::path::PathBuf>, nalgebra::Matrix3<f64>)>,
    /// Colour of each composed part (by source).
    colors: Vec<crate::io::export::Rgb>,
}

/// three.js (r170, MIT, see assets/THREE-LICENSE), shipped inside the binary: the page needs
/// no network.
const ASSETS: &[(&str, &str, &[u8])] = &[
    (
        "/assets/three.module.min.js",
        "text/javascript; charset=utf-8",
        include_bytes!("assets/three.module.min.js"),
    ),
    (
        "/assets/jsm/controls/OrbitControls.js",
        "text/javascript; charset=utf-8",
        include_bytes!("assets/jsm/controls/OrbitControls.js"),
    ),
    (
        "/assets/jsm/controls/TransformControls.js",
        "text/javascript; charset=utf-8",
        include_bytes!("assets/jsm/controls/TransformControls.js"),
    ),
    (
        "/assets/THREE-LICENSE",
        "text/plain; charset=utf-8",
        include_bytes!("assets/THREE-LICENSE"),
    ),
];

/// Every part instance's triangles (part meshes where `folder` has them, boxes otherwise) with
/// its part index and colour: what the page's 3D views draw and pick from.
fn mesh_json(
    shape: &Shape,
    folder: Option<&std::path::Path>,
    colors: &[crate::io::export::Rgb],
) -> Result<serde_json::Value> {
    let parts = crate::io::export::placed_parts(shape, folder, folder.is_some())?;
    let round = |x: f64| (x * 1e5).round() / 1e5;
    let items: Vec<serde_json::Value> = parts
        .iter()
        .map(|p| {
            let color = colors.get(p.instance.part).copied().unwrap_or([160, 160, 160]);
            serde_json::json!({
                "part": p.instance.part,
                "instance": p.instance.instance,
                "color": hex(color),
                "positions": p.mesh.positions.iter().flat_map(|v| [round(v.x), round(v.y), round(v.z)]).collect::<Vec<_>>(),
                "triangles": p.mesh.triangles.iter().flatten().collect::<Vec<_>>(),
            })
        })
        .collect();
    Ok(serde_json::json!({ "id": shape.id, "parts": items }))
}

/// The latest results and the last number given out.
#[derive(Default)]
struct Results {
    last: u64,
    kept: VecDeque<Kept>,
}

/// What the server holds: the model, the shapes on offer and the latest results.
pub struct State {
    model: Model,
    shapes: Vec<Shape>,
    /// The folder each shape's mesh paths are relative to (`None`: boxes only).
    folders: Vec<Option<std::path::PathBuf>>,
    by_id: HashMap<String, usize>,
    results: Mutex<Results>,
    /// Gallery pictures drawn so far, by shape index.
    thumbnails: Mutex<HashMap<usize, Vec<u8>>>,
    /// Whether the page turns source B to its most plausible quarter turn when a shape is
    /// picked ([`State::with_auto_orient`]).
    auto_orient: bool,
}

impl State {
    /// Serves `shapes` (looked up by id; of equal ids the last wins) with `model`. Errors when
    /// there are no shapes.
    pub fn new(model: Model, shapes: Vec<Shape>) -> Result<State> {
        let folders = vec![None; shapes.len()];
        State::with_folders(model, shapes, folders)
    }

    /// [`State::new`] for shapes whose part meshes live in `folders` (one per shape, the
    /// shape file's folder): their pictures show the meshes.
    pub fn with_folders(
        model: Model,
        shapes: Vec<Shape>,
        folders: Vec<Option<std::path::PathBuf>>,
    ) -> Result<State> {
        if folders.len() != shapes.len() {
            return Err(Error::invalid(
                "server",
                format!("{} mesh folders for {} shapes", folders.len(), shapes.len()),
            ));
        }
        if shapes.is_empty() {
            return Err(Error::invalid("server", "no shapes to offer"));
        }
        let by_id = shapes
            .iter()
            .enumerate()
            .map(|(i, s)| (s.id.clone(), i))
            .collect();
        Ok(State {
            model,
            shapes,
            folders,
            by_id,
            results: Mutex::new(Results::default()),
            thumbnails: Mutex::new(HashMap::new()),
            auto_orient: false,
        })
    }

    /// Has the page auto-orient source B whenever a shape is picked (for datasets whose shapes
    /// face every which way, such as PSB; off by default).
    pub fn with_auto_orient(self, on: bool) -> State {
        State {
            auto_orient: on,
            ..self
        }
    }

    fn shape(&self, id: &str) -> std::result::Result<(&Shape, Option<&std::path::Path>), Reply> {
        self.by_id
            .get(id)
            .map(|&i| (&self.shapes[i], self.folders[i].as_deref()))
            .ok_or_else(|| Reply::error(404, &format!("no shape {id:?}")))
    }
}

/// An HTTP answer.
#[derive(Debug, Clone, PartialEq)]
pub struct Reply {
    /// HTTP status code: 200, or 400, 404, 405 or 500 with a JSON `{"error": ...}` body.
    pub status: u16,
    /// Value of the Content-Type header.
    pub content_type: &'static str,
    /// The response bytes (HTML, JSON or PNG).
    pub body: Vec<u8>,
}

impl Reply {
    fn json(value: &serde_json::Value) -> Reply {
        Reply {
            status: 200,
            content_type: "application/json",
            body: value.to_string().into_bytes(),
        }
    }

    fn error(status: u16, message: &str) -> Reply {
        Reply {
            status,
            content_type: "application/json",
            body: serde_json::json!({ "error": message }).to_string().into_bytes(),
        }
    }

    fn png(bytes: Vec<u8>) -> Reply {
        Reply {
            status: 200,
            content_type: "image/png",
            body: bytes,
        }
    }
}

/// A composition request from the page.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ComposeRequest {
    a: String,
    a_parts: Vec<usize>,
    b: String,
    b_parts: Vec<usize>,
    #[serde(default = "default_eta")]
    eta: f64,
    #[serde(default)]
    offset_b: [f64; 3],
    #[serde(default = "default_iterations")]
    iterations: usize,
    /// Turn of source B about the up axis, in degrees.
    #[serde(default)]
    rotate_b: f64,
    /// Uniform scale of source B about its centre.
    #[serde(default = "default_scale")]
    scale_b: f64,
}

fn default_scale() -> f64 {
    1.0
}

fn default_eta() -> f64 {
    0.7
}

fn default_iterations() -> usize {
    20
}

fn hex(c: [u8; 3]) -> String {
    format!("#{:02x}{:02x}{:02x}", c[0], c[1], c[2])
}

fn picture(items: &[RenderItem], views: Vec<View>, w: u32, h: u32) -> Result<Vec<u8>> {
    let opts = RenderOptions {
        panel_width: w,
        panel_height: h,
        views,
        captions: true,
        supersample: 2,
        ..Default::default()
    };
    encode_png(&render_items(items, &opts)?)
}

/// Answers one request: `GET /`, `GET /assets/...` (three.js), `GET /api/settings`,
/// `GET /api/shapes`, `GET /api/shape/<id>.png|.json`, `GET /api/mesh/<id>.json`,
/// `POST /api/compose`, `POST /api/orient`, `GET /api/result/<n>.png|.json|.mesh.json|.history.json|.glb`
/// (the streamed composition, `POST /api/compose/stream`, is [`serve`]'s).
pub fn respond(state: &State, method: &str, url: &str, body: &[u8]) -> Reply {
    let raw = url.split('?').next().unwrap_or(url);
    let Ok(decoded) = percent_encoding::percent_decode_str(raw).decode_utf8() else {
        return Reply::error(400, "the URL path is not valid UTF-8 once percent-decoded");
    };
    let path: &str = &decoded;
    match (method, path) {
        ("GET", "/") => Reply {
            status: 200,
            content_type: "text/html; charset=utf-8",
            body: PAGE.as_bytes().to_vec(),
        },
        ("GET", p) if ASSETS.iter().any(|(name, _, _)| *name == p) => {
            let (_, content_type, body) = ASSETS.iter().find(|(name, _, _)| *name == p).expect("found");
            Reply {
                status: 200,
                content_type,
                body: body.to_vec(),
            }
        }
        ("GET", p) if p.starts_with("/api/mesh/") && p.ends_with(".json") => {
            let id = &p["/api/mesh/".len()..p.len() - ".json".len()];
            let (shape, folder) = match state.shape(id) {
                Ok(s) => s,
                Err(r) => return r,
            };
            let colors: Vec<_> = (0..shape.parts.len()).map(palette_color).collect();
            match mesh_json(shape, folder, &colors) {
                Ok(v) => Reply::json(&v),
                Err(e) => Reply::error(500, &e.to_string()),
            }
        }
        ("GET", "/api/settings") => Reply::json(&serde_json::json!({ "auto_orient": state.auto_orient })),
        ("GET", "/api/shapes") => Reply::json(&serde_json::Value::Array(
            state
                .shapes
                .iter()
                .map(|s| serde_json::json!({"id": s.id, "parts": s.parts.len(), "category": s.category}))
                .collect(),
        )),
        ("GET", p) if p.starts_with("/api/shape/") => {
            let name = &p["/api/shape/".len()..];
            let (id, ext) = match name.rsplit_once('.') {
                Some(x) => x,
                None => return Reply::error(404, "expected .png or .json"),
            };
            let (shape, folder) = match state.shape(id) {
                Ok(s) => s,
                Err(r) => return r,
            };
            match ext {
                "json" => Reply::json(&serde_json::json!({
                    "id": shape.id,
                    // Assembly moves this point (the centre of the bounds) to the origin.
                    "centre": bounds_centre(shape),
                    "diagonal": shape.diagonal(),
                    "parts": shape.parts.iter().enumerate().map(|(i, p)| serde_json::json!({
                        "index": i,
                        "color": hex(palette_color(i)),
                        "label": p.label,
                        "size": [p.obb.lengths.x, p.obb.lengths.y, p.obb.lengths.z],
                        "center": [p.obb.center.x, p.obb.center.y, p.obb.center.z],
                    })).collect::<Vec<_>>(),
                })),
                "png" => {
                    let index = state.by_id[&shape.id];
                    if let Some(png) = state.thumbnails.lock().expect("thumbnails lock").get(&index) {
                        return Reply::png(png.clone());
                    }
                    let mut item = RenderItem::new(shape, folder);
                    item.colors = Some(part_colors(shape, &ColorBy::Part));
                    item.caption = Some(shape.id.clone());
                    match picture(&[item], vec![View::ThreeQuarter], 320, 280) {
                        Ok(b) => {
                            let mut kept = state.thumbnails.lock().expect("thumbnails lock");
                            if kept.len() >= KEPT_THUMBNAILS {
                                kept.clear();
                            }
                            kept.insert(index, b.clone());
                            Reply::png(b)
                        }
                        Err(e) => Reply::error(500, &e.to_string()),
                    }
                }
                _ => Reply::error(404, "expected .png or .json"),
            }
        }
        ("POST", "/api/compose") => match compose_request(state, body, &mut |_| {}) {
            Ok(v) => Reply::json(&v),
            Err(e) => Reply::error(400, &e.to_string()),
        },
        ("POST", "/api/orient") => match orient_request(state, body) {
            Ok(v) => Reply::json(&v),
            Err(e) => Reply::error(400, &e.to_string()),
        },
        ("GET", p) if p.starts_with("/api/result/") => {
            let name = &p["/api/result/".len()..];
            let Some((n, kind)) = [".mesh.json", ".history.json", ".glb", ".png", ".json"]
                .into_iter()
                .find_map(|suffix| name.strip_suffix(suffix).map(|n| (n, suffix)))
            else {
                return Reply::error(404, "expected .png, .json, .glb, .mesh.json or .history.json");
            };
            let results = state.results.lock().expect("results lock");
            let Some(k) = n
                .parse::<u64>()
                .ok()
                .and_then(|n| results.kept.iter().find(|r| r.n == n))
            else {
                return Reply::error(404, "no such result (only the latest are kept)");
            };
            let json = |body: &str| Reply {
                status: 200,
                content_type: "application/json",
                body: body.as_bytes().to_vec(),
            };
            match kind {
                ".png" => Reply::png(k.png.clone()),
                ".json" => json(&k.json),
                ".history.json" => json(&k.history),
                _ => {
                    // Meshes are carried over now, outside the lock (it takes a while).
                    let (composed, sources, colors) =
                        (k.composed.clone(), k.sources.clone(), k.colors.clone());
                    drop(results);
                    let sources: Vec<_> = sources.iter().map(|(s, f, r)| (s, f.as_deref(), *r)).collect();
                    let made = if kind == ".glb" {
                        result_glb(&composed, &sources, &colors).map(|body| Reply {
                            status: 200,
                            content_type: "model/gltf-binary",
                            body,
                        })
                    } else {
                        with_transferred_meshes(&composed, &sources, |shape, dir| {
                            mesh_json(shape, Some(dir), &colors)
                        })
                        .map(|v| Reply::json(&v))
                    };
                    made.unwrap_or_else(|e| Reply::error(500, &e.to_string()))
                }
            }
        }
        ("GET", _) => Reply::error(404, &format!("no page {path}")),
        _ => Reply::error(405, &format!("{method} is not supported here")),
    }
}

/// The composed shape as binary glTF with the sources' part meshes (where they have them)
/// moved onto its boxes, as `scores compose` writes composed.glb. The meshes pass through a
/// private temporary folder, removed before returning.
fn result_glb(
    result: &Shape,
    sources: &[(&Shape, Option<&std::path::Path>, nalgebra::Matrix3<f64>)],
    colors: &[crate::io::export::Rgb],
) -> Result<Vec<u8>> {
    with_transferred_meshes(result, sources, |shape, dir| {
        let file = dir.join("composed.glb");
        let opts = crate::io::export::ExportOptions {
            colors: colors.to_vec(),
            ..Default::default()
        };
        crate::io::export::export_shape(shape, Some(dir), &file, &opts)?;
        crate::error::read_file(&file)
    })
}

/// Calls `f` with the result whose parts carry the sources' meshes moved onto their boxes (as
/// `scores compose` writes them), in a scratch folder removed afterwards.
fn with_transferred_meshes<T>(
    result: &Shape,
    sources: &[(&Shape, Option<&std::path::Path>, nalgebra::Matrix3<f64>)],
    f: impl FnOnce(&Shape, &std::path::Path) -> Result<T>,
) -> Result<T> {
    use crate::transfer::{transfer_meshes, SourceGeometry};
    static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let n = NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let dir = std::env::temp_dir().join(format!("scores-serve-{}-{n}", std::process::id()));
    let made = (|| {
        std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
        let geometry: Vec<SourceGeometry> = sources
            .iter()
            .map(|(shape, folder, rotation)| SourceGeometry {
                shape,
                folder: *folder,
                rotation: *rotation,
            })
            .collect();
        let mut shape = result.clone();
        transfer_meshes(&mut shape, &geometry, &dir)?;
        f(&shape, &dir)
    })();
    let _ = std::fs::remove_dir_all(&dir);
    made
}

/// The centre of a shape's bounds, the point assembly moves to the origin.
fn bounds_centre(shape: &Shape) -> [f64; 3] {
    let (lo, hi) = shape.bounds();
    let c = (lo + hi) * 0.5;
    [c.x, c.y, c.z]
}

/// The shape with its parts as boxes only: a composed shape's meshes are relative to several
/// sources' folders, so its pictures and downloads show boxes.
fn boxes_only(shape: &Shape) -> Shape {
    let mut s = shape.clone();
    for p in &mut s.parts {
        p.mesh = None;
    }
    s
}

/// The parsed, checked request with its two shapes (B renamed when it is A itself).
struct Parsed<'a> {
    req: ComposeRequest,
    a: &'a Shape,
    b: std::borrow::Cow<'a, Shape>,
    folder_a: Option<&'a std::path::Path>,
    folder_b: Option<&'a std::path::Path>,
}

impl Parsed<'_> {
    /// The two sources, B turned by `rotate_b` degrees about the up axis.
    fn sources(&self, rotate_b: f64) -> [Source<'_>; 2] {
        let turn = nalgebra::Rotation3::from_axis_angle(&Vec3::y_axis(), rotate_b.to_radians());
        [
            Source {
                parts: Some(self.req.a_parts.clone()),
                ..Source::whole(self.a)
            },
            Source {
                parts: Some(self.req.b_parts.clone()),
                offset: Vec3::new(self.req.offset_b[0], self.req.offset_b[1], self.req.offset_b[2]),
                rotation: *turn.matrix(),
                scale: self.req.scale_b,
                ..Source::whole(&self.b)
            },
        ]
    }
}

fn parse_request<'a>(state: &'a State, body: &[u8]) -> Result<Parsed<'a>> {
    let req: ComposeRequest =
        serde_path_to_error::deserialize(&mut serde_json::Deserializer::from_slice(body)).map_err(|e| {
            let field = e.path().to_string();
            let inner = e.into_inner().to_string();
            // serde's "at line 1 column 95" means nothing to the page's user.
            let inner = inner.split(" at line ").next().unwrap_or(&inner).to_string();
            let message = if field == "." || field == "?" {
                format!("not a valid request: {inner}")
            } else {
                format!("not a valid request: {field}: {inner}")
            };
            Error::invalid("compose request", message)
        })?;
    for (name, parts) in [("A", &req.a_parts), ("B", &req.b_parts)] {
        if parts.is_empty() {
            return Err(Error::invalid(
                "compose request",
                format!("pick at least one part of source {name}"),
            ));
        }
    }
    if !(req.eta.is_finite() && req.eta >= 0.0) {
        return Err(Error::invalid("compose request", "eta must be a number >= 0"));
    }
    if !(1..=100).contains(&req.iterations) {
        return Err(Error::invalid("compose request", "iterations must be 1 to 100"));
    }
    let limit = crate::geom::obb::MAX_COORDINATE;
    if req.offset_b.iter().any(|x| !(x.is_finite() && x.abs() <= limit)) {
        return Err(Error::invalid(
            "compose request",
            format!("offset_b must be finite numbers of at most {limit:e}"),
        ));
    }
    if !(req.rotate_b.is_finite() && req.rotate_b.abs() <= 3600.0) {
        return Err(Error::invalid(
            "compose request",
            "rotate_b must be degrees, -3600 to 3600",
        ));
    }
    if !(req.scale_b.is_finite() && (0.05..=20.0).contains(&req.scale_b)) {
        return Err(Error::invalid("compose request", "scale_b must be 0.05 to 20"));
    }
    let get = |id: &str| {
        state
            .by_id
            .get(id)
            .map(|&i| (&state.shapes[i], state.folders[i].as_deref()))
            .ok_or_else(|| Error::invalid("compose request", format!("no shape {id:?}")))
    };
    let ((a, folder_a), (b, folder_b)) = (get(&req.a)?, get(&req.b)?);
    // The same shape twice: give the second its own id so provenance stays apart.
    let b = if a.id == b.id {
        std::borrow::Cow::Owned(Shape {
            id: format!("{}#2", b.id),
            ..b.clone()
        })
    } else {
        std::borrow::Cow::Borrowed(b)
    };
    Ok(Parsed {
        req,
        a,
        b,
        folder_a,
        folder_b,
    })
}

/// The turn of B about the up axis (0, 90, 180 or 270 degrees) under which the model gives
/// the assembly, as composition starts it, the lowest energy: the page's auto-orient.
fn orient_request(state: &State, body: &[u8]) -> Result<serde_json::Value> {
    let parsed = parse_request(state, body)?;
    let weights = crate::compose::energy::EnergyWeights::default();
    let mut energies = Vec::new();
    for k in 0..4 {
        let degrees = parsed.req.rotate_b + 90.0 * k as f64;
        let assembly = crate::compose::assemble(&parsed.sources(degrees))?;
        energies.push((
            degrees.rem_euclid(360.0),
            crate::compose::optimize::total_energy(&state.model, &assembly.shape, &weights)?.1,
        ));
    }
    let best = energies
        .iter()
        .min_by(|x, y| x.1.total_cmp(&y.1))
        .map_or(0.0, |e| e.0);
    Ok(serde_json::json!({
        "rotate_b": best,
        "energies": energies.iter().map(|(d, e)| serde_json::json!({"rotate_b": d, "energy": e})).collect::<Vec<_>>(),
    }))
}

/// Parses and runs a composition request; `frame` gets each iteration's boxes as it ends (the
/// streamed route sends them on), the return value is the result the page shows.
fn compose_request(
    state: &State,
    body: &[u8],
    frame: &mut dyn FnMut(serde_json::Value),
) -> Result<serde_json::Value> {
    let parsed = parse_request(state, body)?;
    let (req, a, b, folder_a, folder_b) = (
        &parsed.req,
        parsed.a,
        &*parsed.b,
        parsed.folder_a,
        parsed.folder_b,
    );
    let sources = parsed.sources(req.rotate_b);
    let start = std::time::Instant::now();
    let options = ComposeOptions {
        eta_threshold: req.eta,
        iterations: req.iterations,
        keep_history: true,
        ..Default::default()
    };
    let by = ColorBy::Provenance {
        sources: vec![a.id.clone(), b.id.clone()],
    };
    let assembly = crate::compose::assemble(&sources)?;
    let mut failed = None;
    let c =
        crate::compose::compose_assembly_observed(&state.model, &assembly, &options, &mut |log, shape| {
            let boxes = boxes_only(shape);
            match mesh_json(&boxes, None, &part_colors(shape, &by)) {
                Ok(mesh) => frame(serde_json::json!({
                    "iteration": log.iteration,
                    "energy": log.energy,
                    "energy_after_hierarchy": log.energy_hierarchy,
                    "mesh": mesh,
                })),
                Err(e) => failed = Some(e),
            }
        })?;
    if let Some(e) = failed {
        return Err(e);
    }
    let input = assembly.shape;
    let seconds = start.elapsed().as_secs_f64();
    let moved = moved_parts(&input, &c.shape);
    let (input_boxes, result_boxes) = (boxes_only(&input), boxes_only(&c.shape));
    let mut before = RenderItem::new(&input_boxes, None);
    before.colors = Some(part_colors(&input, &by));
    before.caption = Some("input".into());
    let mut after = RenderItem::new(&result_boxes, None);
    after.colors = Some(part_colors(&c.shape, &by));
    after.caption = Some("composed".into());
    let png = picture(&[before, after], vec![View::ThreeQuarter, View::Front], 420, 340)?;
    // With the format header, so that `scores info` and `scores export` read the download.
    let shape_json = crate::io::json::shape_to_string(&result_boxes);
    let colors = part_colors(&c.shape, &by);
    let mut frames = vec![serde_json::json!({
        "iteration": null,
        "energy": c.initial_energy,
        "mesh": mesh_json(&input_boxes, None, &part_colors(&input, &by))?,
    })];
    for (log, shape) in c.log.iter().zip(&c.history) {
        let boxes = boxes_only(shape);
        frames.push(serde_json::json!({
            "iteration": log.iteration,
            "energy": log.energy,
            "energy_after_hierarchy": log.energy_hierarchy,
            "mesh": mesh_json(&boxes, None, &part_colors(shape, &by))?,
        }));
    }
    // Parts composition removed stay in the last frame as ghosts (where they were in the input).
    if !c.removed.is_empty() {
        let removed = Shape::new(
            "removed",
            c.removed
                .iter()
                .map(|p| Part {
                    mesh: None,
                    ..p.clone()
                })
                .collect(),
            None,
        );
        let ghosts = mesh_json(&removed, None, &vec![[150, 150, 150]; removed.parts.len()])?;
        if let Some(last) = frames.last_mut() {
            last["ghosts"] = ghosts["parts"].clone();
        }
    }
    let history = serde_json::Value::Array(frames).to_string();
    let mut results = state.results.lock().expect("results lock");
    results.last += 1;
    let n = results.last;
    results.kept.push_back(Kept {
        n,
        png,
        json: shape_json,
        history,
        composed: c.shape.clone(),
        sources: vec![
            (
                a.clone(),
                folder_a.map(std::path::Path::to_path_buf),
                sources[0].rotation,
            ),
            (
                b.clone(),
                folder_b.map(std::path::Path::to_path_buf),
                sources[1].rotation,
            ),
        ],
        colors,
    });
    while results.kept.len() > KEPT_RESULTS {
        results.kept.pop_front();
    }
    Ok(serde_json::json!({
        "picture": format!("/api/result/{n}.png"),
        "mesh": format!("/api/result/{n}.mesh.json"),
        "history": format!("/api/result/{n}.history.json"),
        "glb": format!("/api/result/{n}.glb"),
        "shape": format!("/api/result/{n}.json"),
        "input_parts": input.parts.len(),
        "output_parts": c.shape.parts.len(),
        "added": c.added,
        "removed": c.removed.len(),
        // Removed parts by the source and part index the user picked them as.
        "removed_parts": c.removed.iter().map(|p| match &p.provenance {
            Some(q) => serde_json::json!({"source": q.shape, "part": q.part}),
            None => serde_json::json!({"source": null, "part": null}),
        }).collect::<Vec<_>>(),
        "changes": c.changes.iter().map(ToString::to_string).collect::<Vec<_>>(),
        "moved": moved,
        "initial_energy": c.initial_energy,
        "final_energy": c.log.last().map(|l| l.energy).unwrap_or(c.initial_energy),
        "iterations": c.log.len(),
        "seconds": seconds,
    }))
}

/// Output parts composition moved or resized by more than [`MOVED_SHARE`] of the diagonal
/// (the largest corner distance to the input part of the same provenance): the page marks
/// them.
fn moved_parts(input: &Shape, output: &Shape) -> Vec<usize> {
    let diag = crate::geom::contact::shape_diagonal(&input.boxes()).max(1e-12);
    output
        .parts
        .iter()
        .enumerate()
        .filter(|(_, p)| {
            let Some(q) = &p.provenance else { return false };
            input
                .parts
                .iter()
                .find(|i| i.provenance.as_ref() == Some(q))
                .is_some_and(|i| p.obb.corner_distance(&i.obb) > MOVED_SHARE * diag)
        })
        .map(|(i, _)| i)
        .collect()
}

/// How far (share of the diagonal) a part must move to be marked as moved.
pub const MOVED_SHARE: f64 = 0.02;

/// Largest request body accepted (a composition request is a few hundred bytes).
pub const MAX_BODY: usize = 64 * 1024;
/// Time a client has to send its whole request body.
pub const BODY_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(10);

/// Serves [`respond`] on `addr` (e.g. "127.0.0.1:8080") until the process ends.
pub fn serve(state: State, addr: &str) -> Result<()> {
    let listener = std::net::TcpListener::bind(addr)
        .map_err(|e| Error::invalid(format!("address {addr}"), format!("cannot listen: {e}")))?;
    serve_listener(state, listener)
}

/// Serves [`respond`] on a bound listener. Each request is answered on its own task, its
/// body read within [`BODY_TIMEOUT`] and at most [`MAX_BODY`] bytes, and the work done on a
/// blocking thread whose panic becomes a 500: one slow, huge or failing request cannot stall
/// the others. Requests whose Host (or Origin) is not this server are refused (DNS rebinding,
/// cross-site posts).
pub fn serve_listener(state: State, listener: std::net::TcpListener) -> Result<()> {
    let local = listener
        .local_addr()
        .map_err(|e| Error::invalid("server", format!("listener has no address: {e}")))?;
    listener
        .set_nonblocking(true)
        .map_err(|e| Error::invalid("server", format!("cannot configure the listener: {e}")))?;
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .map_err(|e| Error::invalid("server", format!("cannot start the runtime: {e}")))?;
    let shared = std::sync::Arc::new(Served {
        state,
        hosts: allowed_hosts(&local),
    });
    runtime.block_on(async move {
        let listener = tokio::net::TcpListener::from_std(listener)
            .map_err(|e| Error::invalid("server", format!("cannot use the listener: {e}")))?;
        let app = axum::Router::new().fallback(handle).with_state(shared);
        axum::serve(listener, app)
            .await
            .map_err(|e| Error::invalid("server", format!("serving failed: {e}")))
    })
}

struct Served {
    state: State,
    /// Host header values this server answers to; `None`: any (bound to every interface).
    hosts: Option<Vec<String>>,
}

fn allowed_hosts(local: &std::net::SocketAddr) -> Option<Vec<String>> {
    if local.ip().is_unspecified() {
        return None;
    }
    let port = local.port();
    let mut hosts = vec![local.to_string(), format!("localhost:{port}")];
    if local.ip().is_loopback() {
        hosts.extend([format!("127.0.0.1:{port}"), format!("[::1]:{port}")]);
    }
    Some(hosts)
}

fn plain(status: u16, message: &str) -> axum::response::Response {
    to_response(Reply::error(status, message))
}

fn to_response(reply: Reply) -> axum::response::Response {
    let status = axum::http::StatusCode::from_u16(reply.status)
        .unwrap_or(axum::http::StatusCode::INTERNAL_SERVER_ERROR);
    (
        status,
        [(axum::http::header::CONTENT_TYPE, reply.content_type)],
        reply.body,
    )
        .into_response()
}

async fn handle(
    axum::extract::State(served): axum::extract::State<std::sync::Arc<Served>>,
    request: axum::extract::Request,
) -> axum::response::Response {
    let (parts, body) = request.into_parts();
    if let Some(hosts) = &served.hosts {
        let header = |name| {
            parts
                .headers
                .get(name)
                .and_then(|v: &axum::http::HeaderValue| v.to_str().ok())
        };
        let host_ok = header(axum::http::header::HOST).is_some_and(|h| hosts.iter().any(|a| a == h));
        let origin_ok = header(axum::http::header::ORIGIN)
            .is_none_or(|o| hosts.iter().any(|a| o == format!("http://{a}")));
        if !host_ok || !origin_ok {
            return plain(
                403,
                "this server answers only to its own address (Host or Origin differs)",
            );
        }
    }
    let declared = parts
        .headers
        .get(axum::http::header::CONTENT_LENGTH)
        .and_then(|v| v.to_str().ok()?.parse::<u64>().ok());
    if declared.is_some_and(|n| n > MAX_BODY as u64) {
        return plain(413, &format!("the request body is larger than {MAX_BODY} bytes"));
    }
    let body = match tokio::time::timeout(BODY_TIMEOUT, axum::body::to_bytes(body, MAX_BODY)).await {
        Err(_) => return plain(408, "the request body did not arrive in time"),
        Ok(Err(_)) => {
            return plain(
                413,
                &format!("the request body is larger than {MAX_BODY} bytes or broken off"),
            )
        }
        Ok(Ok(b)) => b,
    };
    let method = parts.method.as_str().to_string();
    let url = parts
        .uri
        .path_and_query()
        .map(|p| p.as_str().to_string())
        .unwrap_or_else(|| "/".into());
    let worker = served.clone();
    if method == "POST" && url == STREAM_ROUTE {
        return compose_stream(worker, body);
    }
    match tokio::task::spawn_blocking(move || respond(&worker.state, &method, &url, &body)).await {
        Ok(reply) => to_response(reply),
        Err(e) => {
            tracing::error!("a request handler failed: {e}");
            plain(500, "internal error while answering this request")
        }
    }
}

/// The composition route that streams each iteration as it ends (server-sent events).
pub const STREAM_ROUTE: &str = "/api/compose/stream";

/// One server-sent event.
fn sse(event: &str, data: &serde_json::Value) -> axum::body::Bytes {
    format!("event: {event}\ndata: {data}\n\n").into()
}

/// Runs a composition on a blocking thread and streams it as server-sent events: `frame`
/// (the boxes after an iteration), then `result` (what `/api/compose` answers) or `error`.
fn compose_stream(served: std::sync::Arc<Served>, body: axum::body::Bytes) -> axum::response::Response {
    let (tx, rx) = tokio::sync::mpsc::channel::<std::result::Result<axum::body::Bytes, std::io::Error>>(256);
    tokio::task::spawn_blocking(move || {
        // A client that went away only stops the sending, not the composition.
        let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            compose_request(&served.state, &body, &mut |frame| {
                let _ = tx.blocking_send(Ok(sse("frame", &frame)));
            })
        }));
        let last = match outcome {
            Ok(Ok(result)) => sse("result", &result),
            Ok(Err(e)) => sse("error", &serde_json::json!({ "error": e.to_string() })),
            Err(_) => {
                tracing::error!("a streamed composition panicked");
                sse(
                    "error",
                    &serde_json::json!({ "error": "internal error while composing" }),
                )
            }
        };
        let _ = tx.blocking_send(Ok(last));
    });
    (
        [
            (axum::http::header::CONTENT_TYPE, "text/event-stream"),
            (axum::http::header::CACHE_CONTROL, "no-cache"),
        ],
        axum::body::Body::from_stream(tokio_stream::wrappers::ReceiverStream::new(rx)),
    )
        .into_response()
}

const PAGE: &str = r##"<!doctype html>
<html><head><meta charset="utf-8"><title>scores: compose parts of two shapes</title>
<style>
body { font-family: sans-serif; margin: 1em 2em; color: #222; }
.row { display: flex; gap: 1.5em; flex-wrap: wrap; align-items: flex-start; }
.src { border: 1px solid #ccc; padding: 0.8em; border-radius: 6px; width: 360px; }
.src h2 { margin: 0 0 0.4em 0; font-size: 1.1em; }
.view { width: 360px; height: 320px; display: block; margin: 0.4em 0; border: 1px solid #eee; cursor: pointer; }
.parts label { display: inline-block; margin: 2px 6px 2px 0; }
.sw { display: inline-block; width: 0.9em; height: 0.9em; vertical-align: middle; border: 1px solid #555; }
.filter { width: 8em; }
.gallery { display: flex; gap: 4px; overflow-x: auto; height: 80px; margin-top: 0.4em; }
.gallery img { width: 80px; height: 70px; flex: none; border: 2px solid transparent; border-radius: 4px; cursor: pointer; background: #fafafa; object-fit: contain; }
.gallery img.on { border-color: #0072b2; }
#result img { max-width: 100%; }
button.mode { margin-right: 2px; }
button.mode.on { background: #0072b2; color: white; border: 1px solid #005080; }
pre { background: #f5f5f5; padding: 0.6em; white-space: pre-wrap; }
</style>
<script>
// Started before three.js loads and the 3D views start: the shape list and the two shapes
// first shown (the URL's, or the first two), so the page is ready sooner. The module takes
// each answer once (`takePrefetched`); later requests go to the server.
window.scoresPrefetched = new Map();
(() => {
  const get = url => { const p = fetch(url); window.scoresPrefetched.set(url, p); return p; };
  get('/api/settings');
  get('/api/shapes').then(r => r.ok ? r.clone().json() : null).then(shapes => {
    if (!shapes || shapes.length === 0) return;
    let ids = [shapes[0].id, shapes[Math.min(1, shapes.length - 1)].id];
    try { if (location.hash.length > 1) { const s = JSON.parse(decodeURIComponent(location.hash.slice(1))); ids = [s.a, s.b]; } } catch (e) { /* the module reports it */ }
    for (const id of new Set(ids)) for (const kind of ['shape', 'mesh']) get('/api/' + kind + '/' + encodeURIComponent(id) + '.json');
  }).catch(() => { /* the module asks again and reports it */ });
})();
</script>
<script type="importmap">{"imports": {"three": "/assets/three.module.min.js", "three/addons/": "/assets/jsm/"}}</script>
</head>
<body>
<h1>Compose parts of two shapes</h1>
<p>Pick a shape for each source, click parts in the 3D views to take or leave them (or tick them
below), and compose. Drag to orbit, wheel to zoom, right-drag to pan. Taken parts keep their
colour, the rest turn grey. Until you compose, the result view shows the assembly (the taken
parts placed as composition starts them); drag source B's parts there to place B roughly, or
use the gizmo on B (move, turn about the up axis, scale). Linked views turn together. In the
result source A is red, B green, added parts blue.</p>
<div class="row">
  <div class="src" id="srcA"><h2>Source A</h2><input class="filter" placeholder="search"> <select></select><div class="gallery"></div>
    <canvas class="view"></canvas><div class="parts"></div></div>
  <div class="src" id="srcB"><h2>Source B</h2><input class="filter" placeholder="search"> <select></select><div class="gallery"></div>
    <canvas class="view"></canvas><div class="parts"></div></div>
  <div class="src" id="res"><h2>Result</h2><canvas class="view"></canvas>
    <div>place B: <button id="gMove" class="mode">move</button><button id="gTurn" class="mode">turn</button><button id="gScale" class="mode">scale</button>
     &nbsp; <label title="orbiting one view turns the others the same way"><input type="checkbox" id="link" checked> link views</label></div>
    <div>iteration <input id="frame" type="range" min="0" max="0" value="0" style="width: 14em"> <span id="frameLabel"></span></div>
    <canvas id="energy" width="360" height="120"></canvas>
    <div id="summary">Compose to see the result here, replayed iteration by iteration.</div></div>
</div>
<p>eta_T <input id="eta" type="number" value="0.7" min="0" max="1" step="0.05">
 (1 = exact composition) &nbsp; iterations <input id="iters" type="number" value="20" min="1" max="100" size="4">
 &nbsp; offset of B: <input id="off" value="0,0,0" size="10">
 turn B <input id="rot" type="number" value="0" step="15" size="4" style="width: 4em">&deg;
 scale B <input id="scl" type="number" value="1" min="0.05" max="20" step="0.05" style="width: 4em">
 <button id="orient" title="turn B about the up axis to where the model finds the assembly most plausible">auto-orient B</button>
 <button id="go">Compose</button> <button id="undo" disabled>Undo</button> <span id="status"></span></p>
<div id="result"></div>
<script type="module">
import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';
// Steps to the ready flag, as marks the e2e test reports.
performance.mark('module');

// A prefetched answer to a GET of `url`, taken once (null when there is none).
function takePrefetched(url) {
  const p = window.scoresPrefetched.get(url);
  window.scoresPrefetched.delete(url);
  return p ?? null;
}

async function getJson(url, opts) {
  const r = await ((!opts && takePrefetched(url)) || fetch(url, opts));
  const j = await r.json();
  if (!r.ok) throw new Error(j.error || r.status);
  return j;
}

// Scenes above this many triangles draw a simplified copy while the camera moves.
const LOD_TRIANGLES = 60000;
// Linked views following an orbited one draw coarse copies too, above this many triangles
// (built the first time they follow).
const LOD_FOLLOWER_TRIANGLES = 10000;
// Grid of the simplified copy: cells per scene diagonal.
const LOD_CELLS = 90;

// One WebGL context draws every view, into an offscreen canvas whose frame each view's canvas
// then shows (an ImageBitmap handed over, not copied through 2D). Software GL pays its first
// draw per context (~0.1 s of pipeline building), so three contexts paid it three times.
let sharedRenderer = null;
function viewRenderer() {
  if (!sharedRenderer) {
    sharedRenderer = new THREE.WebGLRenderer({ canvas: new OffscreenCanvas(1, 1), antialias: false });
    sharedRenderer.setPixelRatio(window.devicePixelRatio || 1);
    warmUp(sharedRenderer);
  }
  return sharedRenderer;
}
// Software GL builds a pipeline the first time a program draws (~0.1 s). Drawn once here,
// before the shapes are parsed and their meshes built, a scene like a view's (the same lights,
// an opaque and a see-through part) has those built in the GPU process while this thread goes
// on; nothing waits for it.
function warmUp(renderer) {
  const scene = new THREE.Scene();
  scene.background = new THREE.Color(0xffffff);
  scene.add(new THREE.HemisphereLight(0xffffff, 0x777777, 2.2));
  scene.add(new THREE.DirectionalLight(0xffffff, 1.6));
  const g = new THREE.BufferGeometry();
  g.setAttribute('position', new THREE.BufferAttribute(new Float32Array([0, 0, 0, 1, 0, 0, 0, 1, 0]), 3));
  g.setIndex([0, 1, 2]);
  g.computeVertexNormals();
  for (const opacity of [1, 0.3]) {
    const m = new THREE.MeshLambertMaterial({ color: 0x888888, side: THREE.FrontSide, opacity, transparent: opacity < 1, depthWrite: opacity >= 1 });
    scene.add(new THREE.Mesh(g, m));
  }
  const camera = new THREE.PerspectiveCamera(35, 1, 0.01, 100);
  camera.position.set(0.3, 0.3, 3);
  renderer.setSize(360, 320, false);
  renderer.render(scene, camera);
}
// One 3D view: the shape's part meshes (or boxes), orbit controls, hover and click picking.
class Viewer {
  constructor(canvas) {
    this.canvas = canvas;
    const ratio = window.devicePixelRatio || 1;
    try {
      this.renderer = viewRenderer();
      canvas.width = Math.round(canvas.clientWidth * ratio);
      canvas.height = Math.round(canvas.clientHeight * ratio);
      this.frame = canvas.getContext('bitmaprenderer');
    } catch (e) {
      // No WebGL in an OffscreenCanvas (older browsers): the view gets its own context.
      this.renderer = new THREE.WebGLRenderer({ canvas, antialias: false, preserveDrawingBuffer: true });
      this.renderer.setPixelRatio(ratio);
      this.frame = null;
    }
    this.scene = new THREE.Scene();
    this.scene.background = new THREE.Color(0xffffff);
    this.camera = new THREE.PerspectiveCamera(35, canvas.clientWidth / canvas.clientHeight, 0.01, 100);
    this.scene.add(new THREE.HemisphereLight(0xffffff, 0x777777, 2.2));
    const sun = new THREE.DirectionalLight(0xffffff, 1.6);
    sun.position.set(2, 3, 2.5);
    this.scene.add(sun);
    this.controls = new OrbitControls(this.camera, canvas);
    // Linked views follow this one's camera (see `linkViews`).
    this.onCameraChange = null;
    this.following = false;
    this.controls.addEventListener('change', () => { if (this.following) return; this.draw(); this.onCameraChange?.(this); });
    // While the camera moves, big scenes draw a coarser copy of their meshes (see `buildLod`).
    this.controls.addEventListener('start', () => { this.useLod(true); this.onMove?.(this, true); });
    this.controls.addEventListener('end', () => { this.useLod(false); this.onMove?.(this, false); });
    this.onMove = null;
    this.group = new THREE.Group();
    this.scene.add(this.group);
    this.meshes = [];
    this.hover = null;
    this.onPick = null;
    this.styleOf = null;
    let down = null;
    // A drag that starts on a draggable part moves the object `draggable(part)` gives in the
    // view plane. A gizmo (TransformControls) set in `gizmo` takes the pointer first.
    this.draggable = null;
    this.gizmo = null;
    this.onDragEnd = null;
    let drag = null;
    canvas.addEventListener('pointerdown', e => {
      if (this.gizmo && this.gizmo.object && this.gizmo.axis !== null) { down = null; return; }
      down = [e.clientX, e.clientY];
      const hit = this.hitAt(e);
      const object = hit && this.draggable ? this.draggable(hit.object.userData.part) : null;
      if (object) {
        const normal = this.camera.getWorldDirection(new THREE.Vector3());
        drag = { object, start: object.position.clone(), plane: new THREE.Plane().setFromNormalAndCoplanarPoint(normal, hit.point), from: hit.point.clone(), by: new THREE.Vector3() };
        this.controls.enabled = false;
      }
    });
    canvas.addEventListener('pointerup', e => {
      if (drag) {
        this.controls.enabled = true;
        const by = drag.by;
        drag = null;
        if (by.length() > 0 && this.onDragEnd) { this.onDragEnd(by); return; }
      }
      if (!down || Math.hypot(e.clientX - down[0], e.clientY - down[1]) > 4) return;
      const p = this.partAt(e);
      if (p !== null && this.onPick) this.onPick(p);
    });
    canvas.addEventListener('pointermove', e => {
      if (drag) {
        const at = new THREE.Vector3();
        if (this.rayAt(e).ray.intersectPlane(drag.plane, at)) {
          drag.by.copy(at).sub(drag.from);
          drag.object.position.copy(drag.start).add(drag.by);
          this.draw();
        }
        return;
      }
      const p = this.partAt(e);
      if (p !== this.hover) { this.hover = p; this.restyle(); }
    });
  }
  rayAt(e) {
    const r = this.canvas.getBoundingClientRect();
    const v = new THREE.Vector2(((e.clientX - r.left) / r.width) * 2 - 1, -((e.clientY - r.top) / r.height) * 2 + 1);
    const ray = new THREE.Raycaster();
    ray.setFromCamera(v, this.camera);
    return ray;
  }
  hitAt(e) { return this.rayAt(e).intersectObjects(this.meshes, false)[0] ?? null; }
  partAt(e) {
    const hit = this.hitAt(e);
    return hit ? hit.object.userData.part : null;
  }
  show(data, fit = true) {
    // The gizmo's object goes with the old meshes (the assembly attaches it again).
    if (this.gizmo) { this.gizmo.detach(); this.pivot = null; }
    for (const m of this.meshes) { m.userData.full?.dispose(); m.userData.lod?.dispose(); }
    for (const m of [...this.meshes, ...(this.outlines ?? [])]) { m.geometry.dispose(); m.material.dispose(); }
    this.group.clear();
    this.meshes = [];
    this.outlines = [];
    for (const p of data.parts) {
      const g = new THREE.BufferGeometry();
      g.setAttribute('position', new THREE.BufferAttribute(new Float32Array(p.positions), 3));
      g.setIndex(p.triangles);
      g.computeVertexNormals();
      const material = new THREE.MeshLambertMaterial({ color: p.color, side: THREE.FrontSide });
      const mesh = new THREE.Mesh(g, material);
      mesh.userData = { part: p.part, color: p.color, ghost: !!p.ghost, moved: !!p.moved };
      this.group.add(mesh);
      this.meshes.push(mesh);
      if (p.moved) {
        // Parts composition moved: outlined and tinted orange.
        const edges = new THREE.LineSegments(new THREE.EdgesGeometry(g, 30), new THREE.LineBasicMaterial({ color: 0xff8800 }));
        edges.userData = { outline: true };
        this.group.add(edges);
        this.outlines.push(edges);
      }
    }
    this.buildLod();
    if (fit) this.fit();
    this.restyle();
    this.draw();
  }
  // Level of detail: above LOD_TRIANGLES, each mesh gets a copy simplified by vertex
  // clustering (vertices snapped to a grid of 1/LOD_CELLS of the scene's size and merged,
  // collapsed triangles dropped), drawn while the camera moves; still views draw full detail.
  // (`min`: scenes with at most this many triangles get none; called on full detail.)
  buildLod(min = LOD_TRIANGLES) {
    for (const m of this.meshes) { m.userData.full = m.geometry; m.userData.lod = null; }
    const triangles = this.meshes.reduce((n, m) => n + m.geometry.index.count / 3, 0);
    this.triangles = triangles;
    this.lodMin = min;
    if (triangles <= min) return;
    const box = new THREE.Box3().setFromObject(this.group);
    const step = box.getSize(new THREE.Vector3()).length() / LOD_CELLS;
    for (const m of this.meshes) {
      const pos = m.geometry.attributes.position.array, idx = m.geometry.index.array;
      const cell = new Map(), sums = [], remap = new Uint32Array(pos.length / 3);
      for (let v = 0; v < pos.length / 3; v++) {
        const key = Math.floor((pos[3 * v] - box.min.x) / step) + ',' + Math.floor((pos[3 * v + 1] - box.min.y) / step) + ',' + Math.floor((pos[3 * v + 2] - box.min.z) / step);
        let c = cell.get(key);
        if (c === undefined) { c = sums.length / 4; cell.set(key, c); sums.push(0, 0, 0, 0); }
        sums[4 * c] += pos[3 * v]; sums[4 * c + 1] += pos[3 * v + 1]; sums[4 * c + 2] += pos[3 * v + 2]; sums[4 * c + 3]++;
        remap[v] = c;
      }
      const positions = new Float32Array((sums.length / 4) * 3);
      for (let c = 0; c < sums.length / 4; c++) for (let k = 0; k < 3; k++) positions[3 * c + k] = sums[4 * c + k] / sums[4 * c + 3];
      const kept = [];
      for (let t = 0; t < idx.length; t += 3) {
        const [a, b, c] = [remap[idx[t]], remap[idx[t + 1]], remap[idx[t + 2]]];
        if (a !== b && b !== c && a !== c) kept.push(a, b, c);
      }
      if (kept.length === 0) continue;
      const g = new THREE.BufferGeometry();
      g.setAttribute('position', new THREE.BufferAttribute(positions, 3));
      g.setIndex(kept);
      g.computeVertexNormals();
      m.userData.lod = g;
    }
  }
  // Coarse copies on or off: for the view's own orbit above LOD_TRIANGLES, as a `follower`
  // of a linked view above LOD_FOLLOWER_TRIANGLES.
  useLod(on, follower = false) {
    if (on && follower && this.triangles <= this.lodMin && this.lodMin > LOD_FOLLOWER_TRIANGLES) {
      // None built yet (the scene was under the view's own threshold).
      for (const m of this.meshes) m.geometry = m.userData.full;
      this.buildLod(LOD_FOLLOWER_TRIANGLES);
    }
    const coarse = on && (follower || this.triangles > LOD_TRIANGLES);
    let changed = false;
    for (const m of this.meshes) {
      const g = coarse && m.userData.lod ? m.userData.lod : m.userData.full;
      if (g && m.geometry !== g) { m.geometry = g; changed = true; }
    }
    if (changed) this.draw();
  }
  fit() {
    const box = new THREE.Box3().setFromObject(this.group);
    if (box.isEmpty()) return;
    const c = box.getCenter(new THREE.Vector3());
    const size = box.getSize(new THREE.Vector3()).length();
    this.controls.target.copy(c);
    this.camera.position.copy(c).add(new THREE.Vector3(1.0, 0.7, 1.4).normalize().multiplyScalar(size * 1.5));
    this.camera.near = size / 100;
    this.camera.far = size * 20;
    this.camera.updateProjectionMatrix();
    this.controls.update();
    this.draw();
  }
  restyle() {
    // Drawn again only if a part's look changed (a draw waits for software GL).
    let changed = false;
    for (const m of this.meshes) {
      const s = m.userData.ghost ? { color: m.userData.color, opacity: 0.25 }
        : this.styleOf ? this.styleOf(m.userData.part, m.userData.color) : { color: m.userData.color };
      const before = [m.material.color.getHex(), m.material.opacity, m.material.emissive.getHex()];
      m.material.color.set(s.color);
      const opacity = s.opacity ?? 1;
      m.material.opacity = opacity;
      m.material.transparent = opacity < 1;
      m.material.depthWrite = opacity >= 1;
      // Hovered parts light up; moved ones glow orange (with their outline).
      m.material.emissive.set(m.userData.part === this.hover ? 0x404040 : m.userData.moved ? 0x663300 : 0x000000);
      const after = [m.material.color.getHex(), m.material.opacity, m.material.emissive.getHex()];
      changed ||= before.some((v, k) => v !== after[k]);
    }
    if (changed || !this.drawnOnce) this.draw();
  }
  // Drawn once in the next animation frame however often asked: the first frame after the
  // page loads costs software GL a tenth of a second, redrawing a view four times over in it
  // cost more. `drawNow` draws at once (the ready flag, tests reading pixels).
  draw() {
    if (this.drawQueued) return;
    this.drawQueued = true;
    requestAnimationFrame(() => { if (this.drawQueued) this.drawNow(); });
  }
  drawNow() {
    this.drawQueued = false;
    const [w, h] = [this.canvas.clientWidth, this.canvas.clientHeight];
    if (w === 0 || h === 0) return; // hidden: nothing to show
    this.drawnOnce = true;
    const size = this.renderer.getSize(new THREE.Vector2());
    if (size.x !== w || size.y !== h) this.renderer.setSize(w, h, false);
    this.renderer.render(this.scene, this.camera);
    // The handover waits for software GL to finish the frame.
    this.frame?.transferFromImageBitmap(this.renderer.domElement.transferToImageBitmap());
  }
}

const sources = {};
for (const [name, half] of [['srcA', 'upper'], ['srcB', 'lower']]) {
  const box = document.getElementById(name);
  sources[name] = { box, half, picked: new Set(), viewer: new Viewer(box.querySelector('canvas')) };
}
const result = new Viewer(document.querySelector('#res canvas'));
// For scripts and tests driving the page.
window.scoresViewers = { A: sources.srcA.viewer, B: sources.srcB.viewer, result };
const views = [sources.srcA.viewer, sources.srcB.viewer, result];

// While the page loads, the assembly is built once both sources are there and B is turned.
let loading = true;
function syncTicks(src) {
  for (const c of src.box.querySelectorAll('.parts input')) c.checked = src.picked.has(+c.value);
  src.viewer.restyle();
  if (!loading) showAssembly(!previewing);
}

// Upper parts of A and lower parts of B by default: split at the median part-centre height.
function defaultPicks(info, half) {
  const ys = info.parts.map(p => p.center[1]).sort((x, y) => x - y);
  const cut = ys[Math.floor(ys.length / 2)];
  return info.parts.filter(p => half === 'upper' ? p.center[1] >= cut : p.center[1] < cut).map(p => p.index);
}

// Shows shape `id` in a source's view with `picks` taken (the default split without);
// `info`: the shape's description when already fetched.
async function fill(src, id, picks, info) {
  const [s, mesh] = await Promise.all([
    info ?? getJson('/api/shape/' + encodeURIComponent(id) + '.json'),
    getJson('/api/mesh/' + encodeURIComponent(id) + '.json'),
  ]);
  src.picked = new Set(picks ?? defaultPicks(s, src.half));
  const parts = src.box.querySelector('.parts');
  parts.innerHTML = '';
  for (const p of s.parts) {
    const l = document.createElement('label');
    const c = document.createElement('input');
    c.type = 'checkbox'; c.value = p.index;
    c.onchange = () => { if (c.checked) src.picked.add(p.index); else src.picked.delete(p.index); syncTicks(src); };
    const sw = document.createElement('span'); sw.className = 'sw'; sw.style.background = p.color;
    l.append(c, sw, ' ' + p.index + (p.label ? ' ' + p.label : ''));
    parts.append(l);
  }
  src.viewer.styleOf = (part, color) => src.picked.has(part) ? { color } : { color: '#cccccc', opacity: 0.3 };
  src.viewer.onPick = part => { if (src.picked.has(part)) src.picked.delete(part); else src.picked.add(part); syncTicks(src); };
  src.viewer.show(mesh);
  src.mesh = mesh;
  for (const img of src.box.querySelectorAll('.gallery img')) img.classList.toggle('on', img.dataset.id === id);
  src.info = s;
  syncTicks(src);
}

// Gallery pictures load once the page is ready (they would compete with the views' data).
let galleryOn = false;
function showGallery() {
  galleryOn = true;
  for (const img of document.querySelectorAll('.gallery img')) if (!img.src) img.src = img.dataset.src;
}

// The assembly as composition starts it: each source's taken parts with the centre of its
// bounds at the origin, B moved by the offset. Parts of B are numbered from 10000 here.
const B_PARTS = 10000;
let previewing = true;
function offsetB() {
  const v = document.getElementById('off').value.split(',').map(Number);
  return v.length === 3 && v.every(Number.isFinite) ? v : [0, 0, 0];
}
function turnB() { const v = +document.getElementById('rot').value; return Number.isFinite(v) ? v : 0; }
function scaleB() { const v = +document.getElementById('scl').value; return Number.isFinite(v) && v > 0 ? v : 1; }
function showAssembly(fit) {
  if (!sources.srcA.mesh || !sources.srcB.mesh) return;
  if (!previewing) {
    // Back from a shown result to a new assembly: the old result's curve, slider, summary and
    // downloads go (Undo brings them back).
    drawEnergy([], 0);
    const slider = document.getElementById('frame');
    slider.oninput = null; slider.max = 0; slider.value = 0;
    document.getElementById('summary').textContent = 'Compose to see the result here, replayed iteration by iteration.';
    document.getElementById('result').innerHTML = '';
  }
  previewing = true;
  const parts = [];
  for (const [src, base, color] of [[sources.srcA, 0, '#d63a3a'], [sources.srcB, B_PARTS, '#4ca64c']]) {
    // About each source's centre; B's turn, scale and offset are its pivot's transform below.
    const c = src.info.centre;
    for (const p of src.mesh.parts) {
      if (!src.picked.has(p.part)) continue;
      const positions = new Float32Array(p.positions.length);
      for (let i = 0; i < p.positions.length; i++) positions[i] = p.positions[i] - c[i % 3];
      parts.push({ part: base + p.part, color, positions, triangles: p.triangles });
    }
  }
  result.show({ parts }, false);
  // As the server assembles: scale and turn about the up axis around B's centre, then offset.
  const pivot = new THREE.Group();
  pivot.position.fromArray(offsetB());
  pivot.rotation.y = turnB() * Math.PI / 180;
  pivot.scale.setScalar(scaleB());
  result.group.add(pivot);
  for (const m of result.meshes) if (m.userData.part >= B_PARTS) pivot.add(m);
  result.pivot = pivot;
  gizmo?.attach(pivot);
  if (fit) result.fit(); else result.draw();
  document.getElementById('frameLabel').textContent = 'assembly (drag B, or use the gizmo, to place it)';
}
// Dragging one of B's parts moves B's pivot in the view plane.
result.draggable = part => previewing && part >= B_PARTS ? result.pivot : null;
result.onDragEnd = () => placeFromPivot();

// The gizmo on B in the assembly: move, turn (about the up axis only, as composition takes it)
// or scale (uniformly). Its result goes to the offset, turn and scale fields when a drag ends.
// Built once the page is ready (`makeGizmo`): its handles' geometry and shaders cost the first
// view about 0.1 s in software GL, and the page works without it.
let gizmo = null;
let gizmoMode = 'translate';
// The mode buttons and the TransformControls mode each sets.
const GIZMO_MODES = [['gMove', 'translate'], ['gTurn', 'rotate'], ['gScale', 'scale']];
async function makeGizmo() {
  const { TransformControls } = await import('three/addons/controls/TransformControls.js');
  gizmo = new TransformControls(result.camera, result.canvas);
  gizmo.size = 1.5;
  result.scene.add(gizmo.getHelper());
  result.gizmo = gizmo;
  gizmo.addEventListener('change', () => result.draw());
  gizmo.addEventListener('dragging-changed', e => { result.controls.enabled = !e.value; });
  let scaleAtStart = 1;
  gizmo.addEventListener('mouseDown', () => { scaleAtStart = gizmo.object.scale.x; });
  gizmo.addEventListener('objectChange', () => {
    const o = gizmo.object;
    if (gizmo.mode === 'scale') {
      // The handle moved furthest gives the uniform scale.
      const k = [o.scale.x, o.scale.y, o.scale.z].reduce((a, b) => Math.abs(b - scaleAtStart) > Math.abs(a - scaleAtStart) ? b : a);
      o.scale.setScalar(Math.min(20, Math.max(0.05, k)));
    }
  });
  gizmo.addEventListener('mouseUp', () => placeFromPivot());
  setGizmoMode(gizmoMode);
  if (previewing && result.pivot) gizmo.attach(result.pivot);
  result.draw();
}
function setGizmoMode(mode) {
  gizmoMode = mode;
  for (const [id, m] of GIZMO_MODES) document.getElementById(id).classList.toggle('on', m === mode);
  if (!gizmo) return;
  gizmo.mode = mode;
  // Turns are about the up axis only.
  gizmo.showX = gizmo.showZ = mode !== 'rotate';
  // Drawn at once: the handles a pointer can take are the ones last drawn.
  result.drawNow();
}
for (const [id, m] of GIZMO_MODES) document.getElementById(id).onclick = () => setGizmoMode(m);
setGizmoMode('translate');
// Which gizmo handle is under a point of the page (null: none), for scripts and tests.
window.scoresGizmoAxisAt = (x, y) => {
  if (!gizmo) return null;
  const r = result.canvas.getBoundingClientRect();
  gizmo.pointerHover({ x: ((x - r.left) / r.width) * 2 - 1, y: -((y - r.top) / r.height) * 2 + 1, button: 0 });
  return gizmo.axis;
};
// B's pivot as it stands -> the offset, turn and scale fields (the request reads those).
function placeFromPivot() {
  const p = result.pivot;
  if (!p) return;
  document.getElementById('off').value = [p.position.x, p.position.y, p.position.z].map(v => +v.toFixed(3)).join(',');
  const deg = ((p.rotation.y * 180 / Math.PI) % 360 + 360) % 360;
  document.getElementById('rot').value = +deg.toFixed(1);
  document.getElementById('scl').value = +p.scale.x.toFixed(3);
  showAssembly(false);
}

// Linked views: orbiting one turns the others to the same direction (each keeps its own
// target and distance). A view that follows redraws at most once per frame; its own change
// event is muted meanwhile (`following`), so following does not echo back.
function linkViews(from) {
  if (!document.getElementById('link').checked) return;
  const dir = from.camera.position.clone().sub(from.controls.target).normalize();
  for (const v of views) {
    if (v === from) continue;
    const d = v.camera.position.distanceTo(v.controls.target);
    const was = v.camera.position.clone(), up = v.camera.up.clone();
    v.camera.position.copy(v.controls.target).addScaledVector(dir, d);
    v.camera.up.copy(from.camera.up);
    // A view already looking that way is not drawn again (a draw waits for software GL).
    if (was.distanceTo(v.camera.position) <= 1e-9 * d && up.equals(v.camera.up)) continue;
    v.camera.lookAt(v.controls.target);
    v.following = true;
    v.controls.update();
    v.following = false;
    v.draw();
  }
}
for (const v of views) {
  v.onCameraChange = linkViews;
  // Followers draw coarse copies while the orbited view moves.
  v.onMove = (from, moving) => {
    if (!document.getElementById('link').checked && moving) return;
    for (const w of views) if (w !== from) w.useLod(moving, true);
  };
}

function request() {
  const A = sources.srcA, B = sources.srcB;
  return {
    a: A.box.querySelector('select').value, a_parts: [...A.picked].sort((x, y) => x - y),
    b: B.box.querySelector('select').value, b_parts: [...B.picked].sort((x, y) => x - y),
    eta: +document.getElementById('eta').value, iterations: +document.getElementById('iters').value,
    offset_b: document.getElementById('off').value.split(',').map(Number),
    rotate_b: turnB(), scale_b: scaleB(),
  };
}

// The energy per iteration as a line, the current frame marked.
function drawEnergy(frames, current) {
  const c = document.getElementById('energy');
  const g = c.getContext('2d');
  g.clearRect(0, 0, c.width, c.height);
  if (frames.length < 2) return;
  const es = frames.map(f => f.energy);
  const lo = Math.min(...es), hi = Math.max(...es);
  const x = i => 30 + (i / (frames.length - 1)) * (c.width - 40);
  const y = e => 10 + (hi > lo ? (hi - e) / (hi - lo) : 0.5) * (c.height - 30);
  g.strokeStyle = '#999'; g.beginPath(); g.moveTo(30, 10); g.lineTo(30, c.height - 20); g.lineTo(c.width - 10, c.height - 20); g.stroke();
  g.strokeStyle = '#0072b2'; g.lineWidth = 2; g.beginPath();
  es.forEach((e, i) => (i ? g.lineTo(x(i), y(e)) : g.moveTo(x(i), y(e))));
  g.stroke();
  g.fillStyle = '#d55e00'; g.beginPath(); g.arc(x(current), y(es[current]), 4, 0, 7); g.fill();
  g.fillStyle = '#222'; g.font = '11px sans-serif';
  g.fillText('energy ' + hi.toFixed(2), 34, 20); g.fillText(lo.toFixed(2), 34, c.height - 24);
  g.fillText('input', 24, c.height - 6); g.fillText('iteration ' + (frames.length - 1), c.width - 70, c.height - 6);
}

// Shows frame `i` of a composition's history in the result view.
function showFrame(frames, i) {
  // Removed parts (on the last frame) are drawn as grey ghosts, not pickable.
  const ghosts = (frames[i].ghosts ?? []).map(p => ({ ...p, part: -1 - p.part, ghost: true }));
  const last = i === frames.length - 1;
  const moved = new Set(last ? (frames.moved ?? []) : []);
  // The last frame shows the result with the sources' meshes moved onto its boxes.
  const mesh = last && frames.finalMesh ? frames.finalMesh : frames[i].mesh;
  const parts = mesh.parts.map(p => moved.has(p.part) ? { ...p, moved: true } : p);
  result.show({ parts: [...parts, ...ghosts] }, false);
  document.getElementById('frame').value = i;
  document.getElementById('frameLabel').textContent = i === 0 ? 'input' : i + ' of ' + (frames.length - 1);
  drawEnergy(frames, i);
}

// Reads a server-sent event stream from a fetch response, calling `on(event, data)` per event.
async function readEvents(response, on) {
  const reader = response.body.getReader();
  const decoder = new TextDecoder();
  let buffer = '';
  for (;;) {
    const { value, done } = await reader.read();
    if (done) break;
    buffer += decoder.decode(value, { stream: true });
    let cut;
    while ((cut = buffer.indexOf('\n\n')) >= 0) {
      const block = buffer.slice(0, cut);
      buffer = buffer.slice(cut + 2);
      let event = 'message', data = '';
      for (const line of block.split('\n')) {
        if (line.startsWith('event: ')) event = line.slice(7);
        else if (line.startsWith('data: ')) data += line.slice(6);
      }
      on(event, JSON.parse(data));
    }
  }
}

// Past compositions of this page, newest last: Undo goes back one.
const undoStack = [];
function showResult(entry) {
  const { r, frames } = entry;
  window.scoresComposed = r;
  previewing = false;
  frames.moved = r.moved;
  const slider = document.getElementById('frame');
  slider.max = frames.length - 1;
  slider.oninput = () => showFrame(frames, +slider.value);
  showFrame(frames, frames.length - 1);
  const removed = r.removed_parts.map(p => 'removed part ' + p.part + ' of ' + p.source);
  document.getElementById('summary').textContent = r.input_parts + ' parts -> ' + r.output_parts +
    ' parts, energy ' + r.initial_energy.toFixed(3) + ' -> ' + r.final_energy.toFixed(3) + ', ' +
    r.iterations + ' iterations, ' + r.seconds.toFixed(2) + ' s; ' + r.moved.length + ' parts moved (orange)';
  document.getElementById('result').innerHTML = '<pre>' + [...r.changes, ...removed].join('\n') +
    '</pre><img src="' + r.picture + '"><p>Download: <a href="' + r.glb + '" download="composed.glb">composed.glb</a> (with the part meshes) ' +
    '&middot; <a href="' + r.shape + '" download="composed.json">composed.json</a> (boxes, for every scores command)</p>';
  document.getElementById('undo').disabled = undoStack.length < 2;
  window.scoresLastResult = r;
}

async function compose() {
  const go = document.getElementById('go');
  if (go.disabled) return; // one composition at a time from this page
  go.disabled = true;
  const started = performance.now();
  const st = document.getElementById('status');
  st.textContent = 'composing...';
  document.getElementById('result').innerHTML = '';
  const body = request();
  // The state is in the URL: a composition can be shared and reloaded.
  history.replaceState(null, '', '#' + encodeURIComponent(JSON.stringify(body)));
  try {
    const response = await fetch('/api/compose/stream', { method: 'POST', body: JSON.stringify(body) });
    if (!response.ok) throw new Error((await response.json()).error || response.status);
    // Live: the boxes move iteration by iteration and the energy curve grows as they arrive.
    const live = [];
    let r = null;
    window.scoresStreamedFrames = 0;
    await readEvents(response, (event, data) => {
      if (event === 'frame') {
        live.push(data);
        window.scoresStreamedFrames = live.length;
        result.show(data.mesh, false);
        document.getElementById('frameLabel').textContent = 'iteration ' + (data.iteration + 1) + ' (live)';
        drawEnergy(live, live.length - 1);
      } else if (event === 'result') {
        r = data;
      } else if (event === 'error') {
        throw new Error(data.error);
      }
    });
    if (!r) throw new Error('the composition stream ended without a result');
    // The full history (the input first, removed parts as ghosts) for the slider.
    const frames = await getJson(r.history);
    undoStack.push({ body, r, frames });
    showResult(undoStack[undoStack.length - 1]);
    // Click to result shown, as the page measures it (the e2e test reports it).
    window.scoresComposeMs = performance.now() - started;
    // The sources' meshes moved onto the result's boxes follow (they take a moment to carry
    // over); the last frame switches to them when they arrive.
    getJson(r.mesh).then(m => {
      frames.finalMesh = m;
      const slider = document.getElementById('frame');
      if (window.scoresLastResult === r && +slider.value === frames.length - 1) showFrame(frames, frames.length - 1);
      window.scoresResultMeshes = r.mesh;
    }).catch(e => { document.getElementById('status').textContent = 'meshes: ' + e.message; });
    st.textContent = '';
  } catch (e) {
    st.textContent = 'error: ' + e.message;
  } finally {
    go.disabled = false;
  }
}

// Back to the composition before the last one: its picks, settings and result.
async function undo() {
  if (undoStack.length < 2) return;
  undoStack.pop();
  const entry = undoStack[undoStack.length - 1];
  await applyRequest(entry.body);
  history.replaceState(null, '', '#' + encodeURIComponent(JSON.stringify(entry.body)));
  showResult(entry);
}
document.getElementById('undo').onclick = undo;

async function applyRequest(body) {
  for (const [name, id, picks] of [['srcA', body.a, body.a_parts], ['srcB', body.b, body.b_parts]]) {
    const src = sources[name];
    src.box.querySelector('select').value = id;
    await fill(src, id, picks);
  }
  document.getElementById('eta').value = body.eta;
  document.getElementById('iters').value = body.iterations;
  document.getElementById('off').value = body.offset_b.join(',');
  document.getElementById('rot').value = body.rotate_b ?? 0;
  document.getElementById('scl').value = body.scale_b ?? 1;
}

// Turns B to the quarter turn (from its current turn, or from none with `fresh`) under which
// the model finds the assembly most plausible; `show`: draw the assembly after.
async function orientB(fresh, show = true) {
  if (fresh) document.getElementById('rot').value = '0';
  await takeTurn(getJson('/api/orient', { method: 'POST', body: JSON.stringify(request()) }), request().b, fresh);
  if (show) showAssembly(false);
}
// Puts the turn `answer` (an /api/orient reply, awaited) for shape `b` in the turn field.
async function takeTurn(answer, b, auto) {
  const st = document.getElementById('status');
  try {
    const o = await answer;
    document.getElementById('rot').value = o.rotate_b;
    st.textContent = 'B turned to ' + o.rotate_b + ' degrees (lowest energy of 4 turns' + (auto ? ', auto-orient' : '') + ')';
    window.scoresOrientedB = { turn: o.rotate_b, b };
  } catch (e) {
    st.textContent = (auto ? 'auto-orient: ' : 'error: ') + e.message;
  }
}
document.getElementById('orient').onclick = () => orientB(false);
// Datasets whose shapes face every which way (the server's `--auto-orient`) have B turned
// whenever either source's shape is picked; a turn from the URL or from Undo is kept.
let settings = { auto_orient: false };
async function pickShape(src, id) {
  await fill(src, id);
  if (settings.auto_orient) await orientB(true);
}
document.getElementById('go').onclick = compose;

(async () => {
  const [shapes, got] = await Promise.all([getJson('/api/shapes'), getJson('/api/settings')]);
  settings = got;
  let saved = null;
  try { saved = location.hash.length > 1 ? JSON.parse(decodeURIComponent(location.hash.slice(1))) : null; } catch (e) { saved = null; }
  for (const [name, pick] of [['srcA', 0], ['srcB', 1]]) {
    const src = sources[name];
    const sel = src.box.querySelector('select');
    const filter = src.box.querySelector('.filter');
    const gallery = src.box.querySelector('.gallery');
    // The search matches the id or the category; the gallery shows the matches' pictures
    // (drawn by the server, loaded as they scroll into view, once the page is ready).
    const list = q => {
      const keep = sel.value;
      sel.innerHTML = '';
      gallery.innerHTML = '';
      for (const s of shapes.filter(s => (s.id + ' ' + (s.category ?? '')).includes(q))) {
        const o = document.createElement('option');
        o.value = s.id; o.text = s.id + ' (' + s.parts + ' parts)';
        sel.append(o);
        const img = document.createElement('img');
        img.loading = 'lazy';
        img.alt = img.title = s.id + ' (' + s.parts + ' parts)';
        img.dataset.id = s.id;
        img.dataset.src = '/api/shape/' + encodeURIComponent(s.id) + '.png';
        if (galleryOn) img.src = img.dataset.src;
        img.classList.toggle('on', s.id === keep);
        img.onclick = () => { sel.value = s.id; pickShape(src, s.id); };
        gallery.append(img);
      }
      if ([...sel.options].some(o => o.value === keep)) sel.value = keep;
    };
    list('');
    filter.oninput = () => { list(filter.value); if (sel.value) pickShape(src, sel.value); };
    const id = saved ? (name === 'srcA' ? saved.a : saved.b) : shapes[Math.min(pick, shapes.length - 1)].id;
    sel.value = id;
    sel.onchange = () => pickShape(src, sel.value);
  }
  // Both sources load at once; with auto-orient, B's turn is asked for as soon as the picks
  // are known, while the meshes load.
  const ids = ['srcA', 'srcB'].map(name => sources[name].box.querySelector('select').value);
  const infos = await Promise.all(ids.map(id => getJson('/api/shape/' + encodeURIComponent(id) + '.json')));
  performance.mark('shapes');
  const picks = saved ? [saved.a_parts, saved.b_parts] : [defaultPicks(infos[0], 'upper'), defaultPicks(infos[1], 'lower')];
  const orienting = settings.auto_orient && !saved ? getJson('/api/orient', { method: 'POST', body: JSON.stringify({
    a: ids[0], a_parts: picks[0], b: ids[1], b_parts: picks[1], eta: +document.getElementById('eta').value,
    iterations: +document.getElementById('iters').value, offset_b: offsetB(), rotate_b: 0, scale_b: scaleB(),
  }) }) : null;
  await Promise.all(['srcA', 'srcB'].map((name, k) => fill(sources[name], ids[k], picks[k], infos[k])));
  performance.mark('filled');
  if (saved) {
    document.getElementById('eta').value = saved.eta;
    document.getElementById('iters').value = saved.iterations;
    document.getElementById('off').value = saved.offset_b.join(',');
    document.getElementById('rot').value = saved.rotate_b ?? 0;
    document.getElementById('scl').value = saved.scale_b ?? 1;
  }
  for (const id of ['off', 'rot', 'scl']) document.getElementById(id).onchange = () => showAssembly(false);
  if (orienting) await takeTurn(orienting, ids[1], true);
  performance.mark('oriented');
  loading = false;
  showAssembly(true);
  // Views already drawn and unchanged keep their frame (a draw waits for software GL).
  for (const v of views) if (v.drawQueued || !v.drawnOnce) v.drawNow();
  // Navigation start to ready, as the page measures it (the e2e test reports it).
  window.scoresReadyMs = performance.now();
  window.scoresReady = true;
  // The frame after the one that shows the views begins once that one is drawn: a bound on
  // when the views are on screen (the e2e test reports it beside the ready time).
  requestAnimationFrame(() => requestAnimationFrame(() => { window.scoresShownMs = performance.now(); }));
  showGallery();
  // The gizmo follows a moment later (the e2e test reports when).
  setTimeout(() => makeGizmo().then(() => { window.scoresGizmoMs = performance.now(); })
    .catch(e => { document.getElementById('status').textContent = 'gizmo: ' + e.message; }), 0);
})();
</script>
</body></html>
"##;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::structure::builder::{build_hierarchy, BuildOptions};
    use crate::structure::synthetic::random_chair;
    use crate::structure::Part;

    fn state() -> State {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("models/chair");
        let model = Model::load(&dir).unwrap();
        let shapes = (0..3)
            .map(|i| {
                let boxes = random_chair(i).boxes;
                let h = build_hierarchy(&boxes, &BuildOptions::default());
                Shape::new(
                    format!("c{i}"),
                    boxes.iter().map(|b| Part::from_obb(*b)).collect(),
                    Some(h),
                )
            })
            .collect();
        State::new(model, shapes).unwrap()
    }

    fn json(r: &Reply) -> serde_json::Value {
        serde_json::from_slice(&r.body).unwrap()
    }

    #[test]
    fn the_page_the_shape_list_and_shape_pictures() {
        let s = state();
        let page = respond(&s, "GET", "/", b"");
        assert_eq!(page.status, 200);
        assert!(String::from_utf8(page.body).unwrap().contains("/api/compose"));
        let list = json(&respond(&s, "GET", "/api/shapes", b""));
        assert_eq!(list.as_array().unwrap().len(), 3);
        assert_eq!(list[1]["id"], "c1");
        let png = respond(&s, "GET", "/api/shape/c0.png", b"");
        assert_eq!((png.status, png.content_type), (200, "image/png"));
        // The gallery asks again: the same picture, drawn once.
        assert_eq!(respond(&s, "GET", "/api/shape/c0.png", b"").body, png.body);
        assert_eq!(s.thumbnails.lock().unwrap().len(), 1);
        assert_eq!(&png.body[..4], b"\x89PNG");
        let parts = json(&respond(&s, "GET", "/api/shape/c0.json", b""));
        assert_eq!(parts["parts"][0]["color"].as_str().unwrap().len(), 7);
        assert_eq!(respond(&s, "GET", "/api/shape/nope.png", b"").status, 404);
        assert_eq!(respond(&s, "GET", "/elsewhere", b"").status, 404);
        assert_eq!(respond(&s, "DELETE", "/", b"").status, 405);
    }

    /// A shape whose parts have mesh files (as a PSB dataset's do) in `dir`.
    fn meshed_chair(dir: &std::path::Path, id: &str, seed: u64) -> Shape {
        let boxes = random_chair(seed).boxes;
        let h = build_hierarchy(&boxes, &BuildOptions::default());
        let parts = boxes
            .iter()
            .enumerate()
            .map(|(i, b)| {
                let name = format!("{id}_part{i}.obj");
                let mesh = crate::io::export::box_mesh(b);
                crate::io::obj::write_obj(dir.join(&name), &mesh).unwrap();
                Part {
                    mesh: Some(name),
                    ..Part::from_obb(*b)
                }
            })
            .collect();
        Shape::new(id, parts, Some(h))
    }

    #[test]
    fn shapes_with_meshes_draw_and_compose_and_downloads_read_back() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("models/chair");
        let model = Model::load(&dir).unwrap();
        let shapes = vec![
            meshed_chair(tmp.path(), "m0", 1),
            meshed_chair(tmp.path(), "m1", 2),
        ];
        let folders = vec![Some(tmp.path().to_path_buf()); 2];
        let s = State::with_folders(model, shapes, folders).unwrap();
        let png = respond(&s, "GET", "/api/shape/m0.png", b"");
        assert_eq!(png.status, 200, "{}", String::from_utf8_lossy(&png.body));
        let parts = json(&respond(&s, "GET", "/api/shape/m0.json", b""));
        assert_eq!(parts["parts"][0]["center"].as_array().unwrap().len(), 3);
        let req = br#"{"a": "m0", "a_parts": [0, 1], "b": "m1", "b_parts": [2, 3, 4, 5], "iterations": 3}"#;
        let r = respond(&s, "POST", "/api/compose", req);
        assert_eq!(r.status, 200, "{}", String::from_utf8_lossy(&r.body));
        let v = json(&r);
        assert!(v["removed_parts"].is_array());
        let shape = respond(&s, "GET", v["shape"].as_str().unwrap(), b"");
        let text = String::from_utf8(shape.body).unwrap();
        // The download carries the format header: every command reads it.
        let back = crate::io::json::shape_from_str(&text, std::path::Path::new("composed.json")).unwrap();
        assert_eq!(back.parts.len(), v["output_parts"].as_u64().unwrap() as usize);
        assert!(back.parts.iter().all(|p| p.mesh.is_none()));
        // The GLB download carries the meshes: as many mesh nodes as placed part instances.
        let glb = respond(&s, "GET", v["glb"].as_str().unwrap(), b"");
        assert_eq!((glb.status, glb.content_type), (200, "model/gltf-binary"));
        assert_eq!(&glb.body[..4], b"glTF");
    }

    #[test]
    fn three_js_ships_inside_and_meshes_come_per_part() {
        let s = state();
        let js = respond(&s, "GET", "/assets/three.module.min.js", b"");
        assert_eq!(
            (js.status, js.content_type),
            (200, "text/javascript; charset=utf-8")
        );
        assert!(js.body.len() > 500_000 && String::from_utf8_lossy(&js.body[..400]).contains("Three.js"));
        let controls = respond(&s, "GET", "/assets/jsm/controls/OrbitControls.js", b"");
        assert!(String::from_utf8_lossy(&controls.body).contains("class OrbitControls"));
        assert_eq!(
            json(&respond(&s, "GET", "/api/settings", b""))["auto_orient"],
            false
        );
        let on = State::new(s.model.clone(), s.shapes.clone())
            .unwrap()
            .with_auto_orient(true);
        assert_eq!(
            json(&respond(&on, "GET", "/api/settings", b""))["auto_orient"],
            true
        );
        let gizmo = respond(&s, "GET", "/assets/jsm/controls/TransformControls.js", b"");
        assert!(String::from_utf8_lossy(&gizmo.body).contains("class TransformControls"));
        assert!(
            String::from_utf8_lossy(&respond(&s, "GET", "/assets/THREE-LICENSE", b"").body).contains("MIT")
        );
        let page = String::from_utf8(respond(&s, "GET", "/", b"").body).unwrap();
        assert!(page.contains("/assets/three.module.min.js") && !page.contains("https://"));
        let mesh = json(&respond(&s, "GET", "/api/mesh/c0.json", b""));
        let parts = mesh["parts"].as_array().unwrap();
        assert_eq!(parts.len(), s.shapes[0].placed_boxes().len());
        // A box: 8 corners, 12 triangles.
        assert_eq!(parts[0]["positions"].as_array().unwrap().len(), 24);
        assert_eq!(parts[0]["triangles"].as_array().unwrap().len(), 36);
        assert_eq!(respond(&s, "GET", "/api/mesh/nope.json", b"").status, 404);
        let req = br#"{"a": "c0", "a_parts": [0, 1], "b": "c1", "b_parts": [2, 3, 4, 5], "iterations": 2}"#;
        let v = json(&respond(&s, "POST", "/api/compose", req));
        let result = json(&respond(&s, "GET", v["mesh"].as_str().unwrap(), b""));
        assert!(!result["parts"].as_array().unwrap().is_empty());
        assert_eq!(respond(&s, "GET", "/api/result/999.mesh.json", b"").status, 404);
        // The history: the input, then one frame per iteration, with the log's energies.
        let frames = json(&respond(&s, "GET", v["history"].as_str().unwrap(), b""));
        let frames = frames.as_array().unwrap();
        assert_eq!(frames.len(), v["iterations"].as_u64().unwrap() as usize + 1);
        assert_eq!(frames[0]["energy"], v["initial_energy"]);
        assert_eq!(frames.last().unwrap()["energy"], v["final_energy"]);
        assert!(frames
            .iter()
            .all(|f| !f["mesh"]["parts"].as_array().unwrap().is_empty()));
    }

    #[test]
    fn bad_compose_requests_get_plain_messages() {
        let s = state();
        let err = |body: &[u8]| {
            let r = respond(&s, "POST", "/api/compose", body);
            assert_eq!(r.status, 400);
            json(&r)["error"].as_str().unwrap().to_string()
        };
        let e = err(br#"{"a": "c0", "a_parts": [0], "b": "c1", "b_parts": [1], "eta": null}"#);
        assert!(
            e.contains("eta: invalid type: null") && !e.contains("line 1"),
            "{e}"
        );
        let e = err(br#"{"a": "c0", "a_parts": [], "b": "c1", "b_parts": [1]}"#);
        assert!(e.contains("pick at least one part of source A"), "{e}");
        let e = err(br#"{"a": "c0", "a_parts": [0], "b": "c1", "b_parts": [1], "colour": 1}"#);
        assert!(e.contains("colour"), "{e}");
    }

    #[test]
    fn compose_requests_run_and_their_results_download() {
        let s = state();
        let req = br#"{"a": "c0", "a_parts": [0, 1], "b": "c1", "b_parts": [2, 3, 4, 5], "eta": 1.0, "iterations": 3}"#;
        let r = respond(&s, "POST", "/api/compose", req);
        assert_eq!(r.status, 200, "{}", String::from_utf8_lossy(&r.body));
        let v = json(&r);
        assert_eq!(v["input_parts"], 6);
        assert_eq!(v["output_parts"], 6);
        let pic = respond(&s, "GET", v["picture"].as_str().unwrap(), b"");
        assert_eq!(&pic.body[..4], b"\x89PNG");
        let body = respond(&s, "GET", v["shape"].as_str().unwrap(), b"").body;
        let shape = crate::io::json::shape_from_str(
            std::str::from_utf8(&body).unwrap(),
            std::path::Path::new("c.json"),
        )
        .unwrap();
        assert_eq!(shape.parts.len(), 6);
        // Provenance names both sources.
        assert!(shape
            .parts
            .iter()
            .any(|p| p.provenance.as_ref().unwrap().shape == "c1"));
        // Bad requests say what is wrong.
        for (bad, what) in [
            (
                &br#"{"a": "zz", "a_parts": [0], "b": "c1", "b_parts": [1]}"#[..],
                "no shape",
            ),
            (
                br#"{"a": "c0", "a_parts": [99], "b": "c1", "b_parts": [1]}"#,
                "does not exist",
            ),
            (br#"{"a": "c0""#, "not a valid request"),
            (
                br#"{"a": "c0", "a_parts": [0], "b": "c1", "b_parts": [1], "eta": -1}"#,
                "eta",
            ),
            (
                br#"{"a": "c0", "a_parts": [0], "b": "c1", "b_parts": [1], "colour": 1}"#,
                "unknown field",
            ),
        ] {
            let r = respond(&s, "POST", "/api/compose", bad);
            assert_eq!(r.status, 400);
            let m = json(&r)["error"].as_str().unwrap().to_string();
            assert!(m.contains(what), "{m}");
        }
        assert_eq!(respond(&s, "GET", "/api/result/999.png", b"").status, 404);
    }

    /// Starts the server on a free port of 127.0.0.1 (the thread runs until the tests end).
    fn running() -> std::net::SocketAddr {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("models/chair");
        let model = Model::load(&dir).expect("the shipped chair model is in the repository");
        let shapes = vec![Shape::new(
            "c0",
            random_chair(0).boxes.iter().map(|b| Part::from_obb(*b)).collect(),
            None,
        )];
        let state = State::new(model, shapes).unwrap();
        let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        let addr = listener.local_addr().unwrap();
        std::thread::spawn(move || serve_listener(state, listener));
        addr
    }

    /// Sends `request` and reads the answer's status line (within `limit`).
    fn exchange(addr: std::net::SocketAddr, request: &[u8], limit: std::time::Duration) -> String {
        use std::io::{Read, Write};
        let mut c = std::net::TcpStream::connect(addr).unwrap();
        c.set_read_timeout(Some(limit)).unwrap();
        c.write_all(request).unwrap();
        let mut answer = Vec::new();
        let mut buf = [0u8; 4096];
        while let Ok(n) = c.read(&mut buf) {
            if n == 0 {
                break;
            }
            answer.extend_from_slice(&buf[..n]);
            if answer.windows(4).any(|w| w == b"\r\n\r\n") {
                break;
            }
        }
        String::from_utf8_lossy(&answer)
            .lines()
            .next()
            .unwrap_or("")
            .to_string()
    }

    #[test]
    fn a_stalled_upload_does_not_stall_other_clients() {
        use std::io::Write;
        let addr = running();
        let host = format!("Host: {addr}\r\n");
        // Half a body, then silence (the socket stays open).
        let mut stalled = std::net::TcpStream::connect(addr).unwrap();
        stalled
            .write_all(
                format!("POST /api/compose HTTP/1.1\r\n{host}Content-Length: 2000\r\n\r\n{{\"a\":")
                    .as_bytes(),
            )
            .unwrap();
        let t = std::time::Instant::now();
        let get = format!("GET /api/shapes HTTP/1.1\r\n{host}Connection: close\r\n\r\n");
        let status = exchange(addr, get.as_bytes(), std::time::Duration::from_secs(5));
        assert!(status.contains(" 200"), "{status:?}");
        assert!(
            t.elapsed() < std::time::Duration::from_secs(3),
            "{:?}",
            t.elapsed()
        );
        drop(stalled);
    }

    #[test]
    fn oversized_bodies_and_foreign_hosts_are_refused() {
        let addr = running();
        let limit = std::time::Duration::from_secs(5);
        let huge = format!(
            "POST /api/compose HTTP/1.1\r\nHost: {addr}\r\nContent-Length: 400000000\r\nConnection: close\r\n\r\n{{}}"
        );
        let status = exchange(addr, huge.as_bytes(), limit);
        assert!(status.contains(" 413"), "{status:?}");
        let foreign = "GET /api/shapes HTTP/1.1\r\nHost: evil.example:80\r\nConnection: close\r\n\r\n";
        assert!(exchange(addr, foreign.as_bytes(), limit).contains(" 403"));
        let cross_site = format!(
            "GET /api/shapes HTTP/1.1\r\nHost: {addr}\r\nOrigin: http://evil.example\r\nConnection: close\r\n\r\n"
        );
        assert!(exchange(addr, cross_site.as_bytes(), limit).contains(" 403"));
        let local = format!(
            "GET /api/shapes HTTP/1.1\r\nHost: localhost:{}\r\nConnection: close\r\n\r\n",
            addr.port()
        );
        assert!(exchange(addr, local.as_bytes(), limit).contains(" 200"));
    }

    #[test]
    fn a_streamed_composition_sends_every_iteration_then_the_result() {
        use std::io::{Read, Write};
        let addr = running();
        let body = br#"{"a":"c0","a_parts":[0,1],"b":"c0","b_parts":[2,3,4,5],"eta":1,"iterations":6}"#;
        let mut c = std::net::TcpStream::connect(addr).unwrap();
        c.set_read_timeout(Some(std::time::Duration::from_secs(60)))
            .unwrap();
        c.write_all(
            format!(
                "POST {STREAM_ROUTE} HTTP/1.1\r\nHost: {addr}\r\nContent-Length: {}\r\nConnection: close\r\n\r\n",
                body.len()
            )
            .as_bytes(),
        )
        .unwrap();
        c.write_all(body).unwrap();
        let mut answer = String::new();
        c.read_to_string(&mut answer).unwrap();
        assert!(answer.starts_with("HTTP/1.1 200"), "{answer:.200}");
        assert!(answer.contains("text/event-stream"));
        let frames = answer.matches("event: frame\n").count();
        let result_at = answer.find("event: result\n").expect("a result event");
        assert!(
            answer.rfind("event: frame\n").unwrap() < result_at,
            "frames come first"
        );
        // One frame per logged iteration: the result says how many there were.
        let data = answer[result_at..]
            .lines()
            .nth(1)
            .unwrap()
            .trim_start_matches("data: ");
        let result: serde_json::Value = serde_json::from_str(data).unwrap();
        assert_eq!(frames as u64, result["iterations"].as_u64().unwrap());
        assert!(frames >= 1);
        // A bad request streams an error event instead.
        let bad = br#"{"a":"c0","a_parts":[],"b":"c0","b_parts":[1]}"#;
        let mut c = std::net::TcpStream::connect(addr).unwrap();
        c.write_all(
            format!(
                "POST {STREAM_ROUTE} HTTP/1.1\r\nHost: {addr}\r\nContent-Length: {}\r\nConnection: close\r\n\r\n",
                bad.len()
            )
            .as_bytes(),
        )
        .unwrap();
        c.write_all(bad).unwrap();
        let mut answer = String::new();
        c.read_to_string(&mut answer).unwrap();
        assert!(answer.contains("event: error\n"), "{answer}");
        assert!(answer.contains("pick at least one part of source A"), "{answer}");
    }

    #[test]
    fn auto_orient_picks_the_turn_of_lowest_energy_and_turns_are_checked() {
        let s = state();
        let req = br#"{"a":"c0","a_parts":[0,1],"b":"c1","b_parts":[2,3,4,5],"rotate_b":0}"#;
        let v = json(&respond(&s, "POST", "/api/orient", req));
        let energies = v["energies"].as_array().unwrap();
        assert_eq!(energies.len(), 4);
        let turns: Vec<f64> = energies.iter().map(|e| e["rotate_b"].as_f64().unwrap()).collect();
        assert_eq!(turns, vec![0.0, 90.0, 180.0, 270.0]);
        let lowest = energies
            .iter()
            .min_by(|a, b| {
                a["energy"]
                    .as_f64()
                    .unwrap()
                    .total_cmp(&b["energy"].as_f64().unwrap())
            })
            .unwrap();
        assert_eq!(v["rotate_b"], lowest["rotate_b"]);
        // Turning B changes the assembly, so the energies differ.
        let e: Vec<f64> = energies.iter().map(|e| e["energy"].as_f64().unwrap()).collect();
        assert!(e.iter().any(|x| (x - e[0]).abs() > 1e-9), "{e:?}");
        // A turned and scaled B composes; the result lists the parts it moved.
        let turned = br#"{"a":"c0","a_parts":[0,1],"b":"c1","b_parts":[2,3,4,5],"rotate_b":90,"scale_b":1.2,"iterations":3}"#;
        let r = json(&respond(&s, "POST", "/api/compose", turned));
        assert!(r["moved"].is_array(), "{r}");
        for (bad, what) in [
            (
                &br#"{"a":"c0","a_parts":[0],"b":"c1","b_parts":[1],"scale_b":0}"#[..],
                "scale_b",
            ),
            (
                &br#"{"a":"c0","a_parts":[0],"b":"c1","b_parts":[1],"rotate_b":1e9}"#[..],
                "rotate_b",
            ),
        ] {
            let reply = respond(&s, "POST", "/api/orient", bad);
            assert_eq!(reply.status, 400);
            assert!(json(&reply)["error"].as_str().unwrap().contains(what));
        }
    }
}
