//! The interactive tool: a local web page to pick parts of two shapes, compose them and look at
//! the result. [`respond`] answers one request (so it is tested without sockets); [`serve`] runs
//! it behind a small HTTP server bound to the address given (127.0.0.1 by default in the CLI).

use crate::compose::{compose_sources, ComposeOptions, Source};
use crate::error::{Error, Result};
use crate::geom::Vec3;
use crate::model::Model;
use crate::render::{
    encode_png, palette_color, part_colors, render_items, ColorBy, RenderItem, RenderOptions, View,
};
use crate::structure::Shape;
use axum::response::IntoResponse;
use serde::Deserialize;
use std::collections::{HashMap, VecDeque};
use std::sync::Mutex;

/// Results kept for download (oldest dropped first).
const KEPT_RESULTS: usize = 32;

/// A kept result: its number, the before/after picture (PNG bytes) and the composed shape (JSON).
struct Kept {
    n: u64,
    png: Vec<u8>,
    json: String,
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
        })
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

/// Answers one request: `GET /`, `GET /api/shapes`, `GET /api/shape/<id>.png|.json`,
/// `POST /api/compose`, `GET /api/result/<n>.png|.json`.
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
                    "parts": shape.parts.iter().enumerate().map(|(i, p)| serde_json::json!({
                        "index": i,
                        "color": hex(palette_color(i)),
                        "label": p.label,
                        "size": [p.obb.lengths.x, p.obb.lengths.y, p.obb.lengths.z],
                        "center": [p.obb.center.x, p.obb.center.y, p.obb.center.z],
                    })).collect::<Vec<_>>(),
                })),
                "png" => {
                    let mut item = RenderItem::new(shape, folder);
                    item.colors = Some(part_colors(shape, &ColorBy::Part));
                    item.caption = Some(shape.id.clone());
                    match picture(&[item], vec![View::ThreeQuarter], 320, 280) {
                        Ok(b) => Reply::png(b),
                        Err(e) => Reply::error(500, &e.to_string()),
                    }
                }
                _ => Reply::error(404, "expected .png or .json"),
            }
        }
        ("POST", "/api/compose") => match compose_request(state, body) {
            Ok(v) => Reply::json(&v),
            Err(e) => Reply::error(400, &e.to_string()),
        },
        ("GET", p) if p.starts_with("/api/result/") => {
            let name = &p["/api/result/".len()..];
            let Some((n, ext)) = name.rsplit_once('.') else {
                return Reply::error(404, "expected .png or .json");
            };
            let Ok(n) = n.parse::<u64>() else {
                return Reply::error(404, "no such result");
            };
            let results = state.results.lock().expect("results lock");
            match results.kept.iter().find(|r| r.n == n) {
                Some(k) if ext == "png" => Reply::png(k.png.clone()),
                Some(k) if ext == "json" => Reply {
                    status: 200,
                    content_type: "application/json",
                    body: k.json.clone().into_bytes(),
                },
                _ => Reply::error(404, "no such result (only the latest are kept)"),
            }
        }
        ("GET", _) => Reply::error(404, &format!("no page {path}")),
        _ => Reply::error(405, &format!("{method} is not supported here")),
    }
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

fn compose_request(state: &State, body: &[u8]) -> Result<serde_json::Value> {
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
    let get = |id: &str| {
        state
            .by_id
            .get(id)
            .map(|&i| &state.shapes[i])
            .ok_or_else(|| Error::invalid("compose request", format!("no shape {id:?}")))
    };
    let (a, b) = (get(&req.a)?, get(&req.b)?);
    // The same shape twice: give the second its own id so provenance stays apart.
    let b_own;
    let b = if a.id == b.id {
        b_own = Shape {
            id: format!("{}#2", b.id),
            ..b.clone()
        };
        &b_own
    } else {
        b
    };
    let sources = [
        Source {
            parts: Some(req.a_parts.clone()),
            ..Source::whole(a)
        },
        Source {
            parts: Some(req.b_parts.clone()),
            offset: Vec3::new(req.offset_b[0], req.offset_b[1], req.offset_b[2]),
            ..Source::whole(b)
        },
    ];
    let start = std::time::Instant::now();
    let options = ComposeOptions {
        eta_threshold: req.eta,
        iterations: req.iterations,
        ..Default::default()
    };
    let (assembly, c) = compose_sources(&state.model, &sources, &options)?;
    let input = assembly.shape;
    let seconds = start.elapsed().as_secs_f64();
    let by = ColorBy::Provenance {
        sources: vec![a.id.clone(), b.id.clone()],
    };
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
    let mut results = state.results.lock().expect("results lock");
    results.last += 1;
    let n = results.last;
    results.kept.push_back(Kept {
        n,
        png,
        json: shape_json,
    });
    while results.kept.len() > KEPT_RESULTS {
        results.kept.pop_front();
    }
    Ok(serde_json::json!({
        "picture": format!("/api/result/{n}.png"),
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
        "initial_energy": c.initial_energy,
        "final_energy": c.log.last().map(|l| l.energy).unwrap_or(c.initial_energy),
        "iterations": c.log.len(),
        "seconds": seconds,
    }))
}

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
    match tokio::task::spawn_blocking(move || respond(&worker.state, &method, &url, &body)).await {
        Ok(reply) => to_response(reply),
        Err(e) => {
            tracing::error!("a request handler failed: {e}");
            plain(500, "internal error while answering this request")
        }
    }
}

