//! The study's plots as SVG: a metric against the ego's speed per predictor, and closed-loop ADE
//! against a safety metric per family and predictor.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use super::{METRICS, Metric, Study};

const W: f64 = 560.0;
const H: f64 = 340.0;
const LEFT: f64 = 64.0;
const RIGHT: f64 = 150.0;
const TOP: f64 = 36.0;
const BOTTOM: f64 = 48.0;
const COLOURS: [&str; 6] = [
    "#1b9e77", "#d95f02", "#7570b3", "#e7298a", "#66a61e", "#e6ab02",
];

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// The range of the finite values of `v` with 5 % padding on each side (a unit range around a
/// constant, 0…1 when there are none).
pub fn padded_range(v: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = v
        .filter(|x| x.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
            (a.min(x), b.max(x))
        });
    if !lo.is_finite() {
        (0.0, 1.0)
    } else if hi - lo < 1e-9 {
        (lo - 0.5, hi + 0.5)
    } else {
        let pad = 0.05 * (hi - lo);
        (lo - pad, hi + pad)
    }
}

/// A plot frame: axes, ticks, labels; maps data to pixels.
struct Frame {
    x: (f64, f64),
    y: (f64, f64),
}

impl Frame {
    fn new(xs: impl Iterator<Item = f64>, ys: impl Iterator<Item = f64>) -> Self {
        Self {
            x: padded_range(xs),
            y: padded_range(ys),
        }
    }

    fn px(&self, x: f64) -> f64 {
        LEFT + (x - self.x.0) / (self.x.1 - self.x.0) * (W - LEFT - RIGHT)
    }

    fn py(&self, y: f64) -> f64 {
        H - BOTTOM - (y - self.y.0) / (self.y.1 - self.y.0) * (H - TOP - BOTTOM)
    }

    fn axes(&self, t: &mut String, title: &str, xlabel: &str, ylabel: &str) {
        let _ = write!(
            t,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" viewBox="0 0 {W} {H}" font-family="sans-serif" font-size="11"><rect width="{W}" height="{H}" fill="white"/><text x="{}" y="20" font-size="13" text-anchor="middle">{}</text>"#,
            (W - RIGHT + LEFT) / 2.0,
            escape(title)
        );
        let (x0, x1, y0, y1) = (LEFT, W - RIGHT, TOP, H - BOTTOM);
        let _ = write!(
            t,
            r#"<path d="M{x0},{y0} V{y1} H{x1}" fill="none" stroke="black"/>"#
        );
        for k in 0..=4 {
            let f = f64::from(k) / 4.0;
            let xv = self.x.0 + f * (self.x.1 - self.x.0);
            let yv = self.y.0 + f * (self.y.1 - self.y.0);
            let (px, py) = (self.px(xv), self.py(yv));
            let _ = write!(
                t,
                r##"<line x1="{px}" y1="{y1}" x2="{px}" y2="{}" stroke="black"/><text x="{px}" y="{}" text-anchor="middle">{xv:.1}</text><line x1="{x0}" y1="{py}" x2="{x1}" y2="{py}" stroke="#ddd"/><text x="{}" y="{}" text-anchor="end">{yv:.2}</text>"##,
                y1 + 4.0,
                y1 + 16.0,
                x0 - 4.0,
                py + 4.0
            );
        }
        let _ = write!(
            t,
            r#"<text x="{}" y="{}" text-anchor="middle">{}</text><text transform="translate(16,{}) rotate(-90)" text-anchor="middle">{}</text>"#,
            (x0 + x1) / 2.0,
            H - 12.0,
            escape(xlabel),
            (y0 + y1) / 2.0,
            escape(ylabel)
        );
    }
}

fn legend(t: &mut String, k: usize, name: &str) {
    let (x, y) = (W - RIGHT + 12.0, TOP + 8.0 + 16.0 * k as f64);
    let _ = write!(
        t,
        r#"<rect x="{x}" y="{}" width="10" height="10" fill="{}"/><text x="{}" y="{}">{}</text>"#,
        y - 9.0,
        COLOURS[k % COLOURS.len()],
        x + 14.0,
        y,
        escape(name)
    );
}

