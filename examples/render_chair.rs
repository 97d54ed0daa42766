//! Renders the synthetic sample chair: `cargo run --release --example render_chair -- out.png`.
//! Draws the 3/4, front, side and top views side by side, coloured by part, and checks that
//! the chair shows.

use scores::render::{render_shape, sample_chair, save_png, RenderOptions, View};

fn main() -> anyhow::Result<()> {
    let out = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "sample_chair.png".into());
    let views: usize = std::env::args().nth(2).map_or(Ok(4), |v| v.parse())?;
    let opts = RenderOptions {
        panel_width: 400,
        panel_height: 400,
        views: View::standard(views),
        captions: true,
        ..Default::default()
    };
    let img = render_shape(&sample_chair(), None, &opts)?;
    // The chair covers a good part of every panel: count pixels unlike the background corner.
    let background = &img.pixels[..3];
    let drawn = img.pixels.chunks(3).filter(|p| p != &background).count();
    let share = drawn as f64 / (img.width * img.height) as f64;
    anyhow::ensure!(
        share > 0.05,
        "only {:.1}% of the picture shows the chair",
        share * 100.0
    );
    save_png(&img, out.as_ref())?;
    println!("wrote {out} ({}x{})", img.width, img.height);
    Ok(())
}
