//! Helpers shared by the simulator's tests.

/// A set that tipped the simulated robot over in calibrations on hard (from a full
/// calibration's log): without the fall guard it falls within seconds at 0.3 m/s.
pub fn tipping_set() -> walkcal_core::gait::WalkParams {
    walkcal_core::gait::WalkParams {
        hf_mm: 101.2,
        hb_mm: 94.8,
        hdf_mm: 16.8,
        hdb_mm: 14.1,
        fso_mm: 1.2,
        bso_mm: -1.9,
        ffo_mm: -1.9,
        bfo_mm: 20.7,
    }
}
