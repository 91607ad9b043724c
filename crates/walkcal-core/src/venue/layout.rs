//! The floor layouts the operator lays with white tape, and what is white where.
//!
//! - Forward and lateral walking: a straight line with short marks across it every
//!   `spacing_m` (20 cm by default). The robot follows the line and times the marks.
//! - Rotational walking: a star of `n_lines` radial lines at equal angles around the point
//!   where the robot turns in place, starting `inner_radius_m` out so the robot's own feet
//!   stand on bare floor. A line passing the camera's center column is a "mark": the turn
//!   rate is the angle between lines over the time between two crossings. A star needs no
//!   straight reference the robot must hold while turning, its lines keep the robot centerd
//!   (a line seen off the radial direction tells the robot how far it has drifted), and tape
//!   laid at known angles is easy to check with a protractor or a phone.
//!
//! Layouts can carry defects for tests and for the verification run: missing marks,
//! misplaced marks and gaps in the line.

use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;

/// Defects of a laid layout (for tests; a real floor has them by accident).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Defects {
    /// Indices of marks (or star lines) that were not laid.
    #[serde(default)]
    pub missing_marks: Vec<usize>,
    /// Marks laid off their nominal place: (index, offset along the line in m, or in rad for
    /// a star line).
    #[serde(default)]
    pub misplaced_marks: Vec<(usize, f64)>,
    /// Gaps in the line: (start along the line, length), m.
    #[serde(default)]
    pub line_gaps: Vec<(f64, f64)>,
}

/// A straight line with marks across it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StraightLayout {
    /// Number of marks.
    pub mark_count: usize,
    /// Distance between consecutive marks, m.
    pub spacing_m: f64,
    /// Line before the first mark and after the last, m.
    pub lead_m: f64,
    /// Width of the line tape, m.
    pub line_width_m: f64,
    /// Length of a mark across the line, m.
    pub mark_length_m: f64,
    /// Width of a mark along the line, m.
    pub mark_width_m: f64,
    /// Defects.
    #[serde(default)]
    pub defects: Defects,
}

impl Default for StraightLayout {
    fn default() -> Self {
        Self {
            mark_count: 16,
            spacing_m: 0.20,
            lead_m: 0.40,
            line_width_m: 0.025,
            mark_length_m: 0.12,
            mark_width_m: 0.025,
            defects: Defects::default(),
        }
    }
}

impl StraightLayout {
    /// Total length of the line, m. It runs along the world x axis from x = 0.
    pub fn length_m(&self) -> f64 {
        2.0 * self.lead_m + self.spacing_m * (self.mark_count.saturating_sub(1)) as f64
    }

    /// Where mark `k` lies along the line, m, if it was laid.
    pub fn mark_position(&self, k: usize) -> Option<f64> {
        if k >= self.mark_count || self.defects.missing_marks.contains(&k) {
            return None;
        }
        let off = self
            .defects
            .misplaced_marks
            .iter()
            .find(|(i, _)| *i == k)
            .map(|(_, o)| *o)
            .unwrap_or(0.0);
        Some(self.lead_m + k as f64 * self.spacing_m + off)
    }

    /// Nominal mark positions (as the operator was told to lay them), m.
    pub fn nominal_marks(&self) -> Vec<f64> {
        (0..self.mark_count)
            .map(|k| self.lead_m + k as f64 * self.spacing_m)
            .collect()
    }

    /// True where the floor point (x, y) is white tape.
    pub fn is_white(&self, x: f64, y: f64) -> bool {
        let len = self.length_m();
        if x < 0.0 || x > len {
            return false;
        }
        let ay = y.abs();
        if ay <= 0.5 * self.line_width_m
            && !self
                .defects
                .line_gaps
                .iter()
                .any(|&(s, l)| x >= s && x <= s + l)
        {
            return true;
        }
        if ay > 0.5 * self.mark_length_m {
            return false;
        }
        // Nearest nominal mark, then its actual position (misplacements are a few cm).
        let k = ((x - self.lead_m) / self.spacing_m).round();
        for dk in [-1.0, 0.0, 1.0] {
            let kk = k + dk;
            if kk < 0.0 {
                continue;
            }
            if let Some(m) = self.mark_position(kk as usize)
                && (x - m).abs() <= 0.5 * self.mark_width_m
            {
                return true;
            }
        }
        false
    }
}

