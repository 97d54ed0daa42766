//! The `scores._scores` extension module: shapes, models, composition, import, rendering and
//! export of the `scores` library for Python. The `scores` package (python/scores) wraps it
//! with keyword-friendly functions and `Shape.to_trimesh`.
//!
//! Boxes cross the boundary as numpy arrays of 12 numbers per box in the library's layout
//! (centre xyz, lengths along the two given axes and their cross product, axis 1 xyz, axis 2
//! xyz). Errors become `scores.ScoresError` with the library's message; long calls (composition,
//! import, rendering, export) release the GIL.

use numpy::{IntoPyArray, PyArray2, PyArray3, PyArrayMethods, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::PyException;
use pyo3::prelude::*;
use scores::bench::scorecard::{Scorecard, ScorecardOptions};
use scores::compose::{compose_sources, ComposeOptions, Source};
use scores::geom::{Obb, Vec3};
use scores::io::dataset::{DatasetIndex, Split};
use scores::io::export::{export_shape, ExportOptions};
use scores::io::{self, ImportOptions};
use scores::jobs::compose::{run_with_model, ComposeJob, SourceSpec};
use scores::model::Model;
use scores::render::{render_shape, RenderOptions, View};
use scores::structure::builder::{build_hierarchy, BuildOptions};
use scores::structure::{Part, Shape, Summary};
use std::path::PathBuf;

pyo3::create_exception!(
    _scores,
    ScoresError,
    PyException,
    "An error from the scores library."
);

fn err(e: scores::Error) -> PyErr {
    ScoresError::new_err(e.to_string())
}

fn invalid(context: &str, message: impl Into<String>) -> PyErr {
    err(scores::Error::invalid(context, message))
}

/// `'text'` or `None`, as Python writes an optional string.
fn py_option(s: &Option<String>) -> String {
    s.as_ref().map_or("None".into(), |s| format!("{s:?}"))
}

/// Boxes as an (n, 12) float64 array.
fn boxes_array<'py>(py: Python<'py>, boxes: impl Iterator<Item = Obb>) -> Bound<'py, PyArray2<f64>> {
    let rows: Vec<[f64; 12]> = boxes.map(|b| b.to_params()).collect();
    let flat: Vec<f64> = rows.iter().flatten().copied().collect();
    flat.into_pyarray(py)
        .reshape([rows.len(), 12])
        .expect("n x 12 elements reshape to (n, 12)")
}

/// A shape: parts (oriented boxes, optional labels, meshes and provenance) and an optional
/// binary hierarchy of adjacency and symmetry nodes.
#[pyclass(name = "Shape", module = "scores")]
#[derive(Clone)]
struct PyShape {
    inner: Shape,
    /// The folder the part mesh paths are relative to (the shape file's folder).
    folder: Option<PathBuf>,
}

#[pymethods]
impl PyShape {
    /// Reads a shape JSON file (`scores` format).
    #[staticmethod]
    fn load(path: PathBuf) -> PyResult<Self> {
        let inner = io::load_shape(&path).map_err(err)?;
        Ok(PyShape {
            inner,
            folder: path.parent().map(PathBuf::from),
        })
    }

    /// A shape from shape JSON text.
    #[staticmethod]
    fn from_json(text: &str) -> PyResult<Self> {
        let inner = io::json::shape_from_str(text, std::path::Path::new("<json>")).map_err(err)?;
        Ok(PyShape { inner, folder: None })
    }