/// `metric`'s mean against the ego's set speed, one line per predictor, for `family`; `None`
/// when the family's runs have no ego speed or the metric.
pub fn metric_vs_speed(study: &Study, family: &str, metric: &Metric) -> Option<String> {
    let mut lines: Vec<(String, Vec<(f64, f64)>)> = Vec::new();
    for p in &study.predictors {
        let mut by_speed: BTreeMap<i64, (f64, usize)> = BTreeMap::new();
        for r in study
            .runs
            .iter()
            .filter(|r| r.record.family == family && &r.record.predictor == p)
        {
            if let (Some(speed), Some(v)) = (r.ego_speed_kmh, (metric.value)(&r.record)) {
                let e = by_speed.entry((speed * 1000.0).round() as i64).or_default();
                e.0 += v;
                e.1 += 1;
            }
        }
        let points: Vec<(f64, f64)> = by_speed
            .into_iter()
            .map(|(s, (sum, n))| (s as f64 / 1000.0, sum / n as f64))
            .collect();
        lines.push((p.clone(), points));
    }
    if lines.iter().all(|(_, p)| p.is_empty()) {
        return None;
    }
    let all = || lines.iter().flat_map(|(_, p)| p.iter().copied());
    let frame = Frame::new(all().map(|p| p.0), all().map(|p| p.1));
    let mut t = String::new();
    frame.axes(
        &mut t,
        &format!("{family}: {} by ego speed", metric.name),
        "ego speed km/h",
        metric.name,
    );
    for (k, (name, points)) in lines.iter().enumerate() {
        let c = COLOURS[k % COLOURS.len()];
        let d: Vec<String> = points
            .iter()
            .map(|(x, y)| format!("{:.1},{:.1}", frame.px(*x), frame.py(*y)))
            .collect();
        let _ = write!(
            t,
            r#"<polyline points="{}" fill="none" stroke="{c}" stroke-width="2"/>"#,
            d.join(" ")
        );
        for (x, y) in points {
            let _ = write!(
                t,
                r#"<circle cx="{:.1}" cy="{:.1}" r="3" fill="{c}"/>"#,
                frame.px(*x),
                frame.py(*y)
            );
        }
        legend(&mut t, k, name);
    }
    t.push_str("</svg>\n");
    Some(t)
}

/// Mean closed-loop ADE against the mean of `safety` (a metric name), one point per family and
/// predictor with an ADE (colour: predictor; label: family); `None` without such points.
pub fn ade_vs_safety(study: &Study, safety: &str) -> Option<String> {
    let ade = METRICS.iter().find(|m| m.name == "ADE m")?;
    let safe = METRICS.iter().find(|m| m.name == safety)?;
    let mut points: Vec<(usize, String, f64, f64)> = Vec::new();
    for f in &study.families {
        for (k, p) in study.predictors.iter().enumerate() {
            let runs: Vec<_> = study
                .runs
                .iter()
                .filter(|r| r.record.family == f.family && &r.record.predictor == p)
                .collect();
            let mean = |m: &Metric| {
                let v: Vec<f64> = runs.iter().filter_map(|r| (m.value)(&r.record)).collect();
                (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
            };
            if let (Some(x), Some(y)) = (mean(ade), mean(safe)) {
                points.push((k, f.family.clone(), x, y));
            }
        }
    }
    if points.is_empty() {
        return None;
    }
    let frame = Frame::new(points.iter().map(|p| p.2), points.iter().map(|p| p.3));
    let mut t = String::new();
    frame.axes(
        &mut t,
        &format!("closed-loop ADE vs {safety}"),
        "ADE m",
        safety,
    );
    for (k, family, x, y) in &points {
        let (px, py) = (frame.px(*x), frame.py(*y));
        let _ = write!(
            t,
            r#"<circle cx="{px:.1}" cy="{py:.1}" r="4" fill="{}"/><text x="{:.1}" y="{:.1}" font-size="9">{}</text>"#,
            COLOURS[*k % COLOURS.len()],
            px + 5.0,
            py - 4.0,
            escape(family.strip_prefix("pred-").unwrap_or(family))
        );
    }
    for (k, p) in study.predictors.iter().enumerate() {
        if points.iter().any(|q| q.0 == k) {
            legend(&mut t, k, p);
        }
    }
    t.push_str("</svg>\n");
    Some(t)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_maps_its_span_onto_the_plot_area() {
        let f = Frame::new([0.0, 10.0].into_iter(), [1.0, 1.0].into_iter());
        assert!((f.px(f.x.0) - LEFT).abs() < 1e-9);
        assert!((f.px(f.x.1) - (W - RIGHT)).abs() < 1e-9);
        // A flat series gets a unit span around its value.
        assert_eq!(f.y, (0.5, 1.5));
        assert!((f.py(1.0) - (TOP + H - BOTTOM) / 2.0).abs() < 1e-9);
    }
}
