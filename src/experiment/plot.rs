//! Learning-curve figures (SVG via plotters): mean over seeds with a min–max band.

use plotters::prelude::*;

/// One curve: x values and, per x, the values over seeds.
#[derive(Clone, Debug)]
pub struct Series {
    /// Legend label.
    pub label: String,
    /// x (env steps).
    pub x: Vec<f64>,
    /// Per x, the values over seeds.
    pub ys: Vec<Vec<f64>>,
}

const COLORS: [RGBColor; 4] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
];

/// Renders a line chart with bands as an SVG string.
pub fn curves_svg(title: &str, x_label: &str, y_label: &str, series: &[Series]) -> String {
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, (720, 420)).into_drawing_area();
        root.fill(&WHITE).expect("fill");
        let finite = |v: &f64| v.is_finite();
        let xs: Vec<f64> = series
            .iter()
            .flat_map(|s| s.x.iter().copied())
            .filter(finite)
            .collect();
        let ys: Vec<f64> = series
            .iter()
            .flat_map(|s| s.ys.iter().flatten().copied())
            .filter(finite)
            .collect();
        let (x0, x1) = bounds(&xs);
        let (y0, y1) = bounds(&ys);
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(x0..x1, y0..y1)
            .expect("chart");
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc(y_label)
            .draw()
            .expect("mesh");
        for (i, s) in series.iter().enumerate() {
            let c = COLORS[i % COLORS.len()];
            let pts: Vec<(f64, f64, f64, f64)> =
                s.x.iter()
                    .zip(&s.ys)
                    .filter(|(_, v)| !v.is_empty())
                    .map(|(&x, v)| {
                        let m = crate::experiment::stats::mean(v);
                        let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
                        let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                        (x, m, lo, hi)
                    })
                    .collect();
            if pts.len() > 1 {
                let mut band: Vec<(f64, f64)> = pts.iter().map(|p| (p.0, p.3)).collect();
                band.extend(pts.iter().rev().map(|p| (p.0, p.2)));
                chart
                    .draw_series(std::iter::once(Polygon::new(band, c.mix(0.2).filled())))
                    .expect("band");
            }
            chart
                .draw_series(LineSeries::new(
                    pts.iter().map(|p| (p.0, p.1)),
                    c.stroke_width(2),
                ))
                .expect("line")
                .label(s.label.clone())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2))
                });
            chart
                .draw_series(pts.iter().map(|p| Circle::new((p.0, p.1), 3, c.filled())))
                .expect("points");
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .expect("legend");
        root.present().expect("present");
    }
    out
}

fn bounds(v: &[f64]) -> (f64, f64) {
    let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if !lo.is_finite() || !hi.is_finite() {
        return (0.0, 1.0);
    }
    let pad = ((hi - lo) * 0.05).max(1e-9);
    (lo - pad, hi + pad)
}

#[cfg(test)]
mod tests {
    #[test]
    fn renders_a_valid_svg() {
        let s = super::Series {
            label: "a".into(),
            x: vec![0.0, 1.0, 2.0],
            ys: vec![vec![1.0, 2.0], vec![2.0, 3.0], vec![4.0]],
        };
        let svg = super::curves_svg("t", "x", "y", &[s]);
        assert!(
            svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"),
            "{svg}"
        );
        assert!(svg.contains("<polyline") || svg.contains("<path"));
    }
}
