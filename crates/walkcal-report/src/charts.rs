//! The report's charts, each an inline SVG drawn with plotters' SVG backend (text as SVG
//! `<text>`, no fonts needed): the speed per measurement (the paper's Fig. 3), the optimiser's
//! trace, the parameters' paths within their ranges, the response (Fig. 6), the odometry table
//! and the walk's own turn, and the localization field with true paths, estimates and
//! 2-sigma ellipses.

use crate::read::{LogReport, OdometrySession};
use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use walkcal_core::event::StageKind;
use walkcal_core::gait::PARAM_SPECS;
use walkcal_core::localize::{Field, RecomputedRun, TrackPoint};
use walkcal_core::session::state::Validation;

/// Why a chart could not be drawn (plotters' error, in words).
pub type ChartError = String;

type Area<'a> = DrawingArea<SVGBackend<'a>, Shift>;
type DrawError = plotters::drawing::DrawingAreaErrorKind<std::io::Error>;

/// Draws into an SVG of `w` x `h` pixels.
fn svg(
    w: u32,
    h: u32,
    draw: impl FnOnce(&Area) -> Result<(), DrawError>,
) -> Result<String, ChartError> {
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        draw(&root).map_err(|e| e.to_string())?;
        root.present().map_err(|e| e.to_string())?;
    }
    Ok(out)
}

/// A stage's color and short name.
pub fn stage_style(stage: StageKind) -> (RGBColor, &'static str) {
    match stage {
        StageKind::Sweep => (RGBColor(120, 120, 120), "sweep"),
        StageKind::Maximize => (RGBColor(31, 119, 180), "stage 1"),
        StageKind::Response => (RGBColor(255, 127, 14), "stage 2"),
        StageKind::Validate => (RGBColor(148, 103, 189), "validation"),
        StageKind::Odometry => (RGBColor(44, 160, 44), "odometry"),
        StageKind::Localize => (RGBColor(23, 190, 207), "localize"),
    }
}

/// The colors of sets and conditions, in order.
pub const PALETTE: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
];

const FALL: RGBColor = RGBColor(214, 39, 40);

fn hi_of(values: impl Iterator<Item = f64>, floor: f64) -> f64 {
    values.filter(|v| v.is_finite()).fold(floor, f64::max) * 1.1
}

/// The speed per measurement over robot time: each stage's measurements in its color, falls as
/// red crosses at 0, the best so far of the sweep and stage 1, and a line where each stage
/// starts.
pub fn speed_chart(r: &LogReport) -> Result<String, ChartError> {
    let s = &r.state;
    let t_hi = s
        .measurements
        .last()
        .map_or(1.0, |m| m.robot_s / 60.0)
        .max(0.1)
        * 1.02;
    let v_hi = hi_of(s.measurements.iter().map(|m| m.value), 0.05);
    let unit = r.unit();
    svg(900, 380, |root| {
        let mut c = ChartBuilder::on(root)
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(56)
            .build_cartesian_2d(0.0..t_hi, 0.0..v_hi)?;
        c.configure_mesh()
            .x_desc("robot time, min")
            .y_desc(format!("measured speed, {unit}"))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()?;
        let summary_stages = &s.stages;
        for (k, t0) in r.stage_starts_s.iter().enumerate() {
            let Some(st) = summary_stages.get(k) else {
                continue;
            };
            let (col, _) = stage_style(st.stage);
            c.draw_series(DashedLineSeries::new(
                [(t0 / 60.0, 0.0), (t0 / 60.0, v_hi)],
                4,
                4,
                col.mix(0.5).stroke_width(1),
            ))?;
        }
        let mut shown: Vec<StageKind> = Vec::new();
        for m in &s.measurements {
            if let Some(st) = m.stage
                && !shown.contains(&st)
            {
                shown.push(st);
            }
        }
        for st in shown {
            let (col, name) = stage_style(st);
            c.draw_series(
                s.measurements
                    .iter()
                    .filter(|m| m.stage == Some(st) && !m.fell)
                    .map(|m| Circle::new((m.robot_s / 60.0, m.value), 3, col.filled())),
            )?
            .label(name)
            .legend(move |(x, y)| Circle::new((x + 6, y), 3, col.filled()));
        }
        if s.measurements.iter().any(|m| m.fell) {
            c.draw_series(
                s.measurements
                    .iter()
                    .filter(|m| m.fell)
                    .map(|m| Cross::new((m.robot_s / 60.0, 0.0), 5, FALL.stroke_width(2))),
            )?
            .label("fell")
            .legend(|(x, y)| Cross::new((x + 6, y), 4, FALL.stroke_width(2)));
        }
        let mut best = f64::NEG_INFINITY;
        let mut steps: Vec<(f64, f64)> = Vec::new();
        for m in s
            .measurements
            .iter()
            .filter(|m| matches!(m.stage, Some(StageKind::Sweep | StageKind::Maximize)) && !m.fell)
        {
            let t = m.robot_s / 60.0;
            if m.value > best {
                if let Some(&(_, b)) = steps.last() {
                    steps.push((t, b));
                }
                best = m.value;
                steps.push((t, best));
            }
        }
        if let Some(&(_, b)) = steps.last() {
            let t_end = s
                .measurements
                .iter()
                .rfind(|m| matches!(m.stage, Some(StageKind::Maximize)))
                .map_or(t_hi, |m| m.robot_s / 60.0);
            steps.push((t_end, b));
            c.draw_series(LineSeries::new(steps, BLACK.stroke_width(2)))?
                .label("best measured so far (sweep, stage 1)")
                .legend(|(x, y)| {
                    PathElement::new(vec![(x, y), (x + 14, y)], BLACK.stroke_width(2))
                });
        }
        c.configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(200, 200, 200))
            .draw()?;
        Ok(())
    })
}

