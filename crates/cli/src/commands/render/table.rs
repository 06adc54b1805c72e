//! The table a stepwise render prints, a row a step.
use crescendo_film::compare::Comparison;
use crescendo_session::StepReport;

/// The table `render --steps` prints, a row a step: the header and the rows
/// take their widths from one list.
pub struct StepTable {
    pub params_width: usize,
    /// Whether the PSNR and FLIP columns are shown.
    pub quality: bool,
}

impl StepTable {
    /// Every column but `params` (the second), with its width; all right-aligned.
    const COLUMNS: [(&'static str, usize); 17] = [
        ("step", 4),
        ("ms", 9),
        ("eye", 9),
        ("reflected", 9),
        ("transmit", 9),
        ("shadow", 9),
        ("retraced", 9),
        ("overhead", 9),
        ("held", 9),
        ("points", 8),
        ("cells", 7),
        ("split", 7),
        ("incl", 6),
        ("sent", 6),
        ("stop", 6),
        ("psnr", 8),
        ("flip", 7),
    ];

    pub fn header(&self) -> String {
        self.line("params", Self::COLUMNS.map(|(name, _)| name.to_string()))
    }

    pub fn row(&self, r: &StepReport, quality: Option<Comparison>) -> String {
        let (psnr, flip) =
            quality.map_or((String::new(), String::new()), |c| (format!("{:.2}", c.psnr), format!("{:.4}", c.flip)));
        let cells = [
            r.index.to_string(),
            format!("{:.1}", r.elapsed.as_secs_f64() * 1e3),
            r.rays.eye.to_string(),
            r.rays.reflected.to_string(),
            r.rays.transmitted.to_string(),
            r.rays.shadow.to_string(),
            r.rays.retraced.to_string(),
            format!("{:.2}%", r.overhead_relative() * 100.0),
            r.reuse_held.to_string(),
            format!("{:.2}%", r.points_fraction * 100.0),
            r.cells.to_string(),
            r.refinement.cells_split.to_string(),
            r.refinement.inclusion_splits.to_string(),
            r.refinement.secondary_splits.to_string(),
            r.auto.map_or("-", |a| a.stopped.as_str()).to_string(),
            psnr,
            flip,
        ];
        self.line(&r.params_in_force().to_string(), cells)
    }

    fn line(&self, params: &str, cells: [String; 17]) -> String {
        let shown = if self.quality { cells.len() } else { cells.len() - 2 };
        let mut line = format!("{:>4} {:<w$}", cells[0], params, w = self.params_width);
        for (cell, (_, width)) in cells.iter().zip(Self::COLUMNS).take(shown).skip(1) {
            line += &format!(" {cell:>width$}");
        }
        line
    }
}
