//! `scores serve`: the interactive tool, a local web page for composing parts of two shapes.

use crate::cli::ModelArg;
use anyhow::Context;
use scores::io::DatasetIndex;
use scores::model::Model;
use scores::server::{serve, State};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// Dataset folder (index.json) whose shapes the page offers.
    #[arg(long)]
    data: PathBuf,
    #[command(flatten)]
    model: ModelArg,
    /// Split offered: test, train or all.
    #[arg(long, default_value = "test")]
    split: String,
    /// Most shapes offered.
    #[arg(long, default_value_t = 200)]
    shapes: usize,
    /// Address to listen on (only this machine by default).
    #[arg(long, default_value = "127.0.0.1:8080")]
    addr: String,
    /// Turn source B about the up axis to the model's most plausible quarter turn whenever a
    /// shape is picked: on or off. Default: on for datasets whose shapes face every which way
    /// (PSB), off for those that face one way (GRASS, PartNet).
    #[arg(long, value_parser = ["on", "off"])]
    auto_orient: Option<String>,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let model = Model::open(&args.model.dir)
        .with_context(|| format!("loading the model {}", args.model.dir.display()))?;
    let index = DatasetIndex::load(&args.data).with_context(|| format!("loading {}", args.data.display()))?;
    let split = super::split_arg(&args.split)?;
    // Each shape with its file's folder, so that pictures show the part meshes it has.
    let (mut shapes, mut folders) = (Vec::new(), Vec::new());
    for entry in index.entries(split) {
        if shapes.len() >= args.shapes {
            break;
        }
        let path = args.data.join(&entry.file);
        let shape = scores::io::load_shape(&path)?;
        if shape.parts.len() >= 2 && shape.hierarchy.is_some() {
            shapes.push(shape);
            folders.push(path.parent().map(std::path::PathBuf::from));
        }
    }
    let n = shapes.len();
    let auto_orient = match args.auto_orient.as_deref() {
        Some(v) => v == "on",
        None => index.kind == "psb",
    };
    let state = State::with_folders(model, shapes, folders)?.with_auto_orient(auto_orient);
    println!(
        "serving {n} shapes on http://{} (auto-orient {}; Ctrl-C to stop)",
        args.addr,
        if auto_orient { "on" } else { "off" }
    );
    serve(state, &args.addr)?;
    Ok(())
}
