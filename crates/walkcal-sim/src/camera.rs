//! The on-board camera and the robot's vision.
//!
//! The camera sits in the head (ERS-7: 208 x 160 px, 56.9 x 45.2 degrees, 30 frames/s) and is
//! posed by the simulated trunk, so gait bob and sway move the view. Each frame is rendered by
//! casting a ray through every pixel onto the floor and asking the layout whether that point is
//! white tape: the result is the binary image a color-segmenting vision would produce. Noise is
//! added as a camera has it: a few flipped pixels per frame and, now and then, a false white blob.
//!
//! The vision then works on that image only, with the robot's *nominal* idea of where its camera
//! is (stance height and pitch from its walk parameters, not the true, bobbing pose): it fits the
//! visible line (offset and angle in the view frame), detects a mark passing a fixed image row,
//! and reports line runs crossing the center column (star layout).

use super::body::Pose;
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::RngExt;
use rand::rngs::StdRng;
use walkcal_core::venue::layout::Layout;

/// Camera intrinsics, mount and noise.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CameraConfig {
    /// Image width, px.
    pub width_px: usize,
    /// Image height, px.
    pub height_px: usize,
    /// Horizontal field of view, rad.
    pub hfov_rad: f64,
    /// Vertical field of view, rad.
    pub vfov_rad: f64,
    /// Frames per second.
    pub fps: f64,
    /// Neck position in the trunk frame, m.
    pub neck_m: [f64; 3],
    /// Camera position relative to the neck, in the panned head frame, m.
    pub head_m: [f64; 3],
    /// Downward tilt of the head, rad.
    pub tilt_rad: f64,
    /// Image row (from the top) where marks are timed.
    pub mark_row_px: usize,
    /// Marks are tracked within this many rows either side of the mark row (more than the gait
    /// bob moves a mark in the image, far less than the mark spacing).
    pub mark_clear_rows: usize,
    /// Pixels flipped at random per frame.
    pub flipped_px_per_frame: usize,
    /// Probability per frame of a false white blob.
    pub false_blob_prob: f64,
}

impl Default for CameraConfig {
    fn default() -> Self {
        Self {
            width_px: 208,
            height_px: 160,
            hfov_rad: 56.9_f64.to_radians(),
            vfov_rad: 45.2_f64.to_radians(),
            fps: 30.0,
            neck_m: [0.10, 0.0, 0.075],
            head_m: [0.05, 0.0, 0.025],
            tilt_rad: 35.0_f64.to_radians(),
            mark_row_px: 112,
            mark_clear_rows: 15,
            flipped_px_per_frame: 40,
            false_blob_prob: 0.03,
        }
    }
}

impl CameraConfig {
    /// Focal lengths (fx, fy), px.
    pub(crate) fn focal_px(&self) -> (f64, f64) {
        (
            0.5 * self.width_px as f64 / (0.5 * self.hfov_rad).tan(),
            0.5 * self.height_px as f64 / (0.5 * self.vfov_rad).tan(),
        )
    }

    /// Camera pose in the trunk frame for a head pan angle (rad, positive to the left) and
    /// the default head tilt. The camera looks along its local +x; image u grows along -y,
    /// v along -z.
    pub fn mount(&self, pan_rad: f64) -> Isometry3<f64> {
        self.mount_tilted(pan_rad, self.tilt_rad)
    }

    /// Camera pose in the trunk frame for a head pan and a head tilt relative to the trunk
    /// (rad, positive looks down).
    pub(crate) fn mount_tilted(&self, pan_rad: f64, tilt_rad: f64) -> Isometry3<f64> {
        let pan = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), pan_rad);
        let tilt = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), tilt_rad);
        let head = pan * Vector3::new(self.head_m[0], self.head_m[1], self.head_m[2]);
        let t = Vector3::new(self.neck_m[0], self.neck_m[1], self.neck_m[2]) + head;
        Isometry3::from_parts(Translation3::from(t), pan * tilt)
    }

    /// Ray direction of pixel (u, v) (pixel centers) in the camera frame.
    pub fn ray(&self, u: f64, v: f64) -> Vector3<f64> {
        let (fx, fy) = self.focal_px();
        let cx = 0.5 * self.width_px as f64;
        let cy = 0.5 * self.height_px as f64;
        Vector3::new(1.0, -(u + 0.5 - cx) / fx, -(v + 0.5 - cy) / fy)
    }
}

