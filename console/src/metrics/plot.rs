//! Both matrices of a table as SVG heatmaps, side by side (`eval table --plot`);
//! the colours span each table's own range, blue lowest and red highest.

use super::table::{Block, Table};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::path::Path;

const CELL: i32 = 64;
const LEFT: i32 = 110;
const TOP: i32 = 70;
const GAP: i32 = 90;

/// Blue for the smallest value of a table, red for the largest.
fn colour(v: f64, (lo, hi): (f64, f64)) -> RGBColor {
    let t = if hi > lo {
        ((v - lo) / (hi - lo)).clamp(0.0, 1.0)
    } else {
        0.5
    };
    let lerp = |a: f64, b: f64| (a + (b - a) * t).round() as u8;
    RGBColor(lerp(49.0, 214.0), lerp(130.0, 96.0), lerp(189.0, 77.0))
}

fn block<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    b: &Block,
    x0: i32,
    title: &str,
    range: (f64, f64),
) -> Result<(), String> {
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    let font = ("sans-serif", 14).into_font();
    let centre = Pos::new(HPos::Center, VPos::Center);
    area.draw(&Text::new(title.to_string(), (x0, TOP - 45), font.clone()))
        .map_err(e)?;
    for (j, c) in b.cols.iter().enumerate() {
        let x = x0 + j as i32 * CELL + CELL / 2;
        area.draw(&Text::new(
            c.clone(),
            (x, TOP - 15),
            TextStyle::from(font.clone()).pos(centre),
        ))
        .map_err(e)?;
    }
    for (i, r) in b.rows.iter().enumerate() {
        let y = TOP + i as i32 * CELL;
        area.draw(&Text::new(
            r.clone(),
            (x0 - 10, y + CELL / 2),
            TextStyle::from(font.clone()).pos(Pos::new(HPos::Right, VPos::Center)),
        ))
        .map_err(e)?;
        for (j, v) in b.values[i].iter().enumerate() {
            let x = x0 + j as i32 * CELL;
            let fill = v.map_or(RGBColor(230, 230, 230), |v| colour(v, range));
            area.draw(&Rectangle::new(
                [(x, y), (x + CELL, y + CELL)],
                fill.filled(),
            ))
            .map_err(e)?;
            area.draw(&Rectangle::new(
                [(x, y), (x + CELL, y + CELL)],
                WHITE.stroke_width(2),
            ))
            .map_err(e)?;
            let label = v.map_or("–".to_string(), |v| format!("{v:.3}"));
            area.draw(&Text::new(
                label,
                (x + CELL / 2, y + CELL / 2),
                font.clone().color(&WHITE).pos(centre),
            ))
            .map_err(e)?;
        }
    }
    Ok(())
}

/// Writes the baseline and the proposed-vs-baseline matrices of each table.
pub fn write_svg(path: &Path, tables: &[&Table]) -> Result<(), String> {
    let cols = tables
        .first()
        .map_or(1, |t| t.baseline.cols.len().max(t.proposed.cols.len())) as i32;
    let rows = tables
        .iter()
        .map(|t| t.baseline.rows.len().max(t.proposed.rows.len()))
        .max()
        .unwrap_or(1) as i32;
    let block_w = cols * CELL;
    let width = (LEFT + 2 * block_w + GAP + 40) as u32;
    let height = tables.len() as u32 * (TOP + rows * CELL + 50) as u32;
    let root = SVGBackend::new(path, (width, height)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let panels = root.split_evenly((tables.len().max(1), 1));
    for (t, area) in tables.iter().zip(&panels) {
        area.draw(&Text::new(
            t.title.clone(),
            (10, 12),
            ("sans-serif", 16).into_font(),
        ))
        .map_err(|e| e.to_string())?;
        let all = t
            .baseline
            .values
            .iter()
            .chain(&t.proposed.values)
            .flatten()
            .flatten();
        let range = all.fold((f64::MAX, f64::MIN), |(lo, hi), &v| (lo.min(v), hi.max(v)));
        block(
            area,
            &t.baseline,
            LEFT,
            &format!("baseline vs baseline ({:.3})", t.baseline.mean),
            range,
        )?;
        block(
            area,
            &t.proposed,
            LEFT + block_w + GAP,
            &format!("proposed vs baseline ({:.3})", t.proposed.mean),
            range,
        )?;
    }
    root.present()
        .map_err(|e| format!("cannot write {}: {e}", path.display()))
}
