//! SVG drawings of a duct: a top view (x right, y up) and a side view (x right, z up), with the
//! walls, the centerline and the numbered waypoints, optionally with overlay paths (e.g. flown
//! trajectories) coloured by a scalar such as speed. Hand-written SVG, fixed number formatting:
//! the same inputs give the same bytes.

use crate::base::math::Vec3;
use crate::sim::duct::Duct;
use std::fmt::Write;

/// A path drawn over the duct, each point coloured by its scalar (e.g. speed, m/s).
#[derive(Clone, Copy, Debug)]
pub struct Overlay<'a> {
    /// Points, world frame, m.
    pub points: &'a [Vec3],
    /// One scalar per point (same length as `points`).
    pub values: &'a [f64],
}

/// Options of [`duct_svg`].
#[derive(Clone, Debug)]
pub struct SvgOptions {
    /// Title line at the top (XML-escaped).
    pub title: String,
    /// Name and unit of the overlay scalar for the colour legend, e.g. `"speed, m/s"`.
    pub value_label: String,
    /// Colour range `[lo, hi]` of the overlay scalar; `None`: the overlays' min and max.
    pub value_range: Option<[f64; 2]>,
}

impl Default for SvgOptions {
    fn default() -> Self {
        SvgOptions {
            title: String::new(),
            value_label: "speed, m/s".into(),
            value_range: None,
        }
    }
}

const PANEL_W: f64 = 560.0;
const PANEL_H: f64 = 460.0;
const MARGIN: f64 = 30.0;
const TOP: f64 = 40.0;

/// One projected view: world → panel coordinates.
struct View {
    /// Which world axes go right and up.
    ax: fn(Vec3) -> (f64, f64),
    x0: f64,
    y0: f64,
    scale: f64,
    left: f64,
}

impl View {
    fn new(ax: fn(Vec3) -> (f64, f64), pts: &[Vec3], left: f64) -> View {
        let (mut xmin, mut xmax, mut ymin, mut ymax) = (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        );
        for &p in pts {
            let (x, y) = ax(p);
            xmin = xmin.min(x);
            xmax = xmax.max(x);
            ymin = ymin.min(y);
            ymax = ymax.max(y);
        }
        let w = (xmax - xmin).max(1e-3);
        let h = (ymax - ymin).max(1e-3);
        let scale = ((PANEL_W - 2.0 * MARGIN) / w).min((PANEL_H - 2.0 * MARGIN) / h);
        // Centre the drawing in the panel.
        let x0 = xmin - 0.5 * ((PANEL_W - 2.0 * MARGIN) / scale - w);
        let y0 = ymax + 0.5 * ((PANEL_H - 2.0 * MARGIN) / scale - h);
        View {
            ax,
            x0,
            y0,
            scale,
            left,
        }
    }
    fn pt(&self, p: Vec3) -> (f64, f64) {
        let (x, y) = (self.ax)(p);
        (
            self.left + MARGIN + (x - self.x0) * self.scale,
            TOP + MARGIN + (self.y0 - y) * self.scale,
        )
    }
}

fn n(x: f64) -> String {
    crate::base::io::fixed(x, 2)
}

/// Escapes `& < > "` for XML text and attributes.
pub fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// Colour of `t ∈ [0, 1]` on a blue → cyan → green → yellow → red ramp, as `#rrggbb`.
pub fn ramp(t: f64) -> String {
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let stops = [
        (0.0, [48, 18, 160]),
        (0.25, [30, 150, 230]),
        (0.5, [40, 190, 80]),
        (0.75, [240, 200, 30]),
        (1.0, [215, 40, 30]),
    ];
    let mut k = 0;
    while k + 2 < stops.len() && t > stops[k + 1].0 {
        k += 1;
    }
    let (t0, c0) = stops[k];
    let (t1, c1) = stops[k + 1];
    let s = ((t - t0) / (t1 - t0)).clamp(0.0, 1.0);
    let mix = |a: i32, b: i32| (a as f64 + (b - a) as f64 * s).round() as i32;
    format!(
        "#{:02x}{:02x}{:02x}",
        mix(c0[0], c1[0]),
        mix(c0[1], c1[1]),
        mix(c0[2], c1[2])
    )
}

