//! Training curves of an ELAST model as one PNG, drawn from its recorded
//! training report (`metrics.json`) by plotters' bitmap backend with a font
//! compiled in (no system fonts needed).

use std::path::Path;
use std::sync::Once;

use plotters::prelude::*;
use plotters::style::FontStyle;

use elast_learn::TrainReport;
use elast_sim::render::save_png;

use crate::{Result, RunError};

/// The file name of a model's curves beside it (`elast train`).
pub const CURVES_FILE: &str = "training-curves.png";

static FONT: Once = Once::new();

fn register_font() {
    FONT.call_once(|| {
        // Hack (MIT / Bitstream Vera licence), shipped inside the crate.
        let _ = plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            epaint_default_fonts::HACK_REGULAR,
        );
    });
}

/// A named line of points in a colour.
type Series = (String, Vec<(f64, f64)>, RGBColor);

struct Panel {
    title: String,
    series: Vec<Series>,
}

const TRAIN: RGBColor = RGBColor(31, 119, 180);
const VAL: RGBColor = RGBColor(214, 39, 40);

fn panels(report: &TrainReport) -> Vec<Panel> {
    let mut out = Vec::new();
    let mut add = |stage: &str, key: &str, title: &str| {
        let Some(s) = report.stages.iter().find(|s| s.name == stage) else {
            return;
        };
        let pick = |val: bool| -> Vec<(f64, f64)> {
            s.epochs
                .iter()
                .filter_map(|e| {
                    let m = if val { &e.val } else { &e.train };
                    m.get(key).map(|&v| (e.epoch as f64, v))
                })
                .filter(|(_, v)| v.is_finite())
                .collect()
        };
        let series = vec![
            ("train".to_string(), pick(false), TRAIN),
            ("validation".to_string(), pick(true), VAL),
        ];
        if series.iter().any(|(_, p, _)| !p.is_empty()) {
            out.push(Panel {
                title: format!("{title} (best epoch {})", s.best_epoch),
                series,
            });
        }
    };
    add("context_ae", "loss", "context AE: reconstruction MSE");
    add("encoder", "loss", "encoder: Eq. 1 loss");
    add("encoder", "top1", "encoder: InfoNCE top-1");
    add("ensemble", "loss", "ensemble: member MSE");
    add("density", "loss", "density: NCE loss");
    add("density", "nce_acc", "density: NCE accuracy");
    add("policy", "loss", "policy: action MSE");
    add("bc_policy", "loss", "CPC-BC goal policy: action MSE");
    out
}

/// Draws every stage's training and validation curves into one PNG.
pub fn training_curves(report: &TrainReport, path: &Path) -> Result<()> {
    register_font();
    let panels = panels(report);
    let cols = 3usize;
    let rows = panels.len().div_ceil(cols).max(1);
    let (w, h) = (420u32, 300u32);
    let (width, height) = (w * cols as u32, h * rows as u32 + 30);
    let mut rgb = vec![0u8; width as usize * height as usize * 3];
    let err = |e: String| RunError::Plot(e);
    {
        // Drawn into memory, then written atomically as a PNG.
        let root = BitMapBackend::with_buffer(&mut rgb, (width, height)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
        let (head, body) = root.split_vertically(30);
        head.draw(&Text::new(
            format!(
                "{}: training curves ({} preset, {:.0} s)",
                report.env, report.config.preset, report.total_seconds
            ),
            (10, 6),
            ("sans-serif", 16).into_font(),
        ))
        .map_err(|e| err(e.to_string()))?;
        let areas = body.split_evenly((rows, cols));
        for (panel, area) in panels.iter().zip(areas.iter()) {
            let pts: Vec<&(f64, f64)> = panel.series.iter().flat_map(|s| &s.1).collect();
            let x_max = pts.iter().map(|p| p.0).fold(1.0, f64::max);
            let (mut y_min, mut y_max) = pts
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
                    (a.min(p.1), b.max(p.1))
                });
            if !(y_min.is_finite() && y_max.is_finite()) {
                continue;
            }
            if y_max - y_min < 1e-9 {
                y_min -= 0.5;
                y_max += 0.5;
            }
            let pad = 0.05 * (y_max - y_min);
            let mut chart = ChartBuilder::on(area)
                .caption(&panel.title, ("sans-serif", 13))
                .margin(8)
                .x_label_area_size(24)
                .y_label_area_size(48)
                .build_cartesian_2d(1.0..x_max.max(2.0), (y_min - pad)..(y_max + pad))
                .map_err(|e| err(e.to_string()))?;
            chart
                .configure_mesh()
                .x_desc("epoch")
                .label_style(("sans-serif", 11))
                .draw()
                .map_err(|e| err(e.to_string()))?;
            for (label, points, color) in &panel.series {
                let c = *color;
                chart
                    .draw_series(LineSeries::new(points.iter().copied(), c.stroke_width(2)))
                    .map_err(|e| err(e.to_string()))?
                    .label(label.clone())
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], c));
            }
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .label_font(("sans-serif", 11))
                .draw()
                .map_err(|e| err(e.to_string()))?;
        }
        root.present().map_err(|e| err(e.to_string()))?;
    }
    save_png(path, width as usize, height as usize, &rgb)?;
    Ok(())
}
