use scores::io::load_shape;
use scores::structure::Summary;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// A shape JSON file.
    file: PathBuf,
    /// Print JSON (with every box's 12 parameters) instead of text.
    #[arg(long)]
    json: bool,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let shape = load_shape(&args.file)?;
    let summary = Summary::of(&shape);
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        print!("{}", summary.to_text());
    }
    Ok(())
}