    /// A shape of one part per row of `boxes` (an (n, 12) array), with the hierarchy the builder
    /// finds for them unless `hierarchy` is false.
    #[staticmethod]
    #[pyo3(signature = (id, boxes, hierarchy = true, category = None, labels = None))]
    fn from_boxes(
        id: &str,
        boxes: PyReadonlyArray2<'_, f64>,
        hierarchy: bool,
        category: Option<String>,
        labels: Option<Vec<String>>,
    ) -> PyResult<Self> {
        let shape = boxes.shape();
        if shape[1] != 12 {
            return Err(invalid(
                "boxes",
                format!("must have 12 columns, got {}", shape[1]),
            ));
        }
        let data = boxes.as_array();
        let mut obbs = Vec::with_capacity(shape[0]);
        for (i, row) in data.rows().into_iter().enumerate() {
            let p: [f64; 12] = std::array::from_fn(|k| row[k]);
            obbs.push(Obb::from_params(&p).map_err(|e| invalid(&format!("box {i}"), e.to_string()))?);
        }
        if let Some(l) = &labels {
            if l.len() != obbs.len() {
                return Err(invalid(
                    "labels",
                    format!("{} labels for {} boxes", l.len(), obbs.len()),
                ));
            }
        }
        let h = hierarchy.then(|| build_hierarchy(&obbs, &BuildOptions::default()));
        let parts = obbs
            .iter()
            .enumerate()
            .map(|(i, b)| Part {
                label: labels.as_ref().map(|l| l[i].clone()),
                ..Part::from_obb(*b)
            })
            .collect();
        let mut inner = Shape::new(id, parts, h);
        inner.category = category;
        inner.validate().map_err(err)?;
        Ok(PyShape { inner, folder: None })
    }

    /// Writes the shape as JSON (atomically).
    fn save(&self, path: PathBuf) -> PyResult<()> {
        io::save_shape(&self.inner, path).map_err(err)
    }

    /// The shape as JSON text (what `save` writes).
    fn to_json(&self) -> String {
        io::json::shape_to_string(&self.inner)
    }

    /// The shape's id.
    #[getter]
    fn id(&self) -> String {
        self.inner.id.clone()
    }

    /// Its category (`None` when unknown).
    #[getter]
    fn category(&self) -> Option<String> {
        self.inner.category.clone()
    }

    #[setter]
    fn set_category(&mut self, category: Option<String>) {
        self.inner.category = category;
    }

    /// The folder its part mesh paths are relative to, if known.
    #[getter]
    fn folder(&self) -> Option<PathBuf> {
        self.folder.clone()
    }

    /// Each part's label (`None` where it has none).
    #[getter]
    fn labels(&self) -> Vec<Option<String>> {
        self.inner.parts.iter().map(|p| p.label.clone()).collect()
    }

    /// Each part's mesh file, relative to `folder` (`None` for box-only parts).
    #[getter]
    fn meshes(&self) -> Vec<Option<String>> {
        self.inner.parts.iter().map(|p| p.mesh.clone()).collect()
    }

    /// Where each part came from, as (source shape id, part index), `None` for parts that
    /// composition added.
    #[getter]
    fn provenance(&self) -> Vec<Option<(String, usize)>> {
        self.inner
            .parts
            .iter()
            .map(|p| p.provenance.as_ref().map(|q| (q.shape.clone(), q.part)))
            .collect()
    }

    /// Whether the shape has a hierarchy.
    #[getter]
    fn has_hierarchy(&self) -> bool {
        self.inner.hierarchy.is_some()
    }

    fn __len__(&self) -> usize {
        self.inner.parts.len()
    }

    fn __repr__(&self) -> String {
        format!(
            "Shape(id={:?}, parts={}, category={}, hierarchy={})",
            self.inner.id,
            self.inner.parts.len(),
            py_option(&self.inner.category),
            if self.inner.hierarchy.is_some() {
                "True"
            } else {
                "False"
            }
        )
    }

