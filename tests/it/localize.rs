//! Invariants of the odometry model and the localization filter (issue 5):
//! - the EKF's motion and observation Jacobians match numeric differences;
//! - its covariance stays symmetric and positive definite through predictions and updates;
//! - on a synthetic run whose noise the filter models correctly, its normalized estimation
//!   error squared stays inside the 95 % chi-square band for most steps (it is consistent);
//! - the odometry model interpolates its table and the nominal model is requested = obtained;
//! - a malformed or incomplete field file is refused with the line or field named.

use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};
use rand::{RngExt, SeedableRng};
use walkcal_core::localize::ekf::{Ekf, motion, motion_jacobians, observe, observe_jacobian, wrap};
use walkcal_core::localize::{Field, NEES_BAND_3DOF};
use walkcal_core::odometry::{OdometryModel, OdometryRow, model_error};

fn rng() -> rand::rngs::StdRng {
    rand::rngs::StdRng::seed_from_u64(42)
}

#[test]
fn jacobians_match_numeric_differences() {
    let mut r = rng();
    let h = 1e-6;
    for _ in 0..200 {
        let x = Vector3::new(
            r.random_range(-3.0..3.0),
            r.random_range(-2.0..2.0),
            r.random_range(-3.0..3.0),
        );
        let d = Vector3::new(
            r.random_range(-0.05..0.05),
            r.random_range(-0.05..0.05),
            r.random_range(-0.3..0.3),
        );
        let lm: (f64, f64) = (r.random_range(-3.0..3.0), r.random_range(-2.0..2.0));
        if ((lm.0 - x[0]).powi(2) + (lm.1 - x[1]).powi(2)).sqrt() < 0.2 {
            continue;
        }
        let (f, g) = motion_jacobians(&x, &d);
        let h_obs = observe_jacobian(&x, lm);
        for j in 0..3 {
            let mut e = Vector3::zeros();
            e[j] = h;
            let mut df = (motion(&(x + e), &d) - motion(&(x - e), &d)) / (2.0 * h);
            df[2] = wrap(motion(&(x + e), &d)[2] - motion(&(x - e), &d)[2]) / (2.0 * h);
            let mut dg = (motion(&x, &(d + e)) - motion(&x, &(d - e))) / (2.0 * h);
            dg[2] = wrap(motion(&x, &(d + e))[2] - motion(&x, &(d - e))[2]) / (2.0 * h);
            let mut dh = (observe(&(x + e), lm) - observe(&(x - e), lm)) / (2.0 * h);
            dh[1] = wrap(observe(&(x + e), lm)[1] - observe(&(x - e), lm)[1]) / (2.0 * h);
            for i in 0..3 {
                assert!((f[(i, j)] - df[i]).abs() < 1e-6, "F[{i},{j}]");
                assert!((g[(i, j)] - dg[i]).abs() < 1e-6, "G[{i},{j}]");
            }
            for i in 0..2 {
                assert!((h_obs[(i, j)] - dh[i]).abs() < 1e-5, "H[{i},{j}]");
            }
        }
    }
}

