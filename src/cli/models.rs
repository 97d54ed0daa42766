//! `scores models`: the models shipped inside the binary.

use scores::model::shipped::SHIPPED;

#[derive(clap::Args)]
pub struct Args {
    /// Print JSON instead of text.
    #[arg(long)]
    json: bool,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let mut rows = Vec::new();
    for m in SHIPPED {
        let eval: serde_json::Value = serde_json::from_str(m.eval)?;
        rows.push(serde_json::json!({
            "name": m.name,
            "category": m.category,
            "trained_on": m.trained_on,
            "test_shapes": eval["shapes"],
            "auc_root": eval["auc_root"],
            "box_error": eval["box_error_snapped"],
            "denoise_error_after": eval["denoise_error_after"],
        }));
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&rows)?);
        return Ok(());
    }
    println!("shipped models (use with --model NAME; a model folder works too):");
    for r in &rows {
        let num = |k: &str| r[k].as_f64().map_or("-".to_string(), |v| format!("{v:.4}"));
        println!(
            "  {:<16} {:<8} test: {} shapes, prior AUC {}, box error {}, denoised {}",
            r["name"].as_str().unwrap_or_default(),
            r["category"].as_str().unwrap_or_default(),
            r["test_shapes"],
            num("auc_root"),
            num("box_error"),
            num("denoise_error_after"),
        );
        println!(
            "  {:<16} trained on {}",
            "",
            r["trained_on"].as_str().unwrap_or_default()
        );
    }
    Ok(())
}