    /// The parts' boxes, one row of 12 numbers per part.
    fn boxes<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        boxes_array(py, self.inner.parts.iter().map(|p| p.obb))
    }

    /// Every box the shape shows: the parts' and the instances of their symmetry groups.
    fn placed_boxes<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        boxes_array(py, self.inner.placed_boxes().into_iter().map(|p| p.obb))
    }

    /// Replaces the hierarchy by the one the builder finds for the boxes.
    fn build_hierarchy(&mut self) {
        self.inner.hierarchy = Some(build_hierarchy(&self.inner.boxes(), &BuildOptions::default()));
    }

    /// A text summary: parts, hierarchy depth, symmetry groups, size (as `scores info`).
    fn summary(&self) -> String {
        Summary::of(&self.inner).to_text()
    }

    /// Plausibility measures that do not come from a model, as JSON text (the Python
    /// wrapper returns a dict): floating boxes, interpenetration, symmetry, whether it stands.
    fn scorecard_json(&self) -> PyResult<String> {
        let s = Scorecard::of(&self.inner, &ScorecardOptions::default()).map_err(err)?;
        serde_json::to_string(&s).map_err(|e| invalid("scorecard", e.to_string()))
    }

    /// A picture of the shape as an (height, width * views, 3) uint8 array: `views` standard
    /// views (3/4, front, side, top) side by side, part meshes where the shape has them.
    #[pyo3(signature = (width = 400, height = 400, views = 1))]
    fn render<'py>(
        &self,
        py: Python<'py>,
        width: u32,
        height: u32,
        views: usize,
    ) -> PyResult<Bound<'py, PyArray3<u8>>> {
        if !(1..=4).contains(&views) {
            return Err(invalid("views", format!("must be 1 to 4, got {views}")));
        }
        let opts = RenderOptions {
            panel_width: width,
            panel_height: height,
            views: View::standard(views),
            ..Default::default()
        };
        let img = py
            .allow_threads(|| render_shape(&self.inner, self.folder.as_deref(), &opts))
            .map_err(err)?;
        let (h, w) = (img.height as usize, img.width as usize);
        Ok(img
            .pixels
            .into_pyarray(py)
            .reshape([h, w, 3])
            .expect("h x w x 3 pixels reshape"))
    }

    /// Writes the shape's geometry as OBJ, PLY or binary glTF (by the extension of `path`):
    /// part meshes where it has them and `meshes` is true, boxes elsewhere.
    #[pyo3(signature = (path, meshes = true))]
    fn export(&self, py: Python<'_>, path: PathBuf, meshes: bool) -> PyResult<()> {
        let opts = ExportOptions {
            use_meshes: meshes && self.folder.is_some(),
            ..Default::default()
        };
        py.allow_threads(|| export_shape(&self.inner, self.folder.as_deref(), &path, &opts))
            .map(|_| ())
            .map_err(err)
    }
}

/// A trained SCORES model (loaded once; compose with it as often as needed).
#[pyclass(name = "Model", module = "scores", frozen)]
struct PyModel {
    inner: Model,
    spec: String,
}

#[pymethods]
impl PyModel {
    /// A model folder (from `scores train`) or the name of a shipped model (`chair`,
    /// `partnet-chair`, `partnet-table`, `partnet-storage`).
    #[staticmethod]
    #[pyo3(signature = (spec = "chair".into()))]
    fn load(py: Python<'_>, spec: PathBuf) -> PyResult<Self> {
        let inner = py.allow_threads(|| Model::open(&spec)).map_err(err)?;
        Ok(PyModel {
            inner,
            spec: spec.display().to_string(),
        })
    }

    /// The category of shapes it was trained on (`None`: any).
    #[getter]
    fn category(&self) -> Option<String> {
        self.inner.config.category.clone()
    }

    /// The prior's energy of a shape under its own hierarchy: the summed VQ error of its
    /// nodes (lower is more plausible).
    fn energy(&self, py: Python<'_>, shape: &PyShape) -> PyResult<f64> {
        use scores::compose::resample::{energy, NodeScorer};
        let Some(h) = &shape.inner.hierarchy else {
            return Err(invalid(&format!("shape {}", shape.inner.id), "has no hierarchy"));
        };
        let errors = py
            .allow_threads(|| {
                self.inner
                    .node_errors(&shape.inner.boxes(), std::slice::from_ref(h))
            })
            .map_err(err)?;
        Ok(energy(&errors[0]))
    }

    fn __repr__(&self) -> String {
        format!(
            "Model({:?}, category={})",
            self.spec,
            py_option(&self.inner.config.category)
        )
    }
}