/// The optimiser's trace: each proposal's energy per stage (lower is better; stage 1's energy
/// is minus the speed), accepted ones filled, one panel a stage.
pub fn trace_chart(r: &LogReport) -> Result<String, ChartError> {
    let s = &r.state;
    let mut stages: Vec<usize> = s.trace.iter().map(|p| p.stage_index).collect();
    stages.dedup();
    let panels = stages.len().clamp(1, 6);
    let rows = panels.div_ceil(2) as u32;
    svg(900, 260 * rows, |root| {
        let areas = root.split_evenly((rows as usize, 2));
        for (k, &si) in stages.iter().take(6).enumerate() {
            let pts: Vec<_> = s.trace.iter().filter(|p| p.stage_index == si).collect();
            let finite: Vec<f64> = pts
                .iter()
                .map(|p| p.candidate_energy)
                .filter(|e| e.is_finite())
                .collect();
            let (lo, hi) = finite
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &e| {
                    (a.min(e), b.max(e))
                });
            if !lo.is_finite() {
                continue;
            }
            let n = pts.iter().map(|p| p.iteration).max().unwrap_or(1).max(1) as f64;
            let st = &s.stages[si];
            let (col, name) = stage_style(st.stage);
            let dot = |p: &&walkcal_core::session::state::TracePoint, e: f64| {
                let style = if p.accepted {
                    col.filled()
                } else {
                    RGBColor(170, 170, 170).stroke_width(1)
                };
                Circle::new((p.iteration as f64, e), 3, style)
            };
            let mut b = ChartBuilder::on(&areas[k]);
            b.margin(10)
                .caption(
                    format!("{name} {}", st.detail),
                    ("sans-serif", 13).into_font(),
                )
                .x_label_area_size(30)
                .y_label_area_size(64);
            if lo >= 0.0 {
                // Stage 2's energies are squared errors from 1e-6 to a fall's penalty: a log
                // axis shows them all (0 drawn at the floor).
                let floor = finite
                    .iter()
                    .copied()
                    .filter(|e| *e > 0.0)
                    .fold(f64::INFINITY, f64::min)
                    .min(hi)
                    .max(1e-12)
                    * 0.5;
                let mut c =
                    b.build_cartesian_2d(0.0..n * 1.02, (floor..hi.max(floor) * 2.0).log_scale())?;
                c.configure_mesh()
                    .x_desc("proposal")
                    .y_desc("energy (log)")
                    .y_label_formatter(&|v| format!("{v:.0e}"))
                    .light_line_style(RGBColor(235, 235, 235))
                    .draw()?;
                c.draw_series(
                    pts.iter()
                        .filter(|p| p.candidate_energy.is_finite())
                        .map(|p| dot(p, p.candidate_energy.max(floor))),
                )?;
            } else {
                let pad = ((hi - lo) * 0.08).max(1e-6);
                let mut c = b.build_cartesian_2d(0.0..n * 1.02, (lo - pad)..(hi + pad))?;
                c.configure_mesh()
                    .x_desc("proposal")
                    .y_desc("energy")
                    .light_line_style(RGBColor(235, 235, 235))
                    .draw()?;
                c.draw_series(
                    pts.iter()
                        .filter(|p| p.candidate_energy.is_finite())
                        .map(|p| dot(p, p.candidate_energy)),
                )?;
            }
        }
        Ok(())
    })
}

