//! The whole composition job as one call: load sources and model, assemble, optimise, move the
//! real part geometry, and write every result file (what `scores compose` runs).

use crate::compose::compose_assembly;
use crate::compose::init::{assemble, Source};
use crate::compose::optimize::{Change, ComposeOptions, Composition};
use crate::compose::resample::{energy, NodeScorer};
use crate::error::{write_file, Error, Result};
use crate::geom::Vec3;
use crate::io::export::{export_shape, ExportOptions};
use crate::io::staged::{ReplaceRule, StagedDir};
use crate::io::{load_shape, save_shape};
use crate::model::Model;
use crate::plot::{LineChart, Series};
use crate::render::{part_colors, render_items, save_png, ColorBy, RenderItem, RenderOptions, View};
use crate::structure::Shape;
use crate::transfer::docking::source_contact_filter;
use crate::transfer::retrieval::{context_codes, ContextCode, DatabaseOptions};
use crate::transfer::{
    dock_mesh_files, retrieve_meshes, transfer_meshes, DockingOptions, DockingReport, PartDatabase,
    RetrievalOptions, RetrievalReport, SourceGeometry, TransferReport,
};
use nalgebra::Matrix3;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// What a composition folder of an older release (without the completion marker) may hold:
/// such a folder can still be replaced with `--force`.
const LEGACY_ENTRIES: &[&str] = &[
    "input.json",
    "composed.json",
    "composed.glb",
    "composed.obj",
    "composed.mtl",
    "before_after.png",
    "log.csv",
    "log.png",
    "report.json",
    "input",
    "meshes",
    "retrieved",
    "scan_boxes.json",
];

/// Files a composition writes into its output folder.
pub const OUTPUT_FILES: &[&str] = &[
    "input.json",
    "composed.json",
    "composed.glb",
    "composed.obj",
    "composed.mtl",
    "before_after.png",
    "log.csv",
    "log.png",
    "report.json",
];

/// `path[:i,j,k]`: a shape file and the parts to take (all when no list is given).
#[derive(Debug, Clone, PartialEq)]
pub struct SourceSpec {
    /// Shape file; its part mesh paths are relative to its folder.
    pub path: PathBuf,
    /// Indices into the shape's parts; `None`: all parts.
    pub parts: Option<Vec<usize>>,
}

/// Everything one composition needs: sources, model, options and result folder ([`run`]).
#[derive(Debug, Clone)]
pub struct ComposeJob {
    /// Folder of the trained model; never written to.
    pub model_dir: PathBuf,
    /// Shapes to compose, in order (named a, b, ... in messages); at least one.
    pub sources: Vec<SourceSpec>,
    /// Extra offset per source (index into `sources`).
    pub offsets: Vec<(usize, Vec3)>,
    /// Composition settings, validated before anything is loaded.
    pub options: ComposeOptions,
    /// Result folder ([`OUTPUT_FILES`]): written as a staging sibling, renamed at the end.
    pub out_dir: PathBuf,
    /// Replace results of an earlier run in `out_dir`.
    pub overwrite: bool,
    /// Allow sources none of which is of the model's category.
    pub any_category: bool,
    /// Scale each source uniformly so its bounding diagonal has this length (datasets differ
    /// in units: GRASS chairs are about 1.5 across, PSB chairs about 2).
    pub scale_to: Option<f64>,
    /// Dataset folder whose part meshes fill synthesised boxes (the sources when `None`).
    pub parts_db: Option<PathBuf>,
    /// Close small gaps between adjacent parts by least squares after the meshes are placed.
    pub docking: bool,
    /// Rotation of a source about its centroid (index into `sources`), before the offset.
    pub rotations: Vec<(usize, Matrix3<f64>)>,
    /// Turn every source without a rotation of its own about the up axis (y) by the multiple of
    /// 90 degrees in which the model finds it most plausible (datasets differ in which way
    /// their shapes face; the prior was trained facing one way).
    pub auto_orient: bool,
    /// Draw `before_after.png` and `log.png` (off for batch use: they are most of a short
    /// job's time).
    pub pictures: bool,
    /// Further files (name relative to the output folder, content) written with the results,
    /// e.g. the boxes `complete` fitted to a scan.
    pub extra_files: Vec<(String, Vec<u8>)>,
}

use crate::geom::obb::MAX_COORDINATE;