/// What a composition did: the result, its assembled input, the changes and the log.
#[pyclass(name = "Composition", module = "scores", frozen)]
struct PyComposition {
    /// The composed shape.
    #[pyo3(get)]
    shape: PyShape,
    /// The assembled input (sources placed by their centroids), as composition started.
    #[pyo3(get)]
    input: PyShape,
    /// Each structural change in words.
    #[pyo3(get)]
    changes: Vec<String>,
    /// The same changes as JSON (kind, iteration, part or node, evidence).
    #[pyo3(get)]
    changes_json: String,
    /// The per-iteration log as JSON.
    #[pyo3(get)]
    log_json: String,
    /// Energy of the input.
    #[pyo3(get)]
    initial_energy: f64,
    /// Energy of the result.
    #[pyo3(get)]
    final_energy: f64,
    /// Indices of parts composition added.
    #[pyo3(get)]
    added: Vec<usize>,
    /// How many input parts it removed.
    #[pyo3(get)]
    removed: usize,
    /// Seconds the composition took.
    #[pyo3(get)]
    seconds: f64,
}

#[pymethods]
impl PyComposition {
    fn __repr__(&self) -> String {
        format!(
            "Composition({} -> {} parts, energy {:.3} -> {:.3}, {} changes)",
            self.input.inner.parts.len(),
            self.shape.inner.parts.len(),
            self.initial_energy,
            self.final_energy,
            self.changes.len()
        )
    }
}

/// A source as Python passes it: a shape, the parts to take (`None`: all), an offset.
type SourceArg = (PyShape, Option<Vec<usize>>, Option<[f64; 3]>);

/// Composes parts of several shapes with a loaded model. `sources`: (shape, part indices or
/// None for all, offset xyz or None) triples; with `as_placed`, the one source is composed
/// where it is (no assembly, as StructMerge composes its inputs). Options as in
/// `ComposeOptions`.
#[pyfunction]
#[pyo3(signature = (model, sources, iterations, eta, seed, attach, keep_contact, structural_edits, resample, adjust, as_placed = false))]
#[allow(clippy::too_many_arguments)]
fn compose(
    py: Python<'_>,
    model: &PyModel,
    sources: Vec<SourceArg>,
    iterations: usize,
    eta: f64,
    seed: u64,
    attach: bool,
    keep_contact: bool,
    structural_edits: bool,
    resample: bool,
    adjust: bool,
    as_placed: bool,
) -> PyResult<PyComposition> {
    if sources.is_empty() {
        return Err(invalid("compose", "needs at least one source"));
    }
    if as_placed && (sources.len() != 1 || sources[0].1.is_some() || sources[0].2.is_some()) {
        return Err(invalid("compose", "as_placed takes one whole shape"));
    }
    let options = ComposeOptions {
        iterations,
        eta_threshold: eta,
        seed,
        attach,
        keep_contact,
        structural_edits,
        resample,
        adjust,
        ..ComposeOptions::default()
    };
    let start = std::time::Instant::now();
    let (assembly, c) = py
        .allow_threads(|| {
            if as_placed {
                let shape = &sources[0].0.inner;
                let c = scores::compose::compose(&model.inner, shape, &options)?;
                return Ok((
                    scores::compose::Assembly {
                        shape: shape.clone(),
                        source_of: vec![0; shape.parts.len()],
                        attachment: Default::default(),
                    },
                    c,
                ));
            }
            let srcs: Vec<Source> = sources
                .iter()
                .map(|(s, parts, offset)| Source {
                    parts: parts.clone(),
                    offset: offset.map_or(Vec3::zeros(), |o| Vec3::new(o[0], o[1], o[2])),
                    ..Source::whole(&s.inner)
                })
                .collect();
            compose_sources(&model.inner, &srcs, &options)
        })
        .map_err(err)?;
    Ok(PyComposition {
        changes: c.changes.iter().map(ToString::to_string).collect(),
        changes_json: to_json(&c.changes),
        log_json: to_json(&c.log),
        initial_energy: c.initial_energy,
        final_energy: c.log.last().map_or(c.initial_energy, |l| l.energy),
        added: c.added.clone(),
        removed: c.removed.len(),
        seconds: start.elapsed().as_secs_f64(),
        shape: PyShape {
            inner: c.shape,
            folder: None,
        },
        input: PyShape {
            inner: assembly.shape,
            folder: None,
        },
    })
}

