use super::render::{folder_of, ColorArg};
use scores::io::export::{ensure_not_input, export_shape_as, ExportOptions, Format};
use scores::io::load_shape;
use scores::io::staged::check_new_file;
use scores::render::{part_colors, ColorBy};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// A shape JSON file.
    shape: PathBuf,
    /// Output file: .obj (+ .mtl beside it), .ply or .glb (or any name with --format); its
    /// folder is created.
    #[arg(short, long)]
    out: PathBuf,
    /// The format, instead of the one the extension names; a .json output needs `structurenet`.
    #[arg(long, value_enum)]
    format: Option<FormatArg>,
    /// Export boxes even where parts have meshes.
    #[arg(long)]
    boxes: bool,
    /// How to colour parts (MTL, PLY vertex colours, glTF materials).
    #[arg(long, value_enum, default_value_t = ColorArg::Part)]
    color_by: ColorArg,
    /// Source shape ids in colour order for --color-by provenance (comma separated).
    #[arg(long, value_delimiter = ',')]
    sources: Vec<String>,
    /// OBJ: do not write the .mtl file of part colours.
    #[arg(long)]
    no_mtl: bool,
    /// PLY: write ASCII instead of binary.
    #[arg(long)]
    ascii: bool,
    /// Replace existing output files.
    #[arg(long)]
    force: bool,
}

/// The formats `--format` names.
#[derive(Clone, Copy, clap::ValueEnum)]
pub enum FormatArg {
    /// Wavefront OBJ (+ MTL).
    Obj,
    /// Stanford PLY.
    Ply,
    /// Binary glTF 2.0.
    Glb,
    /// StructureNet's hierarchy JSON (boxes and hierarchy, no meshes).
    Structurenet,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let format = match args.format {
        None => Format::from_path(&args.out)?,
        Some(FormatArg::Obj) => Format::Obj,
        Some(FormatArg::Ply) => Format::Ply,
        Some(FormatArg::Glb) => Format::Glb,
        Some(FormatArg::Structurenet) => Format::StructureNet,
    };
    let mut outputs = vec![args.out.clone()];
    if format == Format::Obj && !args.no_mtl {
        outputs.push(args.out.with_extension("mtl"));
    }
    for out in &outputs {
        ensure_not_input(out, std::slice::from_ref(&args.shape))?;
    }
    for out in &outputs {
        check_new_file(out, args.force, &[&args.shape])?;
    }
    let shape = load_shape(&args.shape)?;
    let by = match args.color_by {
        ColorArg::Part => ColorBy::Part,
        ColorArg::Provenance => ColorBy::Provenance {
            sources: args.sources.clone(),
        },
    };
    let opts = ExportOptions {
        use_meshes: !args.boxes,
        colors: part_colors(&shape, &by),
        mtl: !args.no_mtl,
        ply_ascii: args.ascii,
    };
    let folder = folder_of(&args.shape);
    let report = export_shape_as(&shape, Some(&folder), &args.out, format, &opts)?;
    let files: Vec<String> = report.files.iter().map(|f| f.display().to_string()).collect();
    println!(
        "wrote {}: {} part instances ({} from meshes), {} vertices, {} triangles",
        files.join(" and "),
        report.instances,
        report.from_meshes,
        report.vertices,
        report.triangles
    );
    Ok(())
}
