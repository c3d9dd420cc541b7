//! What every figure shares: the embedded font and the drawing error, so experiment
//! figures (`report::plot`) and data figures (a task's own plots) look alike.

use plotters::style::FontStyle;

/// The font every figure uses, embedded so figures look the same on every machine.
const FONT: &[u8] = include_bytes!("../data/fonts/DejaVuSans.ttf");

/// Registers the embedded font as `sans-serif` (once per process).
pub fn register_font() {
    static ONCE: std::sync::OnceLock<()> = std::sync::OnceLock::new();
    ONCE.get_or_init(|| {
        plotters::style::register_font("sans-serif", FontStyle::Normal, FONT)
            .unwrap_or_else(|_| panic!("the embedded DejaVu Sans font is valid"));
    });
}

/// A drawing backend's error as ours.
pub fn err<E: std::fmt::Display>(e: E) -> anyhow::Error {
    anyhow::anyhow!("drawing: {e}")
}

/// Shades of one hue family per team, dark to light, distinct in print: blues and
/// greens for the learning team, reds and oranges for the other.
const TEAMS: [[plotters::style::RGBColor; 8]; 2] = {
    use plotters::style::RGBColor as C;
    [
        [
            C(31, 119, 180),
            C(23, 190, 207),
            C(44, 160, 44),
            C(8, 48, 107),
            C(107, 174, 214),
            C(0, 109, 119),
            C(116, 196, 118),
            C(65, 105, 225),
        ],
        [
            C(214, 39, 40),
            C(255, 127, 14),
            C(140, 86, 75),
            C(227, 119, 194),
            C(153, 0, 13),
            C(188, 189, 34),
            C(252, 146, 114),
            C(127, 39, 4),
        ],
    ]
};

/// The colour of the `k`-th player of a team (`learning`: the team that learns).
pub fn team_colour(learning: bool, k: usize) -> plotters::style::RGBColor {
    let family = &TEAMS[usize::from(!learning)];
    family[k % family.len()]
}

/// The x and y ranges widened so that one unit is as long on both axes on a plot of
/// `px` pixels (width, height): equal aspect, the data centred.
pub fn equal_aspect(x: (f64, f64), y: (f64, f64), px: (u32, u32)) -> ((f64, f64), (f64, f64)) {
    let (w, h) = (f64::from(px.0.max(1)), f64::from(px.1.max(1)));
    let (dx, dy) = (x.1 - x.0, y.1 - y.0);
    let widen = |r: (f64, f64), to: f64| {
        let c = (r.0 + r.1) / 2.0;
        (c - to / 2.0, c + to / 2.0)
    };
    if dx / dy > w / h {
        (x, widen(y, dx * h / w))
    } else {
        (widen(x, dy * w / h), y)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn equal_aspect_widens_the_short_axis_only() {
        let (x, y) = equal_aspect((-52.5, 52.5), (-34.0, 34.0), (1000, 400));
        assert_eq!(y, (-34.0, 34.0));
        assert!(((x.1 - x.0) / 68.0 - 2.5).abs() < 1e-12);
        let (x, y) = equal_aspect((0.0, 10.0), (0.0, 1.0), (100, 100));
        assert_eq!(x, (0.0, 10.0));
        assert!((y.1 - y.0 - 10.0).abs() < 1e-12 && (y.0 + y.1 - 1.0).abs() < 1e-12);
        assert_ne!(team_colour(true, 0), team_colour(false, 0));
        let all: std::collections::BTreeSet<_> = (0..8)
            .flat_map(|k| [team_colour(true, k), team_colour(false, k)])
            .map(|c| (c.0, c.1, c.2))
            .collect();
        assert_eq!(all.len(), 16, "no colour repeats within 8 players a team");
    }
}