/// The files a composition must never write over: its sources, their meshes, the model and
/// the parts database.
fn protected_inputs(job: &ComposeJob) -> Vec<PathBuf> {
    let mut paths = vec![job.model_dir.clone()];
    paths.extend(job.parts_db.clone());
    for s in &job.sources {
        paths.push(s.path.clone());
        if let (Ok(shape), Some(folder)) = (load_shape(&s.path), s.path.parent()) {
            paths.extend(
                shape
                    .parts
                    .iter()
                    .filter_map(|p| p.mesh.as_ref())
                    .map(|m| folder.join(m)),
            );
        }
    }
    paths
}

fn check_job(job: &ComposeJob) -> Result<()> {
    if job.sources.is_empty() {
        return Err(Error::invalid("composition", "needs at least one source"));
    }
    for (i, v) in &job.offsets {
        if !v.iter().all(|x| x.is_finite() && x.abs() <= MAX_COORDINATE) {
            return Err(Error::invalid(
                format!("offset of source {}", source_name(*i)),
                format!("coordinates must be finite and at most {MAX_COORDINATE:e} in size"),
            ));
        }
    }
    if let Some(d) = job.scale_to {
        if !(d.is_finite() && d > 0.0 && d <= MAX_COORDINATE) {
            return Err(Error::invalid(
                "scale_to",
                format!("must be a positive number of at most {MAX_COORDINATE:e}, got {d}"),
            ));
        }
    }
    job.options.validate()
}

/// Whether the sources suit the model's category: a source without a category (none, or
/// `unknown`, as OBJ imports have) composes with any model, and so does a set of sources one
/// of which is of the model's category; otherwise (every known category differs) the job is
/// refused unless [`ComposeJob::any_category`]. Returns notes for the report.
fn check_categories(job: &ComposeJob, model: &Model, shapes: &[Shape]) -> Result<Vec<String>> {
    let Some(cat) = &model.config.category else {
        return Ok(Vec::new());
    };
    fn known(s: &Shape) -> Option<&str> {
        s.category.as_deref().filter(|c| !c.is_empty() && *c != "unknown")
    }
    let matching = shapes.iter().any(|s| known(s) == Some(cat.as_str()));
    let unknown: Vec<&str> = shapes
        .iter()
        .filter(|s| known(s).is_none())
        .map(|s| s.id.as_str())
        .collect();
    let others: Vec<&str> = shapes.iter().filter_map(known).filter(|c| c != cat).collect();
    if !matching && !others.is_empty() && !job.any_category {
        let mut others = others;
        others.sort_unstable();
        others.dedup();
        return Err(Error::invalid(
            job.model_dir.display().to_string(),
            format!(
                "the model was trained on {cat} shapes but the sources are {} shapes; \
                 use a {} model or allow any_category",
                others.join(" and "),
                others[0]
            ),
        ));
    }
    Ok(unknown
        .iter()
        .map(|id| format!("source {id} has no category: composed with the {cat} model as it is"))
        .collect())
}

/// `a`, `b`, ... as sources are named in messages (and on the command line).
fn source_name(i: usize) -> String {
    if i < 26 {
        ((b'a' + i as u8) as char).to_string()
    } else {
        format!("#{}", i + 1)
    }
}

/// A part the composition added or removed, and where it came from.
#[derive(Debug, Clone, Serialize)]
pub struct PartReport {
    /// Index into the composed shape's parts (added) or into the removed parts (removed).
    pub index: usize,
    /// Id of the source shape it came from; `None` for a synthesised part.
    pub source: Option<String>,
    /// Its index in that source shape; `None` for a synthesised part.
    pub source_part: Option<usize>,
}

/// `report.json`: what happened, for people and scripts.
#[derive(Debug, Clone, Serialize)]
pub struct ComposeReport {
    /// Ids of the source shapes in job order (`#<n>` appended to a repeated file's).
    pub sources: Vec<String>,
    /// Parts of the assembled input: the selected parts of every source.
    pub input_parts: usize,
    /// Parts of the composed shape.
    pub output_parts: usize,
    /// Parts synthesis added, by index in the composed shape.
    pub added: Vec<PartReport>,
    /// Parts of the input that synthesis removed.
    pub removed: Vec<PartReport>,
    /// Every kept re-synthesis or structural edit, in words (why parts were added or removed).
    pub changes: Vec<String>,
    /// The same changes as data, with their evidence.
    pub structural_changes: Vec<Change>,
    /// Remarks on the inputs (e.g. a source without a category composed with the model).
    pub notes: Vec<String>,
    /// Degrees each source was turned about the up axis by `auto_orient` (0 for the others).
    pub orientation_degrees: Vec<f64>,
    /// Prior energy of the assembled input (lower is more plausible).
    pub initial_energy: f64,
    /// Energy after the last iteration (the initial energy when none ran).
    pub final_energy: f64,
    /// Optimisation iterations run.
    pub iterations: usize,
    /// Wall time of the job in seconds, up to writing this report.
    pub seconds: f64,
    /// Seconds spent in hierarchy inference, over all iterations.
    pub seconds_hierarchy_inference: f64,
    /// Seconds spent in adjustment, over all iterations.
    pub seconds_adjustment: f64,
    /// How part meshes were carried over or retrieved; file paths name the final folder.
    pub meshes: TransferReport,
    /// How synthesised boxes were filled with database parts (when there were any).
    pub retrieval: Option<RetrievalReport>,
    /// Gaps between adjacent parts before and after docking (when enabled).
    pub docking: Option<DockingReport>,
    /// How the sources were attached at their seams (when they were).
    pub attachment: Option<crate::compose::attach::AttachReport>,
    /// One record per iteration (as in `log.csv`).
    pub log: Vec<crate::compose::optimize::IterationLog>,
}