/// The composition's records as JSON (they serialise by construction).
fn to_json<T: serde::Serialize>(value: &T) -> String {
    serde_json::to_string(value).expect("composition records serialise")
}

/// The whole `scores compose` job: composes shape files (`sources`: (path, part indices or
/// None)) with a loaded model and writes the result folder `out` (composed.json/glb/obj with
/// the source meshes, report.json, pictures); returns report.json's text.
#[pyfunction]
#[pyo3(signature = (model, sources, out, iterations, eta, seed, pictures, docking, force))]
#[allow(clippy::too_many_arguments)]
fn compose_files(
    py: Python<'_>,
    model: &PyModel,
    sources: Vec<(PathBuf, Option<Vec<usize>>)>,
    out: PathBuf,
    iterations: usize,
    eta: f64,
    seed: u64,
    pictures: bool,
    docking: bool,
    force: bool,
) -> PyResult<String> {
    let job = ComposeJob {
        model_dir: PathBuf::from(&model.spec),
        sources: sources
            .into_iter()
            .map(|(path, parts)| SourceSpec { path, parts })
            .collect(),
        offsets: vec![],
        options: ComposeOptions {
            iterations,
            eta_threshold: eta,
            seed,
            ..ComposeOptions::default()
        },
        out_dir: out,
        overwrite: force,
        any_category: false,
        scale_to: None,
        parts_db: None,
        docking,
        rotations: vec![],
        auto_orient: false,
        pictures,
        extra_files: vec![],
    };
    let (_, report) = py
        .allow_threads(|| run_with_model(&job, &model.inner))
        .map_err(err)?;
    serde_json::to_string_pretty(&report).map_err(|e| invalid("report", e.to_string()))
}

/// Imports a dataset (`kind`: grass, psb, obj or shapeassembly) from `input` into the dataset
/// folder `out`; returns how many shapes it holds.
#[pyfunction]
#[pyo3(signature = (kind, input, out, category = None, seed = 0, test_fraction = 0.2, force = false, segmentation = None))]
#[allow(clippy::too_many_arguments)]
fn import_dataset(
    py: Python<'_>,
    kind: &str,
    input: PathBuf,
    out: PathBuf,
    category: Option<String>,
    seed: u64,
    test_fraction: f64,
    force: bool,
    segmentation: Option<usize>,
) -> PyResult<usize> {
    if !(0.0..=1.0).contains(&test_fraction) {
        return Err(invalid(
            "test_fraction",
            format!("must be between 0 and 1, got {test_fraction}"),
        ));
    }
    let opts = ImportOptions {
        seed,
        test_fraction,
        overwrite: force,
        segmentation,
        category,
    };
    let report = py
        .allow_threads(|| match kind {
            "grass" => Ok(io::grass::import(&input, &out, &opts)),
            "psb" => Ok(io::psb::import(&input, &out, &opts)),
            "obj" => Ok(io::obj::import(&input, &out, &opts)),
            "shapeassembly" => Ok(io::shapeassembly::import(&input, &out, &opts)),
            _ => Err(()),
        })
        .map_err(|_| {
            invalid(
                "kind",
                format!("must be grass, psb, obj or shapeassembly, got {kind:?}"),
            )
        })?
        .map_err(err)?;
    Ok(report.index.shapes.len())
}

