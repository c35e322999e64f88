//! Line charts and colour grids as SVG (plotters), and SVG → PNG (resvg): the report plots of
//! `crossloop plot`, `train` and `render --png`.

use crossloop_scenarios::study::plot::padded_range as span;
use plotters::prelude::*;

/// One line of a chart: `None` values leave a gap.
pub struct Line {
    /// Legend entry.
    pub label: String,
    /// Colour.
    pub colour: RGBColor,
    /// (x, y) points.
    pub points: Vec<(f64, Option<f64>)>,
}

/// A plotters error as an anyhow error.
fn err<E: std::fmt::Display>(e: E) -> anyhow::Error {
    anyhow::anyhow!("plot: {e}")
}

/// A 720×420 line chart of `lines` as an SVG document.
pub fn lines(title: &str, x_desc: &str, y_desc: &str, lines: &[Line]) -> anyhow::Result<String> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (720, 420)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let xs = span(lines.iter().flat_map(|l| l.points.iter().map(|p| p.0)));
        let ys = span(
            lines
                .iter()
                .flat_map(|l| l.points.iter().filter_map(|p| p.1)),
        );
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(56)
            .build_cartesian_2d(xs.0..xs.1, ys.0..ys.1)
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc(x_desc)
            .y_desc(y_desc)
            .draw()
            .map_err(err)?;
        for l in lines {
            let colour = l.colour;
            let mut labelled = false;
            for run in l.points.split(|p| p.1.is_none()).filter(|r| !r.is_empty()) {
                let series = chart
                    .draw_series(LineSeries::new(
                        run.iter().filter_map(|(x, y)| Some((*x, (*y)?))),
                        colour.stroke_width(2),
                    ))
                    .map_err(err)?;
                if !labelled {
                    series.label(l.label.clone()).legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(2))
                    });
                    labelled = true;
                }
            }
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(err)?;
        root.present().map_err(err)?;
    }
    Ok(svg)
}

/// One panel of a colour grid: a title, and cells (column, row, colour, text).
pub struct GridPanel {
    /// Title above the panel.
    pub title: String,
    /// Cells.
    pub cells: Vec<(usize, usize, RGBColor, String)>,
}

/// Panels of colour grids side by side, sharing column and row labels, as an SVG document.
pub fn grids(
    title: &str,
    columns: &[String],
    rows: &[String],
    x_desc: &str,
    y_desc: &str,
    panels: &[GridPanel],
) -> anyhow::Result<String> {
    let cell = 44u32;
    let panel_w = 90 + cell * columns.len().max(1) as u32;
    let (w, h) = (
        panel_w * panels.len().max(1) as u32 + 20,
        110 + cell * rows.len().max(1) as u32,
    );
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let font = ("sans-serif", 13).into_font();
        root.draw(&Text::new(title.to_string(), (10, 8), ("sans-serif", 18)))
            .map_err(err)?;
        for (k, p) in panels.iter().enumerate() {
            let x0 = 10 + k as i32 * panel_w as i32 + 70;
            let y0 = 60;
            root.draw(&Text::new(p.title.clone(), (x0, y0 - 22), font.clone()))
                .map_err(err)?;
            for &(c, r, colour, ref text) in &p.cells {
                let (x, y) = (x0 + (c as u32 * cell) as i32, y0 + (r as u32 * cell) as i32);
                root.draw(&Rectangle::new(
                    [(x, y), (x + cell as i32 - 2, y + cell as i32 - 2)],
                    colour.filled(),
                ))
                .map_err(err)?;
                root.draw(&Text::new(text.clone(), (x + 6, y + 15), font.clone()))
                    .map_err(err)?;
            }
            for (r, label) in rows.iter().enumerate() {
                root.draw(&Text::new(
                    label.clone(),
                    (x0 - 62, y0 + (r as u32 * cell) as i32 + 15),
                    font.clone(),
                ))
                .map_err(err)?;
            }
            for (c, label) in columns.iter().enumerate() {
                root.draw(&Text::new(
                    label.clone(),
                    (
                        x0 + (c as u32 * cell) as i32 + 4,
                        y0 + (rows.len() as u32 * cell) as i32 + 6,
                    ),
                    font.clone(),
                ))
                .map_err(err)?;
            }
        }
        root.draw(&Text::new(
            format!("{x_desc} (columns) × {y_desc} (rows)"),
            (10, h as i32 - 24),
            font,
        ))
        .map_err(err)?;
        root.present().map_err(err)?;
    }
    Ok(svg)
}

/// `svg` rasterised to PNG (text in the first sans-serif system font found).
pub fn png(svg: &str) -> anyhow::Result<Vec<u8>> {
    use resvg::{tiny_skia, usvg};
    let mut opt = usvg::Options::default();
    {
        let db = opt.fontdb_mut();
        db.load_system_fonts();
        let family = ["DejaVu Sans", "Liberation Sans", "Arial", "Noto Sans"]
            .into_iter()
            .find(|f| {
                db.faces()
                    .any(|face| face.families.iter().any(|(n, _)| n == f))
            });
        if let Some(f) = family {
            db.set_sans_serif_family(f);
        }
    }
    let tree = usvg::Tree::from_str(svg, &opt).map_err(|e| anyhow::anyhow!("SVG: {e}"))?;
    let size = tree.size().to_int_size();
    let mut pixmap = tiny_skia::Pixmap::new(size.width(), size.height())
        .ok_or_else(|| anyhow::anyhow!("PNG of {}×{} pixels", size.width(), size.height()))?;
    resvg::render(&tree, tiny_skia::Transform::default(), &mut pixmap.as_mut());
    pixmap
        .encode_png()
        .map_err(|e| anyhow::anyhow!("PNG encoding: {e}"))
}