/// The turn about the up axis (0, 90, 180 or 270 degrees) under which the model gives `shape`
/// (scaled by `scale`, with its own hierarchy) the lowest energy.
pub fn orient_by_prior(model: &Model, shape: &Shape, scale: f64) -> Result<(Matrix3<f64>, f64)> {
    let mut best: Option<(f64, Matrix3<f64>, f64)> = None;
    for k in 0..4 {
        let degrees = 90.0 * k as f64;
        let r = *nalgebra::Rotation3::from_axis_angle(&Vec3::y_axis(), degrees.to_radians()).matrix();
        let placed = assemble(&[Source {
            scale,
            rotation: r,
            ..Source::whole(shape)
        }])?
        .shape;
        let h = placed
            .hierarchy
            .as_ref()
            .expect("assembled shapes have a hierarchy");
        let e = energy(&model.node_errors(&placed.boxes(), std::slice::from_ref(h))?[0]);
        if best.as_ref().is_none_or(|b| e < b.0) {
            best = Some((e, r, degrees));
        }
    }
    let (_, r, degrees) = best.expect("four orientations tried");
    Ok((r, degrees))
}

/// Loads the model named by the job, then [`run_with_model`].
pub fn run(job: &ComposeJob) -> Result<(Composition, ComposeReport)> {
    check_job(job)?;
    let model = Model::open(&job.model_dir)?;
    run_with_model(job, &model)
}

