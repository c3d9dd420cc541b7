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