fn gauss(r: &mut rand::rngs::StdRng) -> f64 {
    let u1: f64 = r.random::<f64>().max(1e-12);
    let u2: f64 = r.random();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

#[test]
fn the_filter_is_consistent_and_its_covariance_stays_positive() {
    let mut r = rng();
    let lms = [(0.0, 2.2), (0.0, -2.2), (3.0, 0.0), (-3.0, 0.0)];
    let q_sd = Vector3::new(0.004, 0.002, 0.01);
    let (rr, rb) = (0.05, 0.03);
    let mut total = 0;
    let mut inside = 0;
    for run in 0..20 {
        let mut truth = Vector3::new(-1.0, 0.0, 0.1 * run as f64);
        let mut ekf = Ekf::new(
            truth,
            Matrix3::from_diagonal(&Vector3::new(1e-4, 1e-4, 1e-4)),
        );
        for k in 0..400 {
            let d = Vector3::new(0.015, 0.0, 0.02);
            let noisy = Vector3::new(
                d[0] + q_sd[0] * gauss(&mut r),
                d[1] + q_sd[1] * gauss(&mut r),
                d[2] + q_sd[2] * gauss(&mut r),
            );
            truth = motion(&truth, &noisy);
            ekf.predict(&d, &Matrix3::from_diagonal(&q_sd.component_mul(&q_sd)));
            if k % 5 == 0 {
                for lm in lms {
                    let z = observe(&truth, lm);
                    let z =
                        Vector2::new(z[0] + rr * gauss(&mut r), wrap(z[1] + rb * gauss(&mut r)));
                    ekf.update(lm, &z, &Matrix2::new(rr * rr, 0.0, 0.0, rb * rb));
                }
            }
            // Symmetric and positive definite.
            assert!((ekf.p - ekf.p.transpose()).abs().max() < 1e-12);
            assert!(
                ekf.p.cholesky().is_some(),
                "P not positive definite at step {k}"
            );
            let n = ekf.nees(&truth).unwrap();
            total += 1;
            if n >= NEES_BAND_3DOF.0 && n <= NEES_BAND_3DOF.1 {
                inside += 1;
            }
        }
    }
    let frac = inside as f64 / total as f64;
    // A two-sided 95 % band holds 95 % of the steps of a consistent filter; allow for the
    // linearization.
    assert!(
        frac > 0.85,
        "NEES in band for {:.0} % of steps",
        100.0 * frac
    );
}

#[test]
fn the_odometry_model_interpolates_its_table() {
    let rows = vec![
        OdometryRow {
            requested: 0.1,
            mean: 0.08,
            stdev: 0.004,
            n: 10,
            yaw_drift_radps: 0.05,
            yaw_drift_stdev_radps: 0.01,
            own_turn_probes: 0,
            own_turn_pooled: 0,
            heading_hold_radps: 0.0,
        },
        OdometryRow {
            requested: 0.2,
            mean: 0.19,
            stdev: 0.006,
            n: 10,
            yaw_drift_radps: 0.10,
            yaw_drift_stdev_radps: 0.02,
            own_turn_probes: 0,
            own_turn_pooled: 0,
            heading_hold_radps: 0.0,
        },
        OdometryRow {
            requested: 0.3,
            mean: 0.27,
            stdev: 0.010,
            n: 10,
            yaw_drift_radps: 0.12,
            yaw_drift_stdev_radps: 0.03,
            own_turn_probes: 0,
            own_turn_pooled: 0,
            heading_hold_radps: 0.0,
        },
    ];
    let m = OdometryModel::Table(rows.clone());
    let (mean, sd) = m.predict(0.15);
    assert!((mean - 0.135).abs() < 1e-12 && (sd - 0.005).abs() < 1e-12);
    let (mean, _) = m.predict(-0.2);
    assert!((mean + 0.19).abs() < 1e-12, "sign kept");
    let (mean, _) = m.predict(0.05);
    assert!((mean - 0.04).abs() < 1e-12, "in proportion below the table");
    assert_eq!(m.predict(0.0).0, 0.0);
    let (mean, sd) = OdometryModel::nominal().predict(0.2);
    assert_eq!(mean, 0.2);
    assert!(sd > 0.0);
    // The walk's own turn: interpolated, odd in the request, none standing still, none in
    // the nominal model.
    let (d, dsd) = m.predict_drift(0.15);
    assert!((d - 0.075).abs() < 1e-12 && (dsd - 0.015).abs() < 1e-12);
    assert!((m.predict_drift(-0.25).0 + 0.11).abs() < 1e-12);
    assert_eq!(m.predict_drift(0.0).0, 0.0);
    assert!(
        (m.predict_drift(0.5).0 - 0.12).abs() < 1e-12,
        "held above the table"
    );
    assert_eq!(OdometryModel::nominal().predict_drift(0.2), (0.0, 0.0));
    // Model error: RMS of stdev / sqrt(n).
    let e = model_error(&rows);
    let expect = ((0.004f64.powi(2) + 0.006f64.powi(2) + 0.01f64.powi(2)) / 10.0 / 3.0).sqrt();
    assert!((e - expect).abs() < 1e-12);
}

#[test]
fn bad_field_files_name_the_line_or_field() {
    let ok = Field::from_toml_str(
        "length_m = 6.0\nwidth_m = 4.0\n[[landmark]]\nname = \"a\"\nkind = \"beacon\"\ncolor = \"pink\"\nx_m = 0.0\ny_m = 2.0\n",
        "f.toml",
    );
    assert!(ok.is_ok(), "{ok:?}");
    let e = Field::from_toml_str("length_m = 6.0\nwidth_m = = 4\n", "f.toml").unwrap_err();
    assert!(
        e.to_string().contains("f.toml") && e.to_string().contains("line 2"),
        "{e}"
    );
    let e = Field::from_toml_str("length_m = 6.0\nwidth_m = 4.0\nlandmark = []\n", "f.toml")
        .unwrap_err();
    assert!(e.to_string().contains("landmark"), "{e}");
    let dup = "length_m = 6.0\nwidth_m = 4.0\n[[landmark]]\nname = \"a\"\nkind = \"goal\"\ncolor = \"blue\"\nx_m = 3.0\ny_m = 0.0\n[[landmark]]\nname = \"a\"\nkind = \"goal\"\ncolor = \"yellow\"\nx_m = -3.0\ny_m = 0.0\n";
    let e = Field::from_toml_str(dup, "f.toml").unwrap_err();
    assert!(e.to_string().contains("landmark[1].name"), "{e}");
    assert_eq!(Field::default().landmarks.len(), 4);
}
