//! The pieces of the report's HTML: escaping, tables, the page's styles, and the two charts
//! drawn here rather than by plotters (the MAP's bars and the EMG on/off bars).

use std::fmt::Write;

/// Text made safe for HTML content and attribute values.
pub fn esc(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            _ => out.push(c),
        }
    }
    out
}

/// A table: header cells and rows of cells (escaped here).
pub fn table(header: &[&str], rows: &[Vec<String>]) -> String {
    let mut s = String::from("<table>\n<thead><tr>");
    for h in header {
        let _ = write!(s, "<th>{}</th>", esc(h));
    }
    s.push_str("</tr></thead>\n<tbody>\n");
    for r in rows {
        s.push_str("<tr>");
        for c in r {
            let _ = write!(s, "<td>{}</td>", esc(c));
        }
        s.push_str("</tr>\n");
    }
    s.push_str("</tbody>\n</table>\n");
    s
}

/// An SVG document as an inline element: without an XML declaration, scaled to the width
/// (its title is drawn inside it).
pub fn inline_svg(svg: &str, title: &str) -> String {
    let start = svg.find("<svg").unwrap_or(0);
    let body = &svg[start..];
    format!(
        "<figure aria-label=\"{}\">\n<div class=\"svg\">{}</div>\n</figure>\n",
        esc(title),
        body.replacen("<svg ", "<svg role=\"img\" preserveAspectRatio=\"xMidYMid meet\" ", 1)
    )
}