/// A star of radial lines for rotational walking.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StarLayout {
    /// Number of lines, at equal angles.
    pub n_lines: usize,
    /// Where each line starts, m from the center.
    pub inner_radius_m: f64,
    /// Where each line ends, m from the center.
    pub outer_radius_m: f64,
    /// Width of the tape, m.
    pub line_width_m: f64,
    /// Defects (missing and misplaced lines; misplacement in rad).
    #[serde(default)]
    pub defects: Defects,
}

impl Default for StarLayout {
    fn default() -> Self {
        Self {
            n_lines: 8,
            inner_radius_m: 0.25,
            outer_radius_m: 1.0,
            line_width_m: 0.025,
            defects: Defects::default(),
        }
    }
}

impl StarLayout {
    /// Angle between neighboring lines, rad.
    pub fn spacing_rad(&self) -> f64 {
        TAU / self.n_lines as f64
    }

    /// Angle of line `k`, rad, if it was laid.
    pub fn line_angle(&self, k: usize) -> Option<f64> {
        if k >= self.n_lines || self.defects.missing_marks.contains(&k) {
            return None;
        }
        let off = self
            .defects
            .misplaced_marks
            .iter()
            .find(|(i, _)| *i == k)
            .map(|(_, o)| *o)
            .unwrap_or(0.0);
        Some(k as f64 * self.spacing_rad() + off)
    }

    /// True where the floor point (x, y) is white tape.
    pub fn is_white(&self, x: f64, y: f64) -> bool {
        let r = (x * x + y * y).sqrt();
        if r < self.inner_radius_m || r > self.outer_radius_m {
            return false;
        }
        let a = y.atan2(x).rem_euclid(TAU);
        let k = (a / self.spacing_rad()).round() as i64;
        for dk in [-1i64, 0, 1] {
            let kk = (k + dk).rem_euclid(self.n_lines as i64) as usize;
            if let Some(la) = self.line_angle(kk) {
                // Perpendicular distance from the point to the ray at angle la.
                let (s, c) = la.sin_cos();
                let along = x * c + y * s;
                let across = -x * s + y * c;
                if along > 0.0 && across.abs() <= 0.5 * self.line_width_m {
                    return true;
                }
            }
        }
        false
    }
}

/// A rectangle on the floor that covers one taped strip: the points `p` with
/// `along_lo <= (p - origin) . dir <= along_hi` and `|(p - origin) x dir| <= half_width`, with
/// `dir` a unit vector. Every white point of a layout lies in one of its strips (a strip may
/// also cover bare floor: a gap in the line, the clear center of a star), which is what lets
/// the camera skip the exact per-pixel test everywhere else.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Strip {
    /// A point on the strip's center line, m.
    pub origin: (f64, f64),
    /// Unit direction along the strip.
    pub dir: (f64, f64),
    /// Extent along `dir` from `origin`, m.
    pub along_lo: f64,
    /// Extent along `dir` from `origin`, m.
    pub along_hi: f64,
    /// Half the width across `dir`, m.
    pub half_width: f64,
    /// Every point of the strip is white (no gap in it, no clear center): the camera may
    /// then take the pixels well inside it as white without testing them.
    pub solid: bool,
}

/// A floor: one layout on an otherwise plain surface.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum Layout {
    /// A straight line with marks (forward and lateral walking).
    Straight(StraightLayout),
    /// A star of radial lines (rotational walking).
    Star(StarLayout),
}