/// A binary (white / not white) image.
#[derive(Debug, Clone, PartialEq)]
pub struct Image {
    /// Width, px.
    pub width: usize,
    /// Height, px.
    pub height: usize,
    /// Row-major pixels, true = white.
    pub white: Vec<bool>,
}

impl Image {
    /// An all-black image.
    pub fn new(width: usize, height: usize) -> Self {
        Self {
            width,
            height,
            white: vec![false; width * height],
        }
    }

    /// Pixel (u, v).
    pub fn get(&self, u: usize, v: usize) -> bool {
        self.white[v * self.width + u]
    }

    /// White runs of row `v` as half-open pixel ranges, with gaps of up to `bridge` black
    /// pixels closed and runs shorter than `min_len` dropped.
    pub fn runs(&self, v: usize, bridge: usize, min_len: usize) -> Vec<(usize, usize)> {
        let row = &self.white[v * self.width..(v + 1) * self.width];
        let mut runs: Vec<(usize, usize)> = Vec::new();
        let mut u = 0;
        while u < row.len() {
            if row[u] {
                let s = u;
                while u < row.len() && row[u] {
                    u += 1;
                }
                match runs.last_mut() {
                    Some(last) if s - last.1 <= bridge => last.1 = u,
                    _ => runs.push((s, u)),
                }
            } else {
                u += 1;
            }
        }
        runs.retain(|r| r.1 - r.0 >= min_len);
        runs
    }

    /// The image as text, `#` for white (for debugging and tests).
    pub fn to_ascii(&self, step: usize) -> String {
        let mut s = String::new();
        for v in (0..self.height).step_by(step) {
            for u in (0..self.width).step_by(step) {
                s.push(if self.get(u, v) { '#' } else { '.' });
            }
            s.push('\n');
        }
        s
    }
}

/// Renders the floor as the camera at `camera_world` sees it.
///
/// The result is exactly [`render_per_pixel`]'s, pixel for pixel, at a fraction of its cost:
/// an image row is the image of a straight line on the floor, so the pixels of a row that can
/// fall on one of the layout's taped strips ([`Layout::strips`]) form an interval that follows
/// from the strip's four edges in closed form. Only the pixels of those intervals, widened by
/// one pixel and a margin far above rounding, can be white; of those, the pixels two pixels or
/// more inside a strip that is white all over are white, and the rest are given the exact
/// per-pixel test. Every other pixel is bare floor.
pub fn render(cfg: &CameraConfig, camera_world: &Pose, layout: &Layout, img: &mut Image) {
    let o = camera_world.translation.vector;
    if o.z <= 0.0 {
        // A camera at or below the floor (a robot fallen through it): the closed form assumes
        // rays that meet the floor in front of the camera.
        render_per_pixel(cfg, camera_world, layout, img);
        return;
    }
    let (fx, _) = cfg.focal_px();
    let r = camera_world.rotation;
    let du = r * Vector3::new(0.0, -1.0 / fx, 0.0);
    let strips = layout.strips();
    let w = cfg.width_px;
    let mut ranges: Vec<(usize, usize)> = Vec::with_capacity(strips.len());
    let mut known = vec![false; w];
    for v in 0..cfg.height_px {
        let d0 = r * cfg.ray(0.0, v as f64);
        let row = &mut img.white[v * w..(v + 1) * w];
        row.fill(false);
        known.fill(false);
        ranges.clear();
        for s in &strips {
            if let Some((range, sure)) = strip_pixels(s, &o, &d0, &du, w) {
                ranges.push(range);
                if let Some((a, b)) = sure {
                    row[a..b].fill(true);
                    known[a..b].fill(true);
                }
            }
        }
        ranges.sort_unstable();
        let mut next = 0;
        for &(a, b) in &ranges {
            for u in a.max(next)..b {
                if !known[u] {
                    row[u] = pixel_is_white(&o, &d0, &du, u, layout);
                }
            }
            next = next.max(b);
        }
    }
}