/// Each parameter's value per measurement, within its range (the range is the panel's
/// height).
pub fn params_chart(r: &LogReport) -> Result<String, ChartError> {
    let s = &r.state;
    let sets: Vec<(usize, [f64; 8])> = s
        .measurements
        .iter()
        .enumerate()
        .filter_map(|(i, m)| m.params.map(|p| (i + 1, std::array::from_fn(|k| p.get(k)))))
        .collect();
    let n = sets.len().max(1) as f64;
    svg(900, 440, |root| {
        let areas = root.split_evenly((2, 4));
        for (k, spec) in PARAM_SPECS.iter().enumerate() {
            let mut c = ChartBuilder::on(&areas[k])
                .margin(8)
                .caption(format!("{}, mm", spec.name), ("sans-serif", 13).into_font())
                .x_label_area_size(22)
                .y_label_area_size(40)
                .build_cartesian_2d(0.0..n + 1.0, spec.min_mm..spec.max_mm)?;
            c.configure_mesh()
                .x_labels(4)
                .y_labels(5)
                .light_line_style(RGBColor(240, 240, 240))
                .draw()?;
            c.draw_series(DashedLineSeries::new(
                [(0.0, spec.default_mm), (n + 1.0, spec.default_mm)],
                3,
                3,
                RGBColor(160, 160, 160).stroke_width(1),
            ))?;
            c.draw_series(LineSeries::new(
                sets.iter().map(|(i, p)| (*i as f64, p[k])),
                PALETTE[0].stroke_width(1),
            ))?;
        }
        Ok(())
    })
}

/// Square axes from 0 to `hi` of requested (x) against obtained (y), in `unit`.
fn requested_obtained<'a, 'b>(
    area: &'a Area<'b>,
    hi: f64,
    unit: &str,
    caption: Option<&str>,
) -> Result<ChartContext<'a, SVGBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>, DrawError>
{
    let mut b = ChartBuilder::on(area);
    b.margin(12).x_label_area_size(36).y_label_area_size(56);
    if let Some(t) = caption {
        b.caption(t, ("sans-serif", 13).into_font());
    }
    let mut c = b.build_cartesian_2d(0.0..hi, 0.0..hi)?;
    c.configure_mesh()
        .x_desc(format!("requested, {unit}"))
        .y_desc(format!("obtained, {unit}"))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()?;
    Ok(c)
}

/// The diagonal obtained = requested, dashed grey, up to `hi`.
fn diagonal(hi: f64) -> DashedLineSeries<std::array::IntoIter<(f64, f64), 2>, i32> {
    DashedLineSeries::new(
        [(0.0, 0.0), (hi, hi)],
        5,
        4,
        RGBColor(150, 150, 150).stroke_width(1),
    )
}