impl Layout {
    /// True where the floor point (x, y) in world coordinates is white tape.
    pub fn is_white(&self, x: f64, y: f64) -> bool {
        match self {
            Layout::Straight(l) => l.is_white(x, y),
            Layout::Star(s) => s.is_white(x, y),
        }
    }

    /// Strips that together cover every white point of the layout (see [`Strip`]).
    pub fn strips(&self) -> Vec<Strip> {
        match self {
            Layout::Straight(l) => {
                let len = l.length_m();
                let mut v = vec![Strip {
                    origin: (0.0, 0.0),
                    dir: (1.0, 0.0),
                    along_lo: 0.0,
                    along_hi: len,
                    half_width: 0.5 * l.line_width_m,
                    solid: l.defects.line_gaps.is_empty(),
                }];
                v.extend((0..l.mark_count).filter_map(|k| {
                    let m = l.mark_position(k)?;
                    // `is_white` looks for a mark among the three nominal ones nearest a
                    // point, and only inside the line's length: a mark far off its place, or
                    // past an end, is not solid.
                    let off = m - (l.lead_m + k as f64 * l.spacing_m);
                    let inside = m - 0.5 * l.mark_width_m > 0.0 && m + 0.5 * l.mark_width_m < len;
                    Some(Strip {
                        origin: (m, 0.0),
                        dir: (0.0, 1.0),
                        along_lo: -0.5 * l.mark_length_m,
                        along_hi: 0.5 * l.mark_length_m,
                        half_width: 0.5 * l.mark_width_m,
                        solid: inside && off.abs() < 0.5 * l.spacing_m,
                    })
                }));
                v
            }
            Layout::Star(s) => (0..s.n_lines)
                .filter_map(|k| s.line_angle(k))
                .map(|a| {
                    let (sn, c) = a.sin_cos();
                    // A point of the line is at most outer_radius_m from the center, so at most
                    // that far along the line's direction.
                    Strip {
                        origin: (0.0, 0.0),
                        dir: (c, sn),
                        along_lo: 0.0,
                        along_hi: s.outer_radius_m,
                        half_width: 0.5 * s.line_width_m,
                        // The clear center and the round outer end are not in its shape.
                        solid: false,
                    }
                })
                .collect(),
        }
    }

    /// The layout used for a walk mode, with default dimensions.
    pub fn default_for(mode: crate::gait::WalkMode) -> Self {
        match mode {
            crate::gait::WalkMode::Rotational => Layout::Star(StarLayout::default()),
            _ => Layout::Straight(StraightLayout::default()),
        }
    }

    /// Distance between marks in the unit of the mode: m for a line, rad for a star.
    pub fn mark_spacing(&self) -> f64 {
        match self {
            Layout::Straight(l) => l.spacing_m,
            Layout::Star(s) => s.spacing_rad(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn straight_line_and_marks_are_white_where_laid() {
        let mut l = StraightLayout::default();
        assert!(l.is_white(0.1, 0.0));
        assert!(l.is_white(0.4, 0.05)); // mark 0, away from the line
        assert!(!l.is_white(0.5, 0.05)); // between marks, off the line
        assert!(!l.is_white(0.1, 0.3));
        l.defects.missing_marks.push(0);
        assert!(!l.is_white(0.4, 0.05));
        l.defects.misplaced_marks.push((1, 0.03));
        assert!(!l.is_white(0.6, 0.05));
        assert!(l.is_white(0.63, 0.05));
        l.defects.line_gaps.push((1.0, 0.1));
        assert!(!l.is_white(1.05, 0.0));
    }

    #[test]
    fn star_lines_are_radial() {
        let s = StarLayout::default();
        assert!(s.is_white(0.5, 0.0));
        assert!(s.is_white(0.5 * (TAU / 8.0).cos(), 0.5 * (TAU / 8.0).sin()));
        assert!(!s.is_white(0.1, 0.0)); // inside the clear center
        assert!(!s.is_white(0.5 * (TAU / 16.0).cos(), 0.5 * (TAU / 16.0).sin()));
    }
}