/// The exact test of one pixel: the ray through it meets the floor (within 6 m) on tape.
#[inline]
fn pixel_is_white(
    o: &Vector3<f64>,
    d0: &Vector3<f64>,
    du: &Vector3<f64>,
    u: usize,
    layout: &Layout,
) -> bool {
    let d = d0 + du * u as f64;
    if d.z < -1e-6 {
        let t = -o.z / d.z;
        t < 6.0 && layout.is_white(o.x + t * d.x, o.y + t * d.y)
    } else {
        false
    }
}

/// For a row (rays `d0 + u du` from `o`, `o.z > 0`) and a strip `s`: the half-open range of
/// pixels `u` whose floor point may lie on the strip, and, for a solid strip, the range of
/// those that surely do; `None` if none may. Each of the strip's edges and the ray's "meets
/// the floor ahead" conditions is a linear inequality in `u` once multiplied by the ray's
/// (negative) vertical component. For the first range each is relaxed by a slack far above
/// rounding and the range widened by one pixel either side; for the second each is kept
/// strict and the range narrowed by two pixels either side.
#[allow(clippy::type_complexity)]
fn strip_pixels(
    s: &walkcal_core::venue::layout::Strip,
    o: &Vector3<f64>,
    d0: &Vector3<f64>,
    du: &Vector3<f64>,
    width: usize,
) -> Option<((usize, usize), Option<(usize, usize)>)> {
    let last = (width - 1) as f64;
    // Candidate range [lo, hi] and sure range [slo, shi] of real u; g0 + g1 u >= 0 must hold.
    let (mut lo, mut hi) = (0.0_f64, last);
    let (mut slo, mut shi) = (0.0_f64, last);
    let mut keep = |g0: f64, g1: f64| {
        let slack = 1e-9 * (g0.abs() + g1.abs() * width as f64 + 1e-3);
        for (g0, lo, hi) in [(g0 + slack, &mut lo, &mut hi), (g0, &mut slo, &mut shi)] {
            if g1 > 0.0 {
                *lo = lo.max(-g0 / g1);
            } else if g1 < 0.0 {
                *hi = hi.min(-g0 / g1);
            } else if g0 < 0.0 {
                *hi = -1.0;
            }
        }
    };
    // The ray points down: the exact test needs dz < -1e-6, i.e. -1e-6 - dz > 0.
    keep(-1e-6 - d0.z, -du.z);
    // Within 6 m of the camera: -o.z - 6 dz > 0.
    keep(-o.z - 6.0 * d0.z, -6.0 * du.z);
    // A half-plane a x + b y <= c of the floor point p = o + t d, t = -o.z / d.z > 0:
    // multiplied by d.z < 0 it reads (a o.x + b o.y - c) d.z - o.z (a d.x + b d.y) >= 0.
    let mut half_plane = |a: f64, b: f64, c: f64| {
        let k = a * o.x + b * o.y - c;
        keep(
            k * d0.z - o.z * (a * d0.x + b * d0.y),
            k * du.z - o.z * (a * du.x + b * du.y),
        );
    };
    let (dx, dy) = s.dir;
    let along0 = dx * s.origin.0 + dy * s.origin.1;
    let across0 = -dy * s.origin.0 + dx * s.origin.1;
    half_plane(-dx, -dy, -(along0 + s.along_lo));
    half_plane(dx, dy, along0 + s.along_hi);
    half_plane(-dy, dx, across0 + s.half_width);
    half_plane(dy, -dx, -(across0 - s.half_width));
    if lo.is_nan() || hi.is_nan() || lo > hi {
        return None;
    }
    let a = (lo.floor() - 1.0).max(0.0) as usize;
    let b = ((hi.ceil() + 2.0).min(width as f64)) as usize;
    if a >= b {
        return None;
    }
    let sure = (s.solid && slo + 2.0 <= shi - 2.0).then(|| {
        let sa = ((slo.ceil() + 2.0).max(0.0) as usize).max(a);
        let sb = ((shi.floor() - 1.0).min(width as f64) as usize).min(b);
        (sa, sb)
    });
    Some(((a, b), sure.filter(|(sa, sb)| sa < sb)))
}