/// Loads the sources, composes them with `model` (loaded once by the caller, e.g. a server or
/// a batch of jobs; `job.model_dir` names where it came from, for messages and so that it is
/// never written over), and writes every result file; returns the composition and its report.
pub fn run_with_model(job: &ComposeJob, model: &Model) -> Result<(Composition, ComposeReport)> {
    let start = std::time::Instant::now();
    check_job(job)?;
    let protected = protected_inputs(job);
    let protected: Vec<&Path> = protected.iter().map(PathBuf::as_path).collect();
    let stage = StagedDir::begin(
        &job.out_dir,
        "compose",
        job.overwrite,
        ReplaceRule {
            own_entries: LEGACY_ENTRIES,
        },
        &protected,
    )?;
    if let Some(db) = &job.parts_db {
        // A bad database folder fails before the (longer) composition runs.
        crate::io::dataset::DatasetIndex::load(db).map_err(|e| {
            Error::invalid(
                db.display().to_string(),
                format!("parts_db needs a dataset folder with index.json: {e}"),
            )
        })?;
    }
    let shapes: Vec<Shape> = job
        .sources
        .iter()
        .map(|s| load_shape(&s.path))
        .collect::<Result<_>>()?;
    // Two sources may be the same file: give each its own id so provenance stays unambiguous.
    let mut shapes = shapes;
    for i in 0..shapes.len() {
        if shapes[..i].iter().any(|s| s.id == shapes[i].id) {
            shapes[i].id = format!("{}#{}", shapes[i].id, i + 1);
        }
    }
    let notes = check_categories(job, model, &shapes)?;
    let scale_of = |shape: &Shape| job.scale_to.map_or(1.0, |d| d / shape.diagonal().max(1e-12));
    let mut rotations: Vec<Matrix3<f64>> = Vec::with_capacity(shapes.len());
    let mut orientation_degrees = Vec::with_capacity(shapes.len());
    for (i, shape) in shapes.iter().enumerate() {
        let given: Vec<&Matrix3<f64>> = job
            .rotations
            .iter()
            .filter(|(k, _)| *k == i)
            .map(|(_, r)| r)
            .collect();
        if !given.is_empty() {
            rotations.push(given.into_iter().fold(Matrix3::identity(), |acc, r| r * acc));
            orientation_degrees.push(0.0);
        } else if job.auto_orient {
            let (r, degrees) = orient_by_prior(model, shape, scale_of(shape))?;
            rotations.push(r);
            orientation_degrees.push(degrees);
        } else {
            rotations.push(Matrix3::identity());
            orientation_degrees.push(0.0);
        }
    }
    let sources: Vec<Source> = shapes
        .iter()
        .zip(&job.sources)
        .enumerate()
        .map(|(i, (shape, spec))| Source {
            shape,
            parts: spec.parts.clone(),
            offset: job.offsets.iter().filter(|(k, _)| *k == i).map(|(_, v)| *v).sum(),
            scale: scale_of(shape),
            rotation: rotations[i],
        })
        .collect();
    let assembly = assemble(&sources).map_err(|e| match e {
        Error::Invalid { context, message } => Error::invalid(
            context,
            format!("{message} (see {})", job.sources[0].path.display()),
        ),
        other => other,
    })?;
    let composition = compose_assembly(model, &assembly, &job.options)?;

    let dir = stage.path();
    let folders: Vec<Option<PathBuf>> = job
        .sources
        .iter()
        .map(|s| s.path.parent().map(Path::to_path_buf))
        .collect();
    let geometry: Vec<SourceGeometry> = shapes
        .iter()
        .zip(&folders)
        .zip(&rotations)
        .map(|((shape, folder), r)| SourceGeometry {
            shape,
            folder: folder.as_deref(),
            rotation: *r,
        })
        .collect();
    let mut result = composition.shape.clone();
    let mut meshes = transfer_meshes(&mut result, &geometry, dir)?;
    let (retrieval, docking) = fill_and_dock(job, dir, model, &mut result, &geometry, &mut meshes)?;
    let mut input = assembly.shape.clone();
    transfer_meshes(&mut input, &geometry, &dir.join("input"))?;
    for p in input.parts.iter_mut() {
        if let Some(m) = &mut p.mesh {
            *m = format!("input/{m}");
        }
    }
    save_shape(&input, dir.join("input.json"))?;
    save_shape(&result, dir.join("composed.json"))?;

    let source_ids: Vec<String> = shapes.iter().map(|s| s.id.clone()).collect();
    let by = ColorBy::Provenance {
        sources: source_ids.clone(),
    };
    let colors = part_colors(&result, &by);
    // Exports and pictures are independent: drawn side by side.
    let exports = || -> Result<()> {
        for ext in ["glb", "obj"] {
            let opts = ExportOptions {
                colors: colors.clone(),
                ..Default::default()
            };
            export_shape(&result, Some(dir), &dir.join(format!("composed.{ext}")), &opts)?;
        }
        Ok(())
    };
    let pictures = || -> Result<()> {
        if job.pictures {
            save_before_after(&input, &result, dir, &by, colors.clone())?;
            save_energy_chart(&composition, &dir.join("log.png"))?;
        }
        Ok(())
    };
    let (exported, drawn) = rayon::join(exports, pictures);
    exported?;
    drawn?;
    let mut csv = String::from("iteration,energy_after_hierarchy,energy,candidates_scored,resynthesized,seconds_inference,seconds_adjustment\n");
    csv.push_str(&format!("-1,{e},{e},0,0,0,0\n", e = composition.initial_energy));
    for l in &composition.log {
        csv.push_str(&format!(
            "{},{},{},{},{},{:.6},{:.6}\n",
            l.iteration,
            l.energy_hierarchy,
            l.energy,
            l.candidates_scored,
            l.resynthesized_nodes,
            l.seconds_inference,
            l.seconds_adjustment
        ));
    }
    write_file(dir.join("log.csv"), csv.as_bytes())?;

    let part_report = |s: &Shape, i: usize| PartReport {
        index: i,
        source: s.parts[i].provenance.as_ref().map(|p| p.shape.clone()),
        source_part: s.parts[i].provenance.as_ref().map(|p| p.part),
    };
    let removed_shape = Shape::new("removed", composition.removed.clone(), None);
    let report = ComposeReport {
        sources: source_ids,
        input_parts: assembly.shape.parts.len(),
        output_parts: result.parts.len(),
        added: composition
            .added
            .iter()
            .map(|&i| part_report(&result, i))
            .collect(),
        removed: (0..removed_shape.parts.len())
            .map(|i| part_report(&removed_shape, i))
            .collect(),
        changes: composition.changes.iter().map(ToString::to_string).collect(),
        structural_changes: composition.changes.clone(),
        notes,
        orientation_degrees,
        initial_energy: composition.initial_energy,
        final_energy: composition
            .log
            .last()
            .map(|l| l.energy)
            .unwrap_or(composition.initial_energy),
        iterations: composition.log.len(),
        seconds: start.elapsed().as_secs_f64(),
        seconds_hierarchy_inference: composition.log.iter().map(|l| l.seconds_inference).sum(),
        seconds_adjustment: composition.log.iter().map(|l| l.seconds_adjustment).sum(),
        meshes,
        retrieval,
        docking,
        attachment: composition.attachment.clone(),
        log: composition.log.clone(),
    };
    // File paths in the report name the final folder, not the staging one.
    let mut report = report;
    for f in report.meshes.files.iter_mut() {
        if let Ok(rest) = f.strip_prefix(dir) {
            *f = job.out_dir.join(rest);
        }
    }
    write_file(
        dir.join("report.json"),
        serde_json::to_string_pretty(&report)
            .expect("report serialises")
            .as_bytes(),
    )?;
    for (name, bytes) in &job.extra_files {
        write_file(dir.join(name), bytes)?;
    }
    stage.commit()?;
    Ok((composition, report))
}