/// The duct drawn as a top view (left panel) and a side view (right panel), with optional
/// overlays coloured by their scalar. Returns a complete `<svg>` document.
pub fn duct_svg(duct: &Duct, opts: &SvgOptions, overlays: &[Overlay]) -> String {
    let h = 0.5 * duct.side_m();
    let nseg = duct.segments().len();
    let prisms: Vec<[Vec3; 8]> = (0..nseg).map(|i| duct.prism_vertices(i, h, 0.0)).collect();
    let mut pts: Vec<Vec3> = prisms.iter().flat_map(|v| v.iter().copied()).collect();
    for o in overlays {
        pts.extend(o.points.iter().copied().filter(|p| p.is_finite()));
    }
    let range = opts.value_range.unwrap_or_else(|| overlay_range(overlays));
    let views = [
        ("top view (x →, y ↑)", View::new(|p| (p.x, p.y), &pts, 0.0)),
        (
            "side view (x →, z ↑)",
            View::new(|p| (p.x, p.z), &pts, PANEL_W),
        ),
    ];
    let mut s = String::new();
    write_preamble(&mut s, &opts.title);
    for (name, v) in &views {
        let _ = writeln!(s, "<g>");
        write_panel_frame(&mut s, name, v);
        write_walls(&mut s, v, &prisms);
        write_centerline(&mut s, v, duct);
        write_overlays(&mut s, v, overlays, range);
        write_waypoints(&mut s, v, duct);
        write_scale_bar(&mut s, v);
        let _ = writeln!(s, "</g>");
    }
    if !overlays.is_empty() {
        write_legend(&mut s, &opts.value_label, range);
    }
    s.push_str("</svg>\n");
    s
}

/// The overlays' finite values' `[min, max]`, or `[0, 1]` where they have none.
fn overlay_range(overlays: &[Overlay]) -> [f64; 2] {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for o in overlays {
        for &v in o.values.iter().filter(|v| v.is_finite()) {
            lo = lo.min(v);
            hi = hi.max(v);
        }
    }
    if lo <= hi {
        [lo, hi]
    } else {
        [0.0, 1.0]
    }
}

/// The `<svg>` opening tag, the white background and the title line.
fn write_preamble(s: &mut String, title: &str) {
    let width = 2.0 * PANEL_W;
    let height = TOP + PANEL_H + 30.0;
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{}" height="{}" viewBox="0 0 {} {}" font-family="sans-serif" font-size="12">"#,
        n(width),
        n(height),
        n(width),
        n(height)
    );
    let _ = writeln!(
        s,
        r#"<rect x="0" y="0" width="{}" height="{}" fill="white"/>"#,
        n(width),
        n(height)
    );
    let _ = writeln!(
        s,
        r#"<text x="10" y="20" font-size="14">{}</text>"#,
        xml_escape(title)
    );
}

/// A panel's frame and its name.
fn write_panel_frame(s: &mut String, name: &str, v: &View) {
    let _ = writeln!(
        s,
        r##"<rect x="{}" y="{}" width="{}" height="{}" fill="none" stroke="#cccccc"/>"##,
        n(v.left + 4.0),
        n(TOP),
        n(PANEL_W - 8.0),
        n(PANEL_H)
    );
    let _ = writeln!(
        s,
        r#"<text x="{}" y="{}">{}</text>"#,
        n(v.left + 10.0),
        n(TOP + 16.0),
        xml_escape(name)
    );
}