/// Renders the floor by casting the ray of every pixel onto it and asking the layout whether
/// that point is tape: the definition [`render`] reproduces exactly (kept for tests).
pub fn render_per_pixel(cfg: &CameraConfig, camera_world: &Pose, layout: &Layout, img: &mut Image) {
    let (fx, _) = cfg.focal_px();
    let o = camera_world.translation.vector;
    let r = camera_world.rotation;
    let du = r * Vector3::new(0.0, -1.0 / fx, 0.0);
    for v in 0..cfg.height_px {
        let d0 = r * cfg.ray(0.0, v as f64);
        for u in 0..cfg.width_px {
            img.white[v * cfg.width_px + u] = pixel_is_white(&o, &d0, &du, u, layout);
        }
    }
}

/// Adds camera noise: flipped pixels and, sometimes, a false white blob.
pub(crate) fn add_noise(cfg: &CameraConfig, img: &mut Image, rng: &mut StdRng) {
    for _ in 0..cfg.flipped_px_per_frame {
        let i = rng.random_range(0..img.white.len());
        img.white[i] = !img.white[i];
    }
    if rng.random_bool(cfg.false_blob_prob.clamp(0.0, 1.0)) {
        let cu = rng.random_range(0.0..img.width as f64);
        let cv = rng.random_range(0.0..img.height as f64);
        let ru = rng.random_range(3.0..22.0);
        let rv = rng.random_range(2.0..10.0);
        let (u0, u1) = (
            (cu - ru).max(0.0) as usize,
            ((cu + ru) as usize).min(img.width - 1),
        );
        let (v0, v1) = (
            (cv - rv).max(0.0) as usize,
            ((cv + rv) as usize).min(img.height - 1),
        );
        for v in v0..=v1 {
            for u in u0..=u1 {
                let (a, b) = ((u as f64 - cu) / ru, (v as f64 - cv) / rv);
                if a * a + b * b <= 1.0 {
                    img.white[v * img.width + u] = true;
                }
            }
        }
    }
}

/// The line as the vision sees it, in the view frame: origin on the floor under the trunk
/// center, x along the head's pan direction, y to its left.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LineFit {
    /// Signed distance of the line from the view origin along y, m (positive: line is left).
    pub offset_m: f64,
    /// Angle of the line relative to the view x axis, rad (positive: counter-clockwise).
    pub angle_rad: f64,
    /// Nearest visible line point along x, m.
    pub near_m: f64,
    /// Farthest visible line point along x, m.
    pub far_m: f64,
    /// Number of image rows that contributed.
    pub rows: usize,
    /// The line visibly ends inside the image: continued upwards, it would still be in view,
    /// but the floor there is bare. (A line that leaves through the image border does not end.)
    pub end_in_view: bool,
}