/// Fills synthesised boxes with retrieved database parts, then docks adjacent parts; meshes are
/// files under the output folder throughout.
fn fill_and_dock(
    job: &ComposeJob,
    dir: &Path,
    model: &Model,
    result: &mut Shape,
    geometry: &[SourceGeometry],
    meshes: &mut TransferReport,
) -> Result<(Option<RetrievalReport>, Option<DockingReport>)> {
    let synthesized = result
        .parts
        .iter()
        .any(|p| p.provenance.is_none() && p.mesh.is_none());
    let retrieval = if synthesized {
        let opts = DatabaseOptions {
            code: ContextCode::Outer,
            code_diagonal: Some(result.diagonal()),
        };
        let t = std::time::Instant::now();
        let db = match &job.parts_db {
            Some(d) => PartDatabase::load(d, Some(model), &opts)?,
            None => PartDatabase::from_shapes(geometry, "sources", Some(model), &opts)?,
        };
        let codes = context_codes(model, &[&*result], ContextCode::Outer, None).pop();
        let ropts = RetrievalOptions {
            any_category: job.any_category,
            ..Default::default()
        };
        let seconds_database = t.elapsed().as_secs_f64();
        let mut r = retrieve_meshes(result, &db, codes.as_deref(), &ropts, dir)?;
        r.seconds_database = seconds_database;
        meshes.transferred += r.retrieved.len();
        meshes.boxes_only = meshes.boxes_only.saturating_sub(r.retrieved.len());
        meshes.files.extend(r.retrieved.iter().map(|p| dir.join(&p.mesh)));
        Some(r)
    } else {
        None
    };
    let docking = if job.docking {
        let opts = DockingOptions::default();
        let before = result.clone();
        let keep = source_contact_filter(&before, geometry, opts.contact_tol);
        Some(dock_mesh_files(result, dir, &opts, &keep)?)
    } else {
        None
    };
    Ok((retrieval, docking))
}

fn save_before_after(
    input: &Shape,
    result: &Shape,
    dir: &Path,
    by: &ColorBy,
    colors: Vec<crate::io::export::Rgb>,
) -> Result<()> {
    let mut before = RenderItem::new(input, Some(dir));
    before.colors = Some(part_colors(input, by));
    before.caption = Some("input".into());
    let mut after = RenderItem::new(result, Some(dir));
    after.colors = Some(colors);
    after.caption = Some("composed".into());
    let ropts = RenderOptions {
        panel_width: 560,
        panel_height: 420,
        views: vec![View::ThreeQuarter, View::Front],
        captions: true,
        // 2x2 supersampling: the 3x3 default costs twice as much for edges few can tell apart.
        supersample: 2,
        ..Default::default()
    };
    save_png(
        &render_items(&[before, after], &ropts)?,
        &dir.join("before_after.png"),
    )?;

    Ok(())
}

fn save_energy_chart(composition: &Composition, path: &Path) -> Result<()> {
    let mut chart = LineChart::new("Composition energy (total VQ error)");
    chart.x_label = "iteration (0 = input)".into();
    chart.y_label = "energy".into();
    let after_adjust = std::iter::once((0.0, composition.initial_energy))
        .chain(
            composition
                .log
                .iter()
                .map(|l| ((l.iteration + 1) as f64, l.energy)),
        )
        .collect();
    let after_hierarchy = composition
        .log
        .iter()
        .map(|l| ((l.iteration + 1) as f64, l.energy_hierarchy))
        .collect();
    chart.series = vec![
        Series::new("after adjustment", after_adjust),
        Series::new("after hierarchy inference", after_hierarchy).dashed(),
    ];
    chart.save_png(path)
}
