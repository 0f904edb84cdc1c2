//! What the reports' plots share (plotters, SVG backend, no fonts needed): series
//! colours, legends, padded axis ranges.

use plotters::coord::{CoordTranslate, Shift};
use plotters::prelude::*;

/// Why a figure could not be drawn (plotters' error of the SVG backend).
pub type PlotError = DrawingAreaErrorKind<std::io::Error>;

/// Series colours by index (the last, grey, for sums and the object).
pub const COLOURS: [RGBColor; 6] = [
    RGBColor(214, 39, 40),
    RGBColor(31, 119, 180),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(80, 80, 80),
];

/// Fraction of the data range to add above the curves so that a legend of `entries` lines
/// (about 14 px each, plus its frame and offset) fits above them in a plot of
/// `area_px` height (`used_px` of it taken by caption, x labels and margins).
pub fn legend_headroom(area_px: u32, used_px: u32, entries: usize) -> f64 {
    let plot = area_px.saturating_sub(used_px) as f64;
    let legend = 14.0 * entries as f64 + 18.0;
    legend / (plot - legend).max(0.25 * plot).max(1.0)
}

/// An SVG document of `size_px` (white) drawn by `draw` on its root area.
pub fn svg(
    size_px: (u32, u32),
    draw: impl FnOnce(&DrawingArea<SVGBackend, Shift>) -> Result<(), PlotError>,
) -> Result<String, PlotError> {
    let mut buf = String::new();
    {
        let root = SVGBackend::with_string(&mut buf, size_px).into_drawing_area();
        root.fill(&WHITE)?;
        draw(&root)?;
        root.present()?;
    }
    Ok(buf)
}

/// The finite range of `values` padded by 5% (at least 1e-6); `(0, 1)` without finite
/// values.
pub fn range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let pad = ((hi - lo) * 0.05).max(1e-6);
    (lo - pad, hi + pad)
}

/// The legend entry of a line series: a 20 px line in `style`.
pub fn legend_line(style: ShapeStyle) -> impl Fn((i32, i32)) -> PathElement<(i32, i32)> {
    move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style)
}

/// The legend of every labelled series, upper right, on a translucent white box.
pub fn draw_legend<'a, 'b: 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, SVGBackend<'b>, CT>,
) -> Result<(), PlotError> {
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_are_padded_and_ignore_non_finite_values() {
        assert_eq!(range([f64::NAN].into_iter()), (0.0, 1.0));
        let (lo, hi) = range([1.0, f64::INFINITY, 3.0].into_iter());
        assert!(
            (lo - 0.9).abs() < 1e-12 && (hi - 3.1).abs() < 1e-12,
            "{lo} {hi}"
        );
    }
}