/// What the vision reports for one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Observation {
    /// Frame time, s of robot time.
    pub t_s: f64,
    /// The tracked line, if seen.
    pub line: Option<LineFit>,
    /// A mark (wide white run on the line) lies on the mark row.
    pub mark_on_row: bool,
    /// Image row (center) of the mark nearest the mark row, if one lies within
    /// `mark_clear_rows` of it. Rows grow downwards: a mark the robot walks towards moves down.
    pub nearest_mark_row: Option<f64>,
    /// Centers (px) of line-like runs on the mark row.
    pub row_runs_px: Vec<f64>,
}

/// The vision pipeline, with the little state it keeps between frames.
#[derive(Debug, Clone)]
pub(crate) struct Vision {
    cfg: CameraConfig,
    last_offset_m: f64,
    last_angle_rad: f64,
}

/// Ground width above which a white run is a mark, not the line, m.
const MARK_MIN_WIDTH_M: f64 = 0.06;
/// Ground width below which a run can be the line, m.
const LINE_MAX_WIDTH_M: f64 = 0.05;

impl Vision {
    /// A fresh vision for this camera.
    pub fn new(cfg: CameraConfig) -> Self {
        Self {
            cfg,
            last_offset_m: 0.0,
            last_angle_rad: 0.0,
        }
    }

    /// Forgets the tracked line (after a turn or a search).
    pub(crate) fn reset_track(&mut self) {
        self.last_offset_m = 0.0;
        self.last_angle_rad = 0.0;
    }