/// Requested against obtained (the paper's Fig. 6): each response point in its set's color,
/// both sets' means at each boundary as squares, the diagonal, and a line where one set hands
/// over to the next.
pub fn response_chart(
    r: &LogReport,
    v: &Validation,
    top: Option<f64>,
) -> Result<String, ChartError> {
    let s = &r.state;
    let unit = r.unit();
    let hi = hi_of(
        v.points
            .iter()
            .flat_map(|p| [p.requested, p.obtained])
            .chain(v.boundaries.iter().flat_map(|b| [b.0, b.1, b.2]))
            .chain(top),
        0.05,
    );
    svg(620, 520, |root| {
        let mut c = requested_obtained(root, hi, unit, None)?;
        c.draw_series(diagonal(hi))?
            .label("obtained = requested")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 14, y)], RGBColor(150, 150, 150)));
        for &(index, v_l, _) in &s.speed_intervals {
            if index > 0 {
                c.draw_series(LineSeries::new(
                    [(v_l, 0.0), (v_l, hi)],
                    RGBColor(200, 80, 200).mix(0.6).stroke_width(1),
                ))?;
            }
        }
        let sets: Vec<Option<usize>> = {
            let mut v: Vec<Option<usize>> = v.points.iter().map(|p| p.set).collect();
            v.sort();
            v.dedup();
            v
        };
        for set in sets {
            let col = PALETTE[set.unwrap_or(0) % PALETTE.len()];
            c.draw_series(LineSeries::new(
                v.points
                    .iter()
                    .filter(|p| p.set == set)
                    .map(|p| (p.requested, p.obtained)),
                col.stroke_width(2),
            ))?;
            c.draw_series(
                v.points
                    .iter()
                    .filter(|p| p.set == set)
                    .map(|p| Circle::new((p.requested, p.obtained), 4, col.filled())),
            )?
            .label(set.map_or("set".to_string(), |k| format!("set {k}")))
            .legend(move |(x, y)| Circle::new((x + 6, y), 4, col.filled()));
        }
        if !v.boundaries.is_empty() {
            let sq = |x: f64, y: f64| {
                EmptyElement::at((x, y)) + Rectangle::new([(-4, -4), (4, 4)], BLACK.stroke_width(1))
            };
            c.draw_series(
                v.boundaries
                    .iter()
                    .flat_map(|&(x, below, above)| [sq(x, below), sq(x, above)]),
            )?
            .label("both sets at a boundary (means)")
            .legend(|(x, y)| Rectangle::new([(x + 2, y - 4), (x + 10, y + 4)], BLACK));
        }
        c.configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(200, 200, 200))
            .draw()?;
        Ok(())
    })
}

/// The odometry table: each row's mean with its +-1 sd and every measurement beside it, the
/// diagonal; and the walk's own turn per row with its sd.
pub fn odometry_chart(o: &OdometrySession, unit: &str) -> Result<String, ChartError> {
    let Some(t) = &o.table else {
        return Err("no odometry measurements".into());
    };
    let hi = hi_of(
        t.rows
            .iter()
            .flat_map(|r| [r.requested, r.mean + r.stdev])
            .chain(o.measurements.iter().map(|m| m.1)),
        0.05,
    );
    let turn = o.table_logged;
    let w = if turn { 900 } else { 520 };
    svg(w, 420, |root| {
        let (left, right) = if turn {
            root.split_horizontally(500)
        } else {
            root.split_horizontally(w)
        };
        let mut c = requested_obtained(&left, hi, unit, Some("obtained against requested"))?;
        c.draw_series(diagonal(hi))?;
        // A row's mean with +-1 sd at its request.
        let bar = |x: f64, mean: f64, sd: f64, col: RGBColor| {
            ErrorBar::new_vertical(x, mean - sd, mean, mean + sd, col.filled(), 8)
        };
        c.draw_series(
            t.rows
                .iter()
                .map(|r| bar(r.requested, r.mean, r.stdev, PALETTE[2])),
        )?;
        // Every measurement over its row's bar, a little to the right of it.
        let dx = 0.012 * hi;
        c.draw_series(
            o.measurements
                .iter()
                .filter(|m| !m.2 && m.1 > 0.0)
                .map(|m| Circle::new((m.0 + dx, m.1), 2, RGBColor(110, 110, 110).filled())),
        )?;
        if turn {
            let lim = hi_of(
                t.rows
                    .iter()
                    .map(|r| r.yaw_drift_radps.abs() + r.yaw_drift_stdev_radps),
                0.01,
            );
            let x_hi = t.rows.iter().map(|r| r.requested).fold(0.0, f64::max) * 1.1;
            let mut c = ChartBuilder::on(&right)
                .margin(12)
                .caption("the walk's own turn", ("sans-serif", 13).into_font())
                .x_label_area_size(36)
                .y_label_area_size(56)
                .build_cartesian_2d(0.0..x_hi.max(1e-3), -lim..lim)?;
            c.configure_mesh()
                .x_desc(format!("requested, {unit}"))
                .y_desc("own turn, rad/s")
                .light_line_style(RGBColor(235, 235, 235))
                .draw()?;
            c.draw_series(LineSeries::new(
                [(0.0, 0.0), (x_hi, 0.0)],
                RGBColor(150, 150, 150),
            ))?;
            c.draw_series(t.rows.iter().map(|r| {
                bar(
                    r.requested,
                    r.yaw_drift_radps,
                    r.yaw_drift_stdev_radps,
                    PALETTE[4],
                )
            }))?;
        }
        Ok(())
    })
}

