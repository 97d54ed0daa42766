use scores::io::load_any_shape;
use scores::structure::Summary;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// A shape file: our JSON, StructureNet JSON, glTF, OBJ or PLY (docs/format.md).
    file: PathBuf,
    /// Print JSON (with every box's 12 parameters) instead of text.
    #[arg(long)]
    json: bool,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let shape = load_any_shape(&args.file)?;
    let summary = Summary::of(&shape);
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        print!("{}", summary.to_text());
    }
    Ok(())
}
