use scores::io::{self, ImportOptions};
use std::path::PathBuf;

#[derive(Clone, Copy, clap::ValueEnum)]
enum Kind {
    /// GRASS chairs: a folder with box_data.mat, op_data.mat, sym_data.mat.
    Grass,
    /// Princeton Segmentation Benchmark: a folder with off/ and seg/.
    Psb,
    /// Segmented OBJ meshes (one group or object per part): a file or a folder of them.
    Obj,
    /// ShapeAssembly programs: a folder with chair/, table/, storage/ and splits/.
    Shapeassembly,
    /// StructureNet hierarchy JSON: a folder such as chair_hier/ (train/val/test.txt) or one file.
    Structurenet,
    /// PartNet v0: a folder of <anno_id>/ folders with result_after_merging.json and objs/.
    Partnet,
    /// glTF 2.0 (.glb, or .gltf with its buffers), one part per mesh node: a file or a folder.
    Glb,
    /// PLY meshes, one part per face or vertex label (else per vertex colour): a file or a folder.
    Ply,
}

#[derive(clap::Args)]
pub struct Args {
    #[arg(value_enum)]
    kind: Kind,
    /// The dataset file or folder.
    input: PathBuf,
    /// Output dataset folder.
    #[arg(short, long)]
    out: PathBuf,
    /// Seed of the deterministic train/test split.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Share of shapes in the test split.
    #[arg(long, default_value_t = 0.2)]
    test_fraction: f64,
    /// Which human segmentation to use (PSB `N_K.seg`).
    #[arg(long)]
    segmentation: Option<usize>,
    /// Only this category (or the category to label shapes with).
    #[arg(long)]
    category: Option<String>,
    /// PartNet: folder of the official <Category>.{train,val,test}.json split lists (default:
    /// train_val_test_split/ or stats/train_val_test_split/ inside the input, if there).
    #[arg(long)]
    splits: Option<PathBuf>,
    /// Replace a dataset already in the output folder.
    #[arg(long)]
    force: bool,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    if !(0.0..=1.0).contains(&args.test_fraction) {
        anyhow::bail!(
            "--test-fraction must be between 0 and 1, got {}",
            args.test_fraction
        );
    }
    if args.splits.is_some() && !matches!(args.kind, Kind::Partnet) {
        anyhow::bail!("--splits is for `import partnet` only");
    }
    let opts = ImportOptions {
        seed: args.seed,
        test_fraction: args.test_fraction,
        overwrite: args.force,
        segmentation: args.segmentation,
        category: args.category,
    };
    let start = std::time::Instant::now();
    let report = match args.kind {
        Kind::Grass => io::grass::import(&args.input, &args.out, &opts)?,
        Kind::Psb => io::psb::import(&args.input, &args.out, &opts)?,
        Kind::Obj => io::obj::import(&args.input, &args.out, &opts)?,
        Kind::Shapeassembly => io::shapeassembly::import(&args.input, &args.out, &opts)?,
        Kind::Structurenet => io::structurenet::import(&args.input, &args.out, &opts)?,
        Kind::Partnet => {
            io::partnet::import_with_splits(&args.input, &args.out, &opts, args.splits.as_deref())?
        }
        Kind::Glb => io::glb::import(&args.input, &args.out, &opts)?,
        Kind::Ply => io::ply::import(&args.input, &args.out, &opts)?,
    };
    for note in &report.notes {
        println!("{note}");
    }
    let idx = &report.index;
    for ((category, split), n) in idx.counts() {
        println!(
            "{:<12} {:<6} {n}",
            category.as_deref().unwrap_or("-"),
            format!("{split:?}").to_lowercase()
        );
    }
    println!(
        "imported {} shapes, skipped {}, into {} in {:.2} s",
        idx.shapes.len(),
        idx.skipped.len(),
        args.out.display(),
        start.elapsed().as_secs_f64()
    );
    Ok(())
}