    /// Analyzes one frame. `camera_nominal` is the camera pose the robot believes it has, in its
    /// floor frame (origin on the floor under the trunk center); `pan_rad` is the head pan.
    pub fn observe(
        &mut self,
        t_s: f64,
        img: &Image,
        camera_nominal: &Isometry3<f64>,
        pan_rad: f64,
    ) -> Observation {
        let cfg = self.cfg;
        let unpan = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -pan_rad);
        // Floor point (view frame) of a pixel, or None above the horizon.
        let ground = |u: f64, v: f64| -> Option<(f64, f64)> {
            let d = camera_nominal.rotation * cfg.ray(u, v);
            let o = camera_nominal.translation.vector;
            if d.z >= -1e-6 {
                return None;
            }
            let t = -o.z / d.z;
            let p = unpan * Point3::from(o + d * t);
            Some((p.x, p.y))
        };
        // Every white run of every other row (and every row of the timing band), on the floor.
        struct Run {
            row: usize,
            u_px: f64,
            x: f64,
            y: f64,
            width: f64,
        }
        let band = cfg.mark_row_px.saturating_sub(2)..=cfg.mark_row_px + 2;
        let mut runs: Vec<Run> = Vec::new();
        for v in 0..cfg.height_px {
            if v % 2 != 0 && !band.contains(&v) {
                continue;
            }
            for (a, b) in img.runs(v, 2, 2) {
                let (Some(pa), Some(pb)) =
                    (ground(a as f64, v as f64), ground(b as f64 - 1.0, v as f64))
                else {
                    continue;
                };
                runs.push(Run {
                    row: v,
                    u_px: 0.5 * (a + b) as f64,
                    x: 0.5 * (pa.0 + pb.0),
                    y: 0.5 * (pa.1 + pb.1),
                    width: ((pa.0 - pb.0).powi(2) + (pa.1 - pb.1).powi(2)).sqrt(),
                });
            }
        }
        let pts: Vec<(f64, f64)> = runs
            .iter()
            .filter(|r| r.row % 2 == 0 && r.width < LINE_MAX_WIDTH_M)
            .map(|r| (r.x, r.y))
            .collect();
        let prior = (
            self.last_offset_m,
            self.last_angle_rad.tan().clamp(-3.0, 3.0),
        );
        let line = best_line(&pts, prior).map(|(a, b, used)| {
            let near = used.iter().map(|p| p.0).fold(f64::INFINITY, f64::min);
            let far = used.iter().map(|p| p.0).fold(f64::NEG_INFINITY, f64::max);
            LineFit {
                offset_m: a,
                angle_rad: b.atan(),
                near_m: near,
                far_m: far,
                rows: used.len(),
                end_in_view: false,
            }
        });
        let line = line.map(|mut l| {
            // The line in the image, u = c + d v, from the runs that lie on it.
            let b = l.angle_rad.tan();
            let on: Vec<(f64, f64)> = runs
                .iter()
                .filter(|r| {
                    r.row % 2 == 0
                        && r.width < LINE_MAX_WIDTH_M
                        && (r.y - l.offset_m - b * r.x).abs() < 0.02
                })
                .map(|r| (r.row as f64, r.u_px))
                .collect();
            if let (Some((c, d)), Some(top)) =
                (fit(&on), on.iter().map(|p| p.0).min_by(f64::total_cmp))
            {
                let margin = 6.0;
                let bare_rows = (0..top as usize)
                    .step_by(2)
                    .filter(|&v| {
                        let u = c + d * v as f64;
                        if u <= margin || u >= cfg.width_px as f64 - margin {
                            return false;
                        }
                        let lo = (u - 8.0).max(0.0) as usize;
                        let hi = ((u + 8.0) as usize).min(cfg.width_px - 1);
                        !(lo..=hi).any(|uu| img.get(uu, v))
                    })
                    .count();
                l.end_in_view = bare_rows >= 5;
            }
            l
        });
        let on_line = |r: &Run| match &line {
            Some(l) => (r.y - l.offset_m - l.angle_rad.tan() * r.x).abs() < 0.04,
            None => false,
        };
        let mark_on_row = runs
            .iter()
            .any(|r| band.contains(&r.row) && r.width >= MARK_MIN_WIDTH_M && on_line(r));
        let near = cfg.mark_row_px.saturating_sub(cfg.mark_clear_rows)
            ..=cfg.mark_row_px + cfg.mark_clear_rows;
        let mark_rows: Vec<f64> = runs
            .iter()
            .filter(|r| near.contains(&r.row) && r.width >= MARK_MIN_WIDTH_M && on_line(r))
            .map(|r| r.row as f64)
            .collect();
        let row0 = cfg.mark_row_px as f64;
        let nearest_mark_row = mark_rows
            .iter()
            .copied()
            .min_by(|a, b| (a - row0).abs().total_cmp(&(b - row0).abs()))
            .map(|c| {
                let near: Vec<f64> = mark_rows
                    .iter()
                    .copied()
                    .filter(|r| (r - c).abs() <= 4.0)
                    .collect();
                near.iter().sum::<f64>() / near.len() as f64
            });
        let row_runs_px: Vec<f64> = runs
            .iter()
            .filter(|r| r.row == cfg.mark_row_px && r.width < LINE_MAX_WIDTH_M)
            .map(|r| r.u_px)
            .collect();
        if let Some(l) = &line {
            self.last_offset_m = l.offset_m;
            self.last_angle_rad = l.angle_rad;
        }
        Observation {
            t_s,
            line,
            mark_on_row,
            nearest_mark_row,
            row_runs_px,
        }
    }
}

/// Least-squares fit y = a + b x.
fn fit(pts: &[(f64, f64)]) -> Option<(f64, f64)> {
    let n = pts.len() as f64;
    if pts.len() < 2 {
        return None;
    }
    let (sx, sy) = pts.iter().fold((0.0, 0.0), |s, p| (s.0 + p.0, s.1 + p.1));
    let (mx, my) = (sx / n, sy / n);
    let (mut sxx, mut sxy) = (0.0, 0.0);
    for p in pts {
        sxx += (p.0 - mx) * (p.0 - mx);
        sxy += (p.0 - mx) * (p.1 - my);
    }
    if sxx < 1e-6 {
        return None;
    }
    let b = sxy / sxx;
    Some((my - b * mx, b))
}

/// A fitted floor line y = a + b x and its inlier points.
type FittedLine = (f64, f64, Vec<(f64, f64)>);

