//! Loss-curve pictures. Drawn without any text, so no font or system library is needed:
//! log10 of each term against the epoch, with a light grid at every power of ten (the CSV
//! log beside the picture has the numbers). Colours: total black, boxes red, symmetry
//! parameters green, node types blue, commitment magenta, mean VQ error orange, clean-vs-noisy hinge cyan.

use plotters::prelude::*;
use std::path::Path;

use super::run::LogRow;
use crate::error::{Error, Result};

pub fn loss_curves(path: &Path, rows: &[&LogRow]) -> Result<()> {
    let err = |e: String| Error::invalid(path.display().to_string(), e);
    let series: Vec<(RGBColor, Vec<f64>)> = vec![
        (BLACK, rows.iter().map(|r| r.loss).collect()),
        (RED, rows.iter().map(|r| r.boxes).collect()),
        (RGBColor(0, 150, 0), rows.iter().map(|r| r.syms).collect()),
        (BLUE, rows.iter().map(|r| r.types).collect()),
        (MAGENTA, rows.iter().map(|r| r.commit).collect()),
        (RGBColor(230, 140, 0), rows.iter().map(|r| r.vq).collect()),
        (CYAN, rows.iter().map(|r| r.contrast).collect()),
    ];
    let logs: Vec<(RGBColor, Vec<(f64, f64)>)> = series
        .into_iter()
        .map(|(c, v)| {
            let pts = v
                .iter()
                .enumerate()
                .filter(|(_, y)| y.is_finite() && **y > 0.0)
                .map(|(i, y)| ((i + 1) as f64, y.log10()))
                .collect();
            (c, pts)
        })
        .filter(|(_, p): &(RGBColor, Vec<(f64, f64)>)| p.len() >= 2)
        .collect();
    let ys = logs.iter().flat_map(|(_, p)| p.iter().map(|q| q.1));
    let lo = ys.clone().fold(f64::INFINITY, f64::min).floor();
    let hi = ys.fold(f64::NEG_INFINITY, f64::max).ceil().max(lo + 1.0);
    if !lo.is_finite() {
        return Ok(());
    }
    let n = rows.len() as f64;
    let root = BitMapBackend::new(path, (640, 400)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    let mut chart = ChartBuilder::on(&root)
        .margin(20)
        .build_cartesian_2d(1.0..n.max(2.0), lo..hi)
        .map_err(|e| err(e.to_string()))?;
    let grey = RGBColor(220, 220, 220);
    let mut y = lo;
    while y <= hi {
        chart
            .draw_series(LineSeries::new(vec![(1.0, y), (n.max(2.0), y)], grey))
            .map_err(|e| err(e.to_string()))?;
        y += 1.0;
    }
    chart
        .draw_series(LineSeries::new(vec![(1.0, lo), (1.0, hi)], BLACK))
        .map_err(|e| err(e.to_string()))?;
    chart
        .draw_series(LineSeries::new(vec![(1.0, lo), (n.max(2.0), lo)], BLACK))
        .map_err(|e| err(e.to_string()))?;
    for (c, pts) in logs {
        chart
            .draw_series(LineSeries::new(pts, c.stroke_width(2)))
            .map_err(|e| err(e.to_string()))?;
    }
    root.present().map_err(|e| err(e.to_string()))?;
    Ok(())
}