/// The shapes of a dataset folder (`split`: "train", "test" or None for all), each knowing the
/// folder its meshes are in.
#[pyfunction]
#[pyo3(signature = (folder, split = None))]
fn load_dataset(py: Python<'_>, folder: PathBuf, split: Option<&str>) -> PyResult<Vec<PyShape>> {
    let split = match split {
        None => None,
        Some("train") => Some(Split::Train),
        Some("test") => Some(Split::Test),
        Some(other) => {
            return Err(invalid(
                "split",
                format!("must be train, test or None, got {other:?}"),
            ))
        }
    };
    let index = DatasetIndex::load(&folder).map_err(err)?;
    let entries: Vec<_> = index.entries(split).cloned().collect();
    py.allow_threads(|| {
        entries
            .iter()
            .map(|e| {
                let path = folder.join(&e.file);
                let inner = io::load_shape(&path)?;
                Ok(PyShape {
                    inner,
                    folder: path.parent().map(PathBuf::from),
                })
            })
            .collect::<scores::Result<Vec<_>>>()
    })
    .map_err(err)
}

/// A StructMerge trial (exact setting): the parts of `shape` split into `a` and `b`, group b
/// moved by `distance` x the diagonal in a random direction, every box noised by `noise`
/// (as `scores bench structmerge`). Returns (input, truth): compose the input, then score the
/// result against the truth with `merge_error`.
#[pyfunction]
#[pyo3(signature = (shape, a, b, noise = 0.05, distance = 0.2, seed = 0))]
fn structmerge_trial(
    shape: &PyShape,
    a: Vec<usize>,
    b: Vec<usize>,
    noise: f64,
    distance: f64,
    seed: u64,
) -> PyResult<(PyShape, PyShape)> {
    use scores::bench::merge::{prepare, Flex, Setting};
    use scores::bench::structmerge::Case;
    for (name, v) in [("noise", noise), ("distance", distance)] {
        if !(v.is_finite() && (0.0..=2.0).contains(&v)) {
            return Err(invalid(name, format!("must be between 0 and 2, got {v}")));
        }
    }
    let n = shape.inner.parts.len();
    if a.is_empty() || b.is_empty() || a.iter().chain(&b).any(|&p| p >= n) {
        return Err(invalid(
            "groups",
            format!("a and b must be non-empty lists of part indices below {n}"),
        ));
    }
    let case = Case {
        shape: shape.inner.id.clone(),
        a,
        b,
    };
    let setting = Setting {
        noise,
        distance,
        flex: Flex::Exact,
    };
    let p = prepare(&shape.inner, &case, &setting, seed).map_err(err)?;
    let wrap = |inner| PyShape { inner, folder: None };
    Ok((wrap(p.input), wrap(p.truth)))
}

/// StructMerge's merge error of `output` against `truth`: the sum over truth boxes of the
/// squared distance of the 12 box parameters (parameterisation-invariant), parts matched by
/// provenance.
#[pyfunction]
fn merge_error(output: &PyShape, truth: &PyShape) -> f64 {
    scores::bench::merge::score(&output.inner, &truth.inner).error
}

/// The shipped models as JSON (name, category, training data).
#[pyfunction]
fn shipped_models_json() -> String {
    let rows: Vec<serde_json::Value> = scores::model::shipped::SHIPPED
        .iter()
        .map(|m| serde_json::json!({"name": m.name, "category": m.category, "trained_on": m.trained_on}))
        .collect();
    serde_json::to_string(&rows).expect("rows serialise")
}

#[pymodule]
fn _scores(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("ScoresError", m.py().get_type::<ScoresError>())?;
    m.add_class::<PyShape>()?;
    m.add_class::<PyModel>()?;
    m.add_class::<PyComposition>()?;
    m.add_function(wrap_pyfunction!(compose, m)?)?;
    m.add_function(wrap_pyfunction!(compose_files, m)?)?;
    m.add_function(wrap_pyfunction!(import_dataset, m)?)?;
    m.add_function(wrap_pyfunction!(load_dataset, m)?)?;
    m.add_function(wrap_pyfunction!(shipped_models_json, m)?)?;
    m.add_function(wrap_pyfunction!(structmerge_trial, m)?)?;
    m.add_function(wrap_pyfunction!(merge_error, m)?)?;
    Ok(())
}