const PAGE: &str = r##"<!doctype html>
<html><head><meta charset="utf-8"><title>scores: compose parts of two shapes</title>
<style>
body { font-family: sans-serif; margin: 1em 2em; color: #222; }
.row { display: flex; gap: 2em; flex-wrap: wrap; }
.src { border: 1px solid #ccc; padding: 0.8em; border-radius: 6px; }
.src h2 { margin: 0 0 0.4em 0; font-size: 1.1em; }
.parts label { display: inline-block; margin: 2px 6px 2px 0; }
.sw { display: inline-block; width: 0.9em; height: 0.9em; vertical-align: middle; border: 1px solid #555; }
#result img { max-width: 100%; }
pre { background: #f5f5f5; padding: 0.6em; }
</style></head>
<body>
<h1>Compose parts of two shapes</h1>
<p>Pick a shape for each source, tick the parts to take (colours match the picture), and compose.
Source A is drawn red in the result, B green, synthesised parts blue.</p>
<div class="row">
  <div class="src" id="srcA"><h2>Source A</h2><select></select><div><img width="320" height="280"></div><div class="parts"></div></div>
  <div class="src" id="srcB"><h2>Source B</h2><select></select><div><img width="320" height="280"></div><div class="parts"></div></div>
</div>
<p>eta_T <input id="eta" type="number" value="0.7" min="0" max="1" step="0.05">
 (1 = exact composition) &nbsp; offset of B: <input id="off" value="0,0,0" size="10">
 <button id="go">Compose</button> <span id="status"></span></p>
<div id="result"></div>
<script>
async function getJson(url, opts) { const r = await fetch(url, opts); const j = await r.json(); if (!r.ok) throw new Error(j.error || r.status); return j; }
async function fill(box, id, half) {
  box.querySelector('img').src = '/api/shape/' + encodeURIComponent(id) + '.png';
  const s = await getJson('/api/shape/' + encodeURIComponent(id) + '.json');
  const parts = box.querySelector('.parts'); parts.innerHTML = '';
  // Upper parts of A and lower parts of B by default: split at the median part-centre height.
  const ys = s.parts.map(p => p.center[1]).sort((x, y) => x - y);
  const cut = ys[Math.floor(ys.length / 2)];
  s.parts.forEach(p => {
    const l = document.createElement('label');
    const c = document.createElement('input'); c.type = 'checkbox'; c.value = p.index;
    c.checked = half === 'upper' ? p.center[1] >= cut : p.center[1] < cut;
    const sw = document.createElement('span'); sw.className = 'sw'; sw.style.background = p.color;
    l.append(c, sw, ' ' + p.index + (p.label ? ' ' + p.label : '')); parts.append(l);
  });
}
function chosen(box) { return [...box.querySelectorAll('.parts input:checked')].map(c => +c.value); }
(async () => {
  const shapes = await getJson('/api/shapes');
  for (const [name, pick, half] of [['srcA', 0, 'upper'], ['srcB', 1, 'lower']]) {
    const box = document.getElementById(name); const sel = box.querySelector('select');
    shapes.forEach(s => { const o = document.createElement('option'); o.value = s.id; o.text = s.id + ' (' + s.parts + ' parts)'; sel.append(o); });
    sel.value = shapes[Math.min(pick, shapes.length - 1)].id;
    sel.onchange = () => fill(box, sel.value, half);
    await fill(box, sel.value, half);
  }
})();
document.getElementById('go').onclick = async () => {
  const go = document.getElementById('go');
  if (go.disabled) return; // one composition at a time from this page
  go.disabled = true;
  const st = document.getElementById('status'); st.textContent = 'composing...';
  document.getElementById('result').innerHTML = '';
  const A = document.getElementById('srcA'), B = document.getElementById('srcB');
  const body = { a: A.querySelector('select').value, a_parts: chosen(A), b: B.querySelector('select').value, b_parts: chosen(B),
    eta: +document.getElementById('eta').value, offset_b: document.getElementById('off').value.split(',').map(Number) };
  try {
    const r = await getJson('/api/compose', { method: 'POST', body: JSON.stringify(body) });
    st.textContent = '';
    document.getElementById('result').innerHTML = '<img src="' + r.picture + '"><pre>' +
      r.input_parts + ' parts -> ' + r.output_parts + ' parts, energy ' + r.initial_energy.toFixed(3) + ' -> ' + r.final_energy.toFixed(3) +
      ', ' + r.iterations + ' iterations, ' + r.seconds.toFixed(2) + ' s\n' + r.changes.join('\n') +
      '</pre><a href="' + r.shape + '" download="composed.json">composed.json</a>';
  } catch (e) { st.textContent = 'error: ' + e.message; }
  finally { go.disabled = false; }
};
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
}
