//! Builders shared by the integration tests: beliefs, sensors, scenes and the seeded random
//! generator, named in the paper's terms (R the field, D the obstacles tracked, eq. 4 the
//! posterior of a detection from the uniform prior). Each test crate takes it as `mod support;`
//! (the folder form, so that Cargo does not build it as a test of its own); tests/prediction_answers
//! and examples/motion_timing.rs reach it through `#[path]`.
//!
//! Nothing here is a truth a test checks against: the builders only set a scene up, through the
//! library's own API where a test wants what the estimator does (eq. 4 through a sensor), or by
//! a formula written out here where it wants a belief independent of the sensor code.

// Each test crate uses a part of the module; what one does not use is dead there only.
#![allow(dead_code)]

use std::f64::consts::TAU;

use probmap::estimator::Track;
use probmap::sensor::{coverage, posterior_from_uniform, Likelihood, SensorParams};
use probmap::{Belief, Cell, Detection, Estimator, EstimatorConfig, Grid, Pose2, Scan, Window};
use rand::rngs::StdRng;
use rand::SeedableRng;

/// The seeded generator of every randomised test: rand's `StdRng`, the same stream for a seed
/// on every run (rand 0.8 as locked in Cargo.lock).
pub fn seeded(seed: u64) -> StdRng {
    StdRng::seed_from_u64(seed)
}

/// `sensor` with a cone that covers R whole: a full circle of 1 km about the vehicle, so every
/// cell of any field in these tests has coverage exactly 1 and the likelihood is never cut.
pub fn whole_field(sensor: &SensorParams) -> SensorParams {
    SensorParams {
        range: 1e3,
        angle: TAU,
        ..sensor.clone()
    }
}

/// The detection m = (x, y, yaw).
pub fn detection(x: f64, y: f64, yaw: f64) -> Detection {
    Detection { x, y, yaw }
}

/// The likelihood of `m` as `sensor` on a vehicle at `vehicle` sees it (m must be in its cone).
pub fn likelihood(grid: &Grid, sensor: &SensorParams, vehicle: Pose2, m: Detection) -> Likelihood {
    let cov = coverage(grid, &sensor.cone(vehicle));
    sensor
        .likelihood(grid, &cov, &m)
        .expect("the detection is in the cone")
}

/// The belief of an obstacle just detected at `m`: eq. 4, the posterior from the uniform prior,
/// with the noise of `sensor` seen by its [`whole_field`] twin (no blind spot cuts it), at time 0.
pub fn fresh_belief(grid: &Grid, sensor: &SensorParams, m: Detection) -> Belief {
    let everywhere = whole_field(sensor);
    let lik = likelihood(grid, &everywhere, Pose2::default(), m);
    posterior_from_uniform(grid, &lik, 0.0)
}

/// D with an obstacle just detected at each of `detections` ([`fresh_belief`]), ids 1, 2, ...,
/// all confirmed.
pub fn fresh_tracks(grid: &Grid, sensor: &SensorParams, detections: &[Detection]) -> Vec<Track> {
    detections
        .iter()
        .zip(1..)
        .map(|(&m, id)| Track {
            id,
            belief: fresh_belief(grid, sensor, m),
            confirmed: true,
        })
        .collect()
}

/// A detection's belief written out without the sensor code: position Gaussian (sigma 0.5 m)
/// taken at the cell centres and wrapped-normal heading (0.2 rad, the two nearest turns) at the
/// bin centres, about (x, y, yaw), on the cells within 4 sigma (clipped to R), normalised by
/// `Belief::from_mass`. The starting belief of the prediction tests and timings.
pub fn sampled_detection(grid: &Grid, x: f64, y: f64, yaw: f64) -> Belief {
    let (sigma_xy, sigma_theta) = (0.5, 0.2);
    let Cell { ix: cx, iy: cy } = grid.cell_of(x, y).unwrap();
    let r = (4.0 * sigma_xy / grid.resolution).ceil() as usize;
    let (x0, y0) = (cx.saturating_sub(r), cy.saturating_sub(r));
    let window = Window {
        x0,
        y0,
        nx: (cx + r + 1).min(grid.nx) - x0,
        ny: (cy + r + 1).min(grid.ny) - y0,
    };
    let mut mass = Vec::with_capacity(window.cells() * grid.heading_bins);
    for k in 0..grid.heading_bins {
        let d = probmap::grid::angle_diff(grid.bin_heading(k), yaw);
        let pk = (-0.5 * (d / sigma_theta).powi(2)).exp()
            + (-0.5 * ((d.abs() - TAU) / sigma_theta).powi(2)).exp();
        for iy in window.y0..window.y1() {
            for ix in window.x0..window.x1() {
                let (px, py) = grid.cell_centre(Cell::new(ix, iy));
                let q = ((px - x).powi(2) + (py - y).powi(2)) / (sigma_xy * sigma_xy);
                mass.push(pk * (-0.5 * q).exp());
            }
        }
    }
    Belief::from_mass(window, grid.heading_bins, mass, 0.0).unwrap()
}

/// The estimator of the paper's section 5.1 (60 x 40 m, 1 m cells, 36 bins, l = 8, dt 0.5 s),
/// with nothing detected, at time 0.
pub fn paper_estimator() -> Estimator {
    Estimator::new(EstimatorConfig::paper(), 0.0).expect("the paper's config is valid")
}

/// A scan at `stamp` from a vehicle at `vehicle` (x, y, yaw).
pub fn scan(stamp: f64, vehicle: (f64, f64, f64), detections: &[Detection]) -> Scan {
    Scan {
        stamp,
        vehicle: Pose2::new(vehicle.0, vehicle.1, vehicle.2),
        detections: detections.to_vec(),
    }
}

/// A vehicle 5 m behind `m` along +x, facing +x: `m` is well inside the default cone (10 m,
/// 60 deg).
pub fn behind(m: &Detection) -> (f64, f64, f64) {
    (m.x - 5.0, m.y, 0.0)
}

/// A scan at `stamp` that sees `m` alone, from [`behind`] it.
pub fn sighting(stamp: f64, m: Detection) -> Scan {
    scan(stamp, behind(&m), &[m])
}

/// Every number held about D, bit for bit (id, confirmed, window, time, mass), to compare two
/// states exactly.
pub fn fingerprint(tracks: &[Track]) -> Vec<(usize, bool, Window, u64, Vec<u64>)> {
    tracks
        .iter()
        .map(|t| {
            (
                t.id,
                t.confirmed,
                t.belief.window(),
                t.belief.time.to_bits(),
                t.belief.mass().iter().map(|m| m.to_bits()).collect(),
            )
        })
        .collect()
}