/// The page's styles: screen and print (A4 or Letter; each section from a new page, figures
/// kept whole).
pub const STYLE: &str = r#"
:root { font-family: "DejaVu Sans", "Helvetica Neue", Arial, sans-serif; color: #111; }
body { max-width: 1100px; margin: 0 auto; padding: 16px; font-size: 13px; line-height: 1.4; }
h1 { font-size: 22px; margin: 0 0 4px 0; }
h2 { font-size: 17px; border-bottom: 2px solid #0072B2; padding-bottom: 2px; margin-top: 28px; }
h3 { font-size: 14px; margin: 16px 0 6px 0; }
.meta { color: #444; margin: 0 0 12px 0; }
table { border-collapse: collapse; margin: 6px 0 12px 0; font-size: 12px; }
th, td { border: 1px solid #bbb; padding: 2px 6px; text-align: left; vertical-align: top; }
th { background: #eef3f8; }
td.num, th.num { text-align: right; }
figure { margin: 8px 0 16px 0; break-inside: avoid; page-break-inside: avoid; }
figcaption { font-weight: bold; margin-bottom: 4px; }
div.svg svg { width: 100%; height: auto; }
.status-ok { color: #1a7f37; } .status-check { color: #9a6700; } .status-fail { color: #cf222e; }
ul.findings { margin: 2px 0 10px 18px; padding: 0; font-size: 12px; }
@page { margin: 12mm; }
@media print {
  body { max-width: none; padding: 0; font-size: 10pt; }
  section { break-before: page; page-break-before: always; }
  section.first { break-before: auto; page-break-before: auto; }
  table { break-inside: auto; } tr { break-inside: avoid; }
  h2 { margin-top: 0; }
}
"#;

/// An SVG canvas of `w` × `h` px on white, its title at the top left.
fn svg_open(w: f64, h: f64, title: &str) -> String {
    format!(
        "<svg width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\" xmlns=\"http://www.w3.org/2000/svg\" font-family=\"sans-serif\">\n\
         <rect x=\"0\" y=\"0\" width=\"{w}\" height=\"{h}\" fill=\"#FFFFFF\"/>\n\
         <text x=\"8\" y=\"8\" dy=\"0.76em\" font-size=\"13\">{}</text>\n",
        esc(title)
    )
}

/// Horizontal bars with labels: the MAP (GVS per variable, one bar per side) and its GPS row.
/// `rows` are (label, [right, left]) in degrees.
pub fn map_chart(rows: &[(String, [Option<f64>; 2])], title: &str) -> String {
    let (w, left, right_pad, top, row_h) = (760.0, 170.0, 60.0, 48.0, 34.0);
    let h = top + row_h * rows.len() as f64 + 48.0;
    let max = rows
        .iter()
        .flat_map(|(_, v)| v.iter().flatten())
        .fold(5.0f64, |a, &b| a.max(b));
    let step = crate::plot::nice_step(max, 5);
    let x_max = (max / step).ceil() * step;
    let x = |v: f64| left + (w - left - right_pad) * v / x_max;
    let colors = ["#009E73", "#D55E00"];
    let mut s = svg_open(w, h, title);
    for (i, name) in ["right", "left"].iter().enumerate() {
        let lx = left + 140.0 * i as f64;
        let _ = writeln!(
            s,
            "<rect x=\"{lx}\" y=\"28\" width=\"12\" height=\"10\" fill=\"{}\"/><text x=\"{}\" y=\"28\" dy=\"0.76em\" font-size=\"11\">{name}</text>",
            colors[i],
            lx + 16.0
        );
    }
    let mut tick = 0.0;
    while tick <= x_max + 1e-9 {
        let tx = x(tick);
        let _ = write!(
            s,
            "<line x1=\"{tx}\" y1=\"{top}\" x2=\"{tx}\" y2=\"{}\" stroke=\"#DDDDDD\"/>\n<text x=\"{tx}\" y=\"{}\" dy=\"0.76em\" font-size=\"11\" text-anchor=\"middle\">{}</text>\n",
            top + row_h * rows.len() as f64,
            top + row_h * rows.len() as f64 + 4.0,
            crate::plot::tick_label(tick, step)
        );
        tick += step;
    }
    let _ = writeln!(
        s,
        "<text x=\"{}\" y=\"{}\" dy=\"0.76em\" font-size=\"11\" text-anchor=\"middle\">score (deg)</text>",
        x(x_max / 2.0),
        h - 18.0
    );
    for (r, (label, vals)) in rows.iter().enumerate() {
        let y0 = top + row_h * r as f64;
        let _ = writeln!(
            s,
            "<text x=\"{}\" y=\"{}\" dy=\"0.35em\" font-size=\"12\" text-anchor=\"end\">{}</text>",
            left - 8.0,
            y0 + row_h / 2.0,
            esc(label)
        );
        for (i, v) in vals.iter().enumerate() {
            let Some(v) = v else { continue };
            let by = y0 + 4.0 + 13.0 * i as f64;
            let _ = write!(
                s,
                "<rect x=\"{left}\" y=\"{by}\" width=\"{:.1}\" height=\"12\" fill=\"{}\"><title>{} {}: {v:.2}°</title></rect>\n\
                 <text x=\"{:.1}\" y=\"{by}\" dy=\"0.8em\" font-size=\"10\">{v:.1}</text>\n",
                (x(*v) - left).max(0.5),
                colors[i],
                esc(label),
                ["right", "left"][i],
                x(*v) + 3.0
            );
        }
    }
    s.push_str("</svg>\n");
    s
}

/// EMG on/off bars: per channel, the spans of the cycle (%) where its envelope is on.
pub fn emg_chart(rows: &[(String, Vec<(f64, f64)>)], title: &str) -> String {
    let (w, left, right_pad, top, row_h) = (760.0, 120.0, 30.0, 34.0, 22.0);
    let h = top + row_h * rows.len() as f64 + 44.0;
    let x = |pct: f64| left + (w - left - right_pad) * pct / 100.0;
    let mut s = svg_open(w, h, title);
    let bottom = top + row_h * rows.len() as f64;
    for pct in (0..=100).step_by(20) {
        let tx = x(pct as f64);
        let _ = write!(
            s,
            "<line x1=\"{tx}\" y1=\"{top}\" x2=\"{tx}\" y2=\"{bottom}\" stroke=\"#DDDDDD\"/>\n<text x=\"{tx}\" y=\"{}\" dy=\"0.76em\" font-size=\"11\" text-anchor=\"middle\">{pct}</text>\n",
            bottom + 4.0
        );
    }
    let _ = writeln!(
        s,
        "<text x=\"{}\" y=\"{}\" dy=\"0.76em\" font-size=\"11\" text-anchor=\"middle\">% of stride</text>",
        x(50.0),
        h - 18.0
    );
    for (r, (label, spans)) in rows.iter().enumerate() {
        let y0 = top + row_h * r as f64;
        let _ = write!(
            s,
            "<text x=\"{}\" y=\"{}\" dy=\"0.35em\" font-size=\"11\" text-anchor=\"end\">{}</text>\n\
             <rect x=\"{left}\" y=\"{}\" width=\"{}\" height=\"12\" fill=\"#F2F2F2\"/>\n",
            left - 8.0,
            y0 + row_h / 2.0,
            esc(label),
            y0 + 5.0,
            w - left - right_pad
        );
        for (a, b) in spans {
            let _ = writeln!(
                s,
                "<rect x=\"{:.1}\" y=\"{}\" width=\"{:.1}\" height=\"12\" fill=\"#0072B2\"/>",
                x(*a),
                y0 + 5.0,
                (x(*b) - x(*a)).max(0.5)
            );
        }
    }
    s.push_str("</svg>\n");
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_is_escaped_and_tables_are_real_tables() {
        assert_eq!(
            esc("<a href='x'>&\"</a>"),
            "&lt;a href=&#39;x&#39;&gt;&amp;&quot;&lt;/a&gt;"
        );
        let t = table(&["a", "b"], &[vec!["1".into(), "<2>".into()]]);
        assert!(t.contains("<th>a</th>") && t.contains("<td>&lt;2&gt;</td>"));
    }
}
