//! Loss-curve pictures: each term against the epoch on a log axis, with title, axis labels
//! and a legend (the CSV log beside the picture has the numbers). Colours: total black,
//! boxes red (vermillion), symmetry parameters green, node types blue, commitment magenta
//! (reddish purple), mean VQ error orange, clean-vs-noisy hinge sky blue.

use std::path::Path;

use super::run::LogRow;
use crate::error::Result;
use crate::io::export::Rgb;
use crate::plot::{LineChart, Series, BLACK, BLUE, GREEN, ORANGE, PURPLE, SKY_BLUE, VERMILLION};

/// Legend name, colour and value of one loss term.
type Term = (&'static str, Rgb, fn(&LogRow) -> f64);

pub fn loss_curves(path: &Path, rows: &[&LogRow]) -> Result<()> {
    let terms: [Term; 7] = [
        ("total", BLACK, |r| r.loss),
        ("boxes", VERMILLION, |r| r.boxes),
        ("symmetry", GREEN, |r| r.syms),
        ("node types", BLUE, |r| r.types),
        ("commitment", PURPLE, |r| r.commit),
        ("VQ error", ORANGE, |r| r.vq),
        ("clean/noisy hinge", SKY_BLUE, |r| r.contrast),
    ];
    let series = terms
        .into_iter()
        .map(|(name, color, term)| {
            let points = rows.iter().map(|r| ((r.epoch + 1) as f64, term(r))).collect();
            Series::new(name, points).color(color)
        })
        .collect();
    let title = match rows.first() {
        Some(r) => format!(
            "Training losses, stage {} ({})",
            r.stage.index() + 1,
            r.stage.name()
        ),
        None => "Training losses".into(),
    };
    LineChart {
        title,
        x_label: "epoch".into(),
        y_label: "loss (log scale)".into(),
        log_y: true,
        series,
        ..Default::default()
    }
    .save_png(path)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::train::Stage;

    #[test]
    fn loss_curves_write_a_labelled_picture() {
        let rows: Vec<LogRow> = (0..30)
            .map(|e| {
                let t = 1.0 / (e + 1) as f64;
                LogRow {
                    stage: Stage::Vqvae,
                    epoch: e,
                    step: e as u64 * 10,
                    loss: 4.0 * t,
                    boxes: 2.0 * t,
                    syms: t,
                    types: 0.5 * t,
                    commit: 0.0,
                    vq: 0.1 * t.sqrt(),
                    contrast: 0.3 * t,
                    codes_used: 10,
                    perplexity: 5.0,
                    seconds: 1.0,
                    nodes_per_second: 100.0,
                }
            })
            .collect();
        let refs: Vec<&LogRow> = rows.iter().collect();
        let tmp = tempfile::tempdir().unwrap();
        let path = tmp.path().join("loss_vqvae.png");
        loss_curves(&path, &refs).unwrap();
        let img = image_of(&path);
        assert_eq!((img.width, img.height), crate::plot::DEFAULT_SIZE);
        let count = |c: [u8; 3]| img.pixels.chunks(3).filter(|p| *p == c).count();
        // Terms keep their colours; the all-zero commitment term has no line.
        for c in [VERMILLION, GREEN, BLUE, ORANGE] {
            assert!(count(c) > 100, "{c:?}");
        }
        assert!(count(PURPLE) < 100, "only its legend sample");
        // Title text in the top strip.
        let dark = (0..40)
            .flat_map(|y| (250..550).map(move |x| (x, y)))
            .filter(|&(x, y)| img.get(x, y).iter().all(|&c| c < 100))
            .count();
        assert!(dark > 100);
    }

    fn image_of(path: &Path) -> crate::render::RgbImage {
        let file = std::fs::File::open(path).unwrap();
        let mut dec = png::Decoder::new(std::io::BufReader::new(file))
            .read_info()
            .unwrap();
        let mut pixels = vec![0; dec.output_buffer_size().unwrap()];
        let info = dec.next_frame(&mut pixels).unwrap();
        pixels.truncate(info.buffer_size());
        crate::render::RgbImage {
            width: info.width,
            height: info.height,
            pixels,
        }
    }
}