/// Every third step of a track and its last (a line of a few hundred points looks the same,
/// and the file stays small).
fn thinned(track: &[TrackPoint]) -> impl Iterator<Item = &TrackPoint> + Clone {
    let last = track.len().saturating_sub(1);
    track
        .iter()
        .enumerate()
        .filter(move |(k, _)| k % 3 == 0 || *k == last)
        .map(|(_, p)| p)
}

/// One trajectory on the field: every run's true path thin, the first seed's truth (solid)
/// and estimate (dashed) of each condition in its color ([`PALETTE`] in `conditions`' order;
/// the legend is the document's), with 2-sigma ellipses of the estimate a dozen times along;
/// the field's outline and its landmarks.
pub fn field_chart(
    field: &Field,
    conditions: &[&str],
    runs: &[&RecomputedRun],
) -> Result<String, ChartError> {
    let (mut x0, mut x1) = (-0.5 * field.length_m, 0.5 * field.length_m);
    let (mut y0, mut y1) = (-0.5 * field.width_m, 0.5 * field.width_m);
    for r in runs {
        for p in &r.track {
            for q in [p.truth, p.estimate] {
                if q[0].is_finite() && q[1].is_finite() {
                    x0 = x0.min(q[0]);
                    x1 = x1.max(q[0]);
                    y0 = y0.min(q[1]);
                    y1 = y1.max(q[1]);
                }
            }
        }
    }
    let (x0, x1, y0, y1) = (x0 - 0.3, x1 + 0.3, y0 - 0.3, y1 + 0.3);
    let w = 860u32;
    let plot_w = (w - 80) as f64;
    let h = ((plot_w * (y1 - y0) / (x1 - x0)) as u32 + 70).clamp(200, 1400);
    svg(w, h, |root| {
        let mut c = ChartBuilder::on(root)
            .margin(10)
            .x_label_area_size(30)
            .y_label_area_size(44)
            .build_cartesian_2d(x0..x1, y0..y1)?;
        c.configure_mesh()
            .x_desc("x, m")
            .y_desc("y, m")
            .light_line_style(RGBColor(240, 240, 240))
            .draw()?;
        let (fl, fw) = (0.5 * field.length_m, 0.5 * field.width_m);
        c.draw_series(std::iter::once(Rectangle::new(
            [(-fl, -fw), (fl, fw)],
            RGBColor(60, 140, 60).stroke_width(2),
        )))?;
        c.draw_series(field.landmarks.iter().map(|l| {
            EmptyElement::at((l.x_m, l.y_m))
                + TriangleMarker::new((0, 0), 6, BLACK.filled())
                + Text::new(l.name.clone(), (8, -4), ("sans-serif", 11).into_font())
        }))?;
        for r in runs {
            c.draw_series(LineSeries::new(
                thinned(&r.track).map(|p| (p.truth[0], p.truth[1])),
                RGBColor(190, 190, 190).stroke_width(1),
            ))?;
        }
        for (k, cond) in conditions.iter().enumerate() {
            let Some(run) = runs
                .iter()
                .filter(|r| r.condition == *cond)
                .min_by_key(|r| r.seed)
            else {
                continue;
            };
            let col = PALETTE[k % PALETTE.len()];
            c.draw_series(LineSeries::new(
                thinned(&run.track).map(|p| (p.truth[0], p.truth[1])),
                col.stroke_width(2),
            ))?;
            c.draw_series(DashedLineSeries::new(
                thinned(&run.track).map(|p| (p.estimate[0], p.estimate[1])),
                5,
                3,
                col.stroke_width(1),
            ))?;
            let every = (run.track.len() / 12).max(1);
            for p in run.track.iter().step_by(every) {
                c.draw_series(std::iter::once(PathElement::new(
                    walkcal_core::localize::ellipse_2sigma(
                        p.estimate[0],
                        p.estimate[1],
                        p.cov_xy,
                        32,
                    ),
                    col.mix(0.7).stroke_width(1),
                )))?;
            }
        }
        Ok(())
    })
}
