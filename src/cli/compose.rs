use crate::cli::spec::{parse_offset, parse_rotation, parse_source};
use crate::cli::ModelArg;
use scores::compose::optimize::ComposeOptions;
use scores::jobs::compose::{run as run_job, ComposeJob};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    model: ModelArg,
    /// A source: SHAPE.json[:i,j,k] (part indices; all parts when omitted). Repeat for each source.
    #[arg(long = "source", required = true)]
    sources: Vec<String>,
    /// Extra offset of a source after centroid alignment: NAME=dx,dy,dz (sources are a, b, c...).
    #[arg(long = "offset")]
    offsets: Vec<String>,
    /// Rotation of a source about its centroid: NAME=AXIS:DEGREES, e.g. b=y:90. Repeatable.
    #[arg(long = "rotate")]
    rotations: Vec<String>,
    /// Turn each source without --rotate about the up axis (y) by the multiple of 90 degrees in
    /// which the model finds it most plausible (for datasets that face another way than the
    /// model's training data, such as PSB).
    #[arg(long)]
    auto_orient: bool,
    /// Re-synthesis threshold (1 = exact composition: never add or remove parts).
    #[arg(long, default_value_t = 0.7)]
    eta: f64,
    /// Most iterations.
    #[arg(long, default_value_t = 20)]
    iterations: usize,
    /// Candidate regroupings per hierarchy-inference round (M).
    #[arg(long, default_value_t = 10)]
    candidates: usize,
    /// Hierarchy-inference rounds per iteration (N).
    #[arg(long, default_value_t = 10)]
    rounds: usize,
    /// Let adjustments leave more boxes floating (the paper's acceptance rule: energy only).
    #[arg(long)]
    no_contact_guard: bool,
    /// No symmetry completion or duplicate removal (parts change only through the generative
    /// decoder, when --synthesis-candidates is above 0).
    #[arg(long)]
    no_structural_edits: bool,
    /// Also look for structural edits after every adjustment, not only on the input as placed.
    #[arg(long)]
    edits_after_adjustment: bool,
    /// Substructures the generative decoder (the paper's f_gen) tries to re-synthesise per
    /// iteration, largest eta first (0: none).
    #[arg(long, default_value_t = ComposeOptions::default().synthesis_candidates)]
    synthesis_candidates: usize,
    /// Keep the initial hierarchy (no hierarchy inference).
    #[arg(long)]
    no_resample: bool,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Output folder.
    #[arg(short, long)]
    out: PathBuf,
    /// Replace the results of an earlier run in the output folder.
    #[arg(long)]
    force: bool,
    /// Allow sources none of which is of the model's category.
    #[arg(long)]
    any_category: bool,
    /// Scale every source so its bounding diagonal has this length (e.g. 1.5 for PSB parts
    /// with the GRASS-trained chair model).
    #[arg(long)]
    scale_to: Option<f64>,
    /// Dataset folder (index.json + shapes with part meshes, e.g. an imported PSB) whose parts
    /// fill synthesised boxes; the sources' own parts when omitted.
    #[arg(long)]
    parts_db: Option<PathBuf>,
    /// Keep parts where their boxes put them (no least-squares docking of adjacent parts).
    #[arg(long)]
    no_docking: bool,
    /// Leave the sources where they were placed (no attachment at their seams).
    #[arg(long)]
    no_attach: bool,
    /// Skip before_after.png and log.png (most of a short job's time; for batch use).
    #[arg(long)]
    no_pictures: bool,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    if !(args.eta.is_finite() && args.eta >= 0.0) {
        anyhow::bail!("--eta must be a number >= 0, got {}", args.eta);
    }
    let sources = args
        .sources
        .iter()
        .map(|s| parse_source(s))
        .collect::<Result<Vec<_>, _>>()?;
    let offsets = args
        .offsets
        .iter()
        .map(|s| parse_offset(s, sources.len()))
        .collect::<Result<Vec<_>, _>>()?;
    let rotations = args
        .rotations
        .iter()
        .map(|s| parse_rotation(s, sources.len()))
        .collect::<Result<Vec<_>, _>>()?;
    let mut options = ComposeOptions {
        iterations: args.iterations,
        eta_threshold: args.eta,
        resample: !args.no_resample,
        keep_contact: !args.no_contact_guard,
        structural_edits: !args.no_structural_edits,
        edits_after_adjustment: args.edits_after_adjustment,
        synthesis_candidates: args.synthesis_candidates,
        seed: args.seed,
        attach: !args.no_attach,
        ..Default::default()
    };
    options.resample_options.candidates = args.candidates;
    options.resample_options.rounds = args.rounds;
    let job = ComposeJob {
        model_dir: args.model.dir,
        sources,
        offsets,
        options,
        out_dir: args.out.clone(),
        overwrite: args.force,
        any_category: args.any_category,
        scale_to: args.scale_to,
        parts_db: args.parts_db,
        docking: !args.no_docking,
        rotations,
        auto_orient: args.auto_orient,
        pictures: !args.no_pictures,
        extra_files: vec![],
    };
    let (_, report) = run_job(&job).map_err(crate::cli::job_error)?;
    println!(
        "composed {} parts from {} into {} parts in {} iterations ({:.2} s; energy {:.4} -> {:.4})",
        report.input_parts,
        report.sources.join(" + "),
        report.output_parts,
        report.iterations,
        report.seconds,
        report.initial_energy,
        report.final_energy
    );
    for n in &report.notes {
        println!("  note: {n}");
    }
    for a in &report.added {
        println!("  added part {} (synthesized)", a.index);
    }
    for r in &report.removed {
        println!(
            "  removed part {} of {}",
            r.source_part.map(|p| p.to_string()).unwrap_or("?".into()),
            r.source.as_deref().unwrap_or("?")
        );
    }
    if let Some(r) = &report.retrieval {
        for p in &r.retrieved {
            println!(
                "  part {} filled with part {} of {} (distance {:.3})",
                p.index, p.db_part, p.db_shape, p.distance
            );
        }
        for p in &r.boxes_only {
            println!("  part {} stays a box: {}", p.index, p.reason);
        }
    }
    if let Some(d) = &report.docking {
        println!(
            "  docking: {} adjacent pairs, gap max {:.2}% -> {:.2}%, mean {:.2}% -> {:.2}% of the diagonal",
            d.pairs.len(),
            d.gap_before_max_pct,
            d.gap_after_max_pct,
            d.gap_before_mean_pct,
            d.gap_after_mean_pct
        );
    }
    println!("wrote {}", args.out.display());
    Ok(())
}