/// Walls: the four lateral edges of each prism, its mitre outlines, the open ends.
fn write_walls(s: &mut String, v: &View, prisms: &[[Vec3; 8]]) {
    let nseg = prisms.len();
    let _ = writeln!(
        s,
        r##"<g stroke="#333333" stroke-width="1.2" fill="none">"##
    );
    for (i, pr) in prisms.iter().enumerate() {
        for k in 0..4 {
            let (a, b) = (v.pt(pr[k]), v.pt(pr[k + 4]));
            let _ = writeln!(
                s,
                r#"<line x1="{}" y1="{}" x2="{}" y2="{}"/>"#,
                n(a.0),
                n(a.1),
                n(b.0),
                n(b.1)
            );
        }
        let mut ring = |base: usize, dash: bool| {
            let d: Vec<String> = (0..4)
                .map(|k| v.pt(pr[base + k]))
                .map(|(x, y)| format!("{},{}", n(x), n(y)))
                .collect();
            let style = if dash {
                r##" stroke-dasharray="2,2" stroke="#999999""##
            } else {
                ""
            };
            let _ = writeln!(s, r#"<polygon points="{}"{style}/>"#, d.join(" "));
        };
        ring(0, i != 0);
        if i + 1 == nseg {
            ring(4, false);
        }
    }
    let _ = writeln!(s, "</g>");
}

/// The centerline, dashed, from the start through every waypoint.
fn write_centerline(s: &mut String, v: &View, duct: &Duct) {
    let c: Vec<String> = std::iter::once(duct.segments()[0].start)
        .chain(duct.waypoints().iter().copied())
        .map(|p| v.pt(p))
        .map(|(x, y)| format!("{},{}", n(x), n(y)))
        .collect();
    let _ = writeln!(
        s,
        r##"<polyline points="{}" fill="none" stroke="#1f5fbf" stroke-width="1" stroke-dasharray="6,3"/>"##,
        c.join(" ")
    );
}

/// Overlays, one line per step coloured by the mean of its two values on `range`.
fn write_overlays(s: &mut String, v: &View, overlays: &[Overlay], range: [f64; 2]) {
    for o in overlays {
        let _ = writeln!(s, r#"<g stroke-width="2" stroke-linecap="round">"#);
        let m = o.points.len().min(o.values.len());
        for k in 1..m {
            let (p0, p1) = (o.points[k - 1], o.points[k]);
            if !(p0.is_finite() && p1.is_finite()) {
                continue;
            }
            let val = 0.5 * (o.values[k - 1] + o.values[k]);
            let t = if range[1] > range[0] {
                (val - range[0]) / (range[1] - range[0])
            } else {
                0.5
            };
            let (a, b) = (v.pt(p0), v.pt(p1));
            let _ = writeln!(
                s,
                r#"<line x1="{}" y1="{}" x2="{}" y2="{}" stroke="{}"/>"#,
                n(a.0),
                n(a.1),
                n(b.0),
                n(b.1),
                ramp(t)
            );
        }
        let _ = writeln!(s, "</g>");
    }
}

/// The start and the numbered waypoints.
fn write_waypoints(s: &mut String, v: &View, duct: &Duct) {
    let st = v.pt(duct.segments()[0].start);
    let _ = writeln!(
        s,
        r##"<circle cx="{}" cy="{}" r="4" fill="#2a9d2a"/>"##,
        n(st.0),
        n(st.1)
    );
    for (k, &w) in duct.waypoints().iter().enumerate() {
        let p = v.pt(w);
        let _ = writeln!(
            s,
            r##"<circle cx="{}" cy="{}" r="3.5" fill="#d62728"/>"##,
            n(p.0),
            n(p.1)
        );
        let _ = writeln!(
            s,
            r##"<text x="{}" y="{}" fill="#d62728">{}</text>"##,
            n(p.0 + 5.0),
            n(p.1 - 5.0),
            k + 1
        );
    }
}

/// Scale bar: 1 m.
fn write_scale_bar(s: &mut String, v: &View) {
    let (bx, by) = (v.left + 14.0, TOP + PANEL_H - 12.0);
    let _ = writeln!(
        s,
        r#"<line x1="{}" y1="{}" x2="{}" y2="{}" stroke="black" stroke-width="2"/><text x="{}" y="{}">1 m</text>"#,
        n(bx),
        n(by),
        n(bx + v.scale),
        n(by),
        n(bx),
        n(by - 4.0)
    );
}

/// The colour legend below the panels: the ramp, `label` and the ends of `range`.
fn write_legend(s: &mut String, label: &str, range: [f64; 2]) {
    let y = TOP + PANEL_H + 18.0;
    let _ = writeln!(s, "<g>");
    for k in 0..20 {
        let t = k as f64 / 19.0;
        let _ = writeln!(
            s,
            r#"<rect x="{}" y="{}" width="10" height="10" fill="{}"/>"#,
            n(200.0 + 10.0 * k as f64),
            n(y - 9.0),
            ramp(t)
        );
    }
    let _ = writeln!(
        s,
        r#"<text x="10" y="{}">{}: {}</text><text x="410" y="{}">{}</text>"#,
        n(y),
        xml_escape(label),
        crate::base::io::fixed(range[0], 3),
        n(y),
        crate::base::io::fixed(range[1], 3)
    );
    let _ = writeln!(s, "</g>");
}