/// Inliers of y = a + b x within `tol` m.
fn inliers(pts: &[(f64, f64)], a: f64, b: f64, tol: f64) -> Vec<(f64, f64)> {
    pts.iter()
        .copied()
        .filter(|p| (p.1 - a - b * p.0).abs() < tol * (1.0 + b * b).sqrt())
        .collect()
}

/// Refines a line hypothesis: inliers at 4 cm, refit, inliers at 2 cm, refit.
fn refine(pts: &[(f64, f64)], a: f64, b: f64) -> Option<FittedLine> {
    let first = inliers(pts, a, b, 0.04);
    let (a1, b1) = fit(&first)?;
    let kept = inliers(pts, a1, b1, 0.02);
    let (a2, b2) = fit(&kept)?;
    let kept = inliers(pts, a2, b2, 0.02);
    Some((a2, b2, kept))
}

/// The line with most support among the floor points: first the one tracked from the last
/// frame, then hypotheses through pairs of points (a deterministic RANSAC); needs 5 rows.
fn best_line(pts: &[(f64, f64)], prior: (f64, f64)) -> Option<FittedLine> {
    const MIN_ROWS: usize = 5;
    if pts.len() < MIN_ROWS {
        return None;
    }
    let mut best = refine(pts, prior.0, prior.1).filter(|r| r.2.len() >= MIN_ROWS);
    // A tracked line that explains most points is kept; otherwise search.
    let good = |n: usize| n * 2 >= pts.len() && n >= 12;
    if best.as_ref().is_some_and(|b| good(b.2.len())) {
        return best;
    }
    let n = pts.len();
    let stride = (n / 12).max(1);
    for i in (0..n).step_by(stride) {
        for j in (i + 1..n).step_by(stride) {
            let (p, q) = (pts[i], pts[j]);
            if (q.0 - p.0).abs() < 0.1 {
                continue;
            }
            let b = (q.1 - p.1) / (q.0 - p.0);
            let a = p.1 - b * p.0;
            if let Some(c) = refine(pts, a, b)
                && c.2.len() >= MIN_ROWS
                && best.as_ref().is_none_or(|bst| c.2.len() > bst.2.len())
            {
                best = Some(c);
            }
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use walkcal_core::venue::layout::StraightLayout;

    fn camera_at(x: f64, y: f64, yaw: f64, cfg: &CameraConfig) -> Pose {
        let trunk = Isometry3::from_parts(
            Translation3::new(x, y, 0.12),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
        );
        trunk * cfg.mount(0.0)
    }

    #[test]
    fn a_straight_line_is_seen_with_its_offset_and_angle() {
        let cfg = CameraConfig::default();
        let layout = Layout::Straight(StraightLayout::default());
        let mut img = Image::new(cfg.width_px, cfg.height_px);
        // Robot 3 cm to the right of the line (line is at +3 cm in its frame), heading +5 deg.
        let yaw = 5.0_f64.to_radians();
        let cam = camera_at(1.0, -0.03, yaw, &cfg);
        render(&cfg, &cam, &layout, &mut img);
        let nominal = Isometry3::from_parts(
            Translation3::new(0.0, 0.0, 0.12),
            UnitQuaternion::identity(),
        ) * cfg.mount(0.0);
        let mut vis = Vision::new(cfg);
        let obs = vis.observe(0.0, &img, &nominal, 0.0);
        let l = obs.line.expect("line seen");
        assert!((l.angle_rad + yaw).abs() < 0.02, "angle {}", l.angle_rad);
        // Offset at the robot origin: the line passes 3 cm to the left, rotated by the heading.
        assert!(
            (l.offset_m - 0.03 * yaw.cos()).abs() < 0.01,
            "offset {}",
            l.offset_m
        );
        assert!(l.far_m > 0.6 && l.near_m < 0.35, "{l:?}");
    }
}
