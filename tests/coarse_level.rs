//! Test idea: the coarse level (issue 5) must keep the estimator's answers. Coarsening and
//! refining conserve mass; eq. 7 against a coarse belief is eq. 7 against its refined belief,
//! and a uniform prior still scores the threshold exactly; negative information at the coarse
//! level is the fine update of the refined belief, coarsened; Map_T stays in [0, 1]. Against the
//! fine-only reference (the level off) on the paper's field at 0.25 m: the prediction of a
//! detection for 10 s, the p_i of a later detection, and the matched/new decisions of a seeded
//! RoboFlag run stay as measured (see the constants for the figures).

mod support;

use probmap::association::{score, AssociationSpace};
use probmap::belief::coarsen_mass;
use probmap::estimator::EstimatorTuning;
use probmap::grid::{Level, Window};
use probmap::map::{Occupancies, Workspace};
use probmap::sensor::{coverage, negative_update, SensorParams};
use probmap::sim::{Sim, SimConfig};
use probmap::{Belief, Cell, DecisionKind, Estimator, EstimatorConfig, Grid, Pose2};
use rand::Rng;
use support::{detection, fresh_tracks, likelihood, scan, seeded, sighting};

/// A small field at 0.25 m with `bins` heading bins.
fn small(bins: usize) -> Grid {
    Grid::new(12.0, 8.0, -6.0, -4.0, 0.25, bins).unwrap()
}

/// A fine belief with random mass over a window that does not align with 4 x 4 blocks.
fn random_belief(grid: &Grid, seed: u64) -> Belief {
    let mut rng = seeded(seed);
    let w = Window {
        x0: 5,
        y0: 3,
        nx: 22,
        ny: 13,
    };
    assert!(w.x1() <= grid.nx && w.y1() <= grid.ny);
    let mass = (0..w.cells() * grid.heading_bins)
        .map(|_| rng.gen_range(0.0..1.0))
        .collect();
    Belief::from_mass(w, grid.heading_bins, mass, 0.0).unwrap()
}

/// The largest |a_i - b_i| of two masses laid out alike.
fn largest_difference(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len(), "masses of different layouts");
    a.iter()
        .zip(b)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max)
}

#[test]
fn coarsening_and_refining_conserve_mass() {
    for (bins, level) in [
        (8, Level { xy: 4, heading: 2 }),
        (24, Level { xy: 4, heading: 3 }),
        (72, Level { xy: 2, heading: 2 }),
        (36, Level { xy: 4, heading: 1 }),
    ] {
        let grid = small(bins);
        let fine = random_belief(&grid, bins as u64);
        let coarse = fine.coarsened(level);
        assert_eq!(coarse.level(), level);
        assert_eq!(coarse.heading_bins(), bins / level.heading);
        assert!((coarse.total() - 1.0).abs() < 1e-14, "{level:?}");
        let back = coarse
            .refined(coarse.window().refined(level))
            .expect("overlaps");
        assert!(back.level().is_fine());
        assert!((back.total() - 1.0).abs() < 1e-14, "{level:?}");
        // Refining is uniform over each coarse cell: when each fine bin lies in one coarse bin
        // (h odd), coarsening the refined belief gives the coarse one back.
        if level.heading % 2 == 1 {
            let again = back.coarsened(level);
            assert_eq!(again.window(), coarse.window());
            let worst = largest_difference(again.mass(), coarse.mass());
            assert!(worst < 1e-17, "{level:?}: {worst:e}");
        }
        // Moments are those of the coarse cells' centres: the mean moves by less than a cell.
        let ((fx, fy), _) = fine.position_moments(&grid);
        let ((cx, cy), _) = coarse.position_moments(&grid);
        assert!((fx - cx).abs() < 0.5 && (fy - cy).abs() < 0.5);
        // The map's view: the field marginal sums to 1 either way.
        let total: f64 = coarse.field_marginal(&grid).iter().sum();
        assert!((total - 1.0).abs() < 1e-13);
    }
}

#[test]
fn a_coarse_score_is_the_score_of_the_refined_belief() {
    let grid = small(72);
    let level = grid.coarse_level(1.0, 36);
    assert_eq!(level, Level { xy: 4, heading: 2 });
    let coarse_grid = grid.coarsened(level);
    let coarse = random_belief(&grid, 3).coarsened(level);
    let fine = coarse
        .refined(coarse.window().refined(level))
        .expect("overlaps");
    let (sensor, vehicle) = (SensorParams::default(), Pose2::new(-4.0, 0.0, 0.0));
    for (x, y, yaw) in [(0.3, 0.1, 1.0), (-1.9, -0.7, 5.0), (1.2, 2.4, 3.1)] {
        let lik = likelihood(&grid, &sensor, vehicle, detection(x, y, yaw));
        let coarse_lik = lik.coarsened(level);
        let (sc, sf) = (
            coarse_lik.values.iter().sum::<f64>(),
            lik.values.iter().sum::<f64>(),
        );
        assert!((sc - sf).abs() < 1e-13 * sf, "{sc} vs {sf}");
        for space in [AssociationSpace::Xyt, AssociationSpace::Xy] {
            let p_fine = score(&grid, space, &lik, &fine);
            let p_coarse = score(&coarse_grid, space, &coarse_lik, &coarse);
            assert!(p_fine > 0.0);
            assert!(
                ((p_fine - p_coarse) / p_fine).abs() < 1e-12,
                "{space:?} at ({x}, {y}): {p_fine:e} vs {p_coarse:e}"
            );
        }
    }
}

#[test]
fn a_uniform_coarse_prior_scores_exactly_the_threshold() {
    let paper_fine = Grid::new(60.0, 40.0, -30.0, -20.0, 0.25, 72).unwrap();
    let sensor = SensorParams::default();
    for grid in [small(72), paper_fine] {
        let level = grid.coarse_level(1.0, 36);
        let coarse_grid = grid.coarsened(level);
        let uniform = Belief::uniform_at(&grid, level, 0.0);
        for (vehicle, (x, y)) in [
            (Pose2::new(-3.0, 0.0, 0.0), (0.1, 0.3)),
            (
                Pose2::new(grid.origin_x + 0.2, 0.0, 0.0),
                (grid.origin_x + 0.4, 0.0),
            ),
        ] {
            let lik = likelihood(&grid, &sensor, vehicle, detection(x, y, 2.0)).coarsened(level);
            for space in [AssociationSpace::Xyt, AssociationSpace::Xy] {
                let p = score(&coarse_grid, space, &lik, &uniform);
                let t = space.threshold(&grid);
                assert!(
                    ((p - t) / t).abs() < 1e-12,
                    "{space:?}: {p:e} vs threshold {t:e}"
                );
            }
        }
    }
}

#[test]
fn coarse_negative_information_is_the_fine_update_coarsened() {
    // h odd, so that refining then coarsening is the identity (see above).
    let grid = small(24);
    let level = Level { xy: 4, heading: 3 };
    let coarse = random_belief(&grid, 9).coarsened(level);
    let cone = SensorParams::default().cone(Pose2::new(-2.3, -0.4, 0.3));
    let fine_cover = coverage(&grid, &cone);
    let mut on_coarse = coarse.clone();
    negative_update(&mut on_coarse, &fine_cover.coarsened(level), 0.9).unwrap();
    let mut on_fine = coarse
        .refined(coarse.window().refined(level))
        .expect("overlaps");
    negative_update(&mut on_fine, &fine_cover, 0.9).unwrap();
    let back = on_fine.coarsened(level);
    let worst = largest_difference(back.mass(), on_coarse.mass());
    assert!(worst < 1e-15, "{worst:e}");
    assert!(on_coarse.total() < coarse.total() + 1e-12);
}

#[test]
fn likelihood_coarsening_is_block_sums() {
    let grid = small(8);
    let lik = likelihood(
        &grid,
        &SensorParams::default(),
        Pose2::new(-3.0, 0.0, 0.0),
        detection(0.2, 0.1, 0.0),
    );
    let level = Level { xy: 2, heading: 1 };
    let (w, values) = coarsen_mass(lik.window, 8, &lik.values, level);
    assert_eq!(w, lik.window.coarsened(level));
    // One coarse cell by hand: the four fine cells of block (bx, by) in bin 0.
    let (bx, by) = (w.x0 + 1, w.y0 + 1);
    let by_hand: f64 = (0..2)
        .flat_map(|dy| (0..2).map(move |dx| (2 * bx + dx, 2 * by + dy)))
        .filter(|&(ix, iy)| lik.window.contains(Cell::new(ix, iy)))
        .map(|(ix, iy)| lik.values[lik.window.offset(Cell::new(ix, iy))])
        .sum();
    assert!((values[w.offset(Cell::new(bx, by))] - by_hand).abs() < 1e-18);
}

/// The paper's field at 0.25 m cells and 72 heading bins: the coarse level is 1 m, 36 bins.
fn fine_paper() -> EstimatorConfig {
    EstimatorConfig {
        grid: Grid::new(60.0, 40.0, -30.0, -20.0, 0.25, 72).unwrap(),
        ..EstimatorConfig::paper()
    }
}

/// An estimator holding one fresh detection at docs/MODEL.md's point, the level on or off.
fn detected(config: &EstimatorConfig, coarse: Option<f64>) -> Estimator {
    let tracks = fresh_tracks(&config.grid, &config.sensor, &[detection(-15.0, 0.0, 0.0)]);
    let config = EstimatorConfig {
        tuning: tuning(coarse),
        ..config.clone()
    };
    Estimator::with_tracks(config, 0.0, tracks).unwrap()
}

/// The default tuning with the level at `spread` coarse cells, or off.
fn tuning(spread: Option<f64>) -> EstimatorTuning {
    match spread {
        Some(coarsen_spread) => EstimatorTuning {
            coarsen_spread,
            ..EstimatorTuning::default()
        },
        None => EstimatorTuning {
            coarse_cell: 0.0,
            ..EstimatorTuning::default()
        },
    }
}

/// Total variation between two fine field marginals summed into 4 x 4 blocks (1 m cells).
fn tv_on_blocks(grid: &Grid, a: &[f64], b: &[f64]) -> f64 {
    let (nx, ny) = (grid.nx / 4, grid.ny / 4);
    let mut d = vec![0.0; nx * ny];
    for iy in 0..grid.ny {
        for ix in 0..grid.nx {
            let i = iy * grid.nx + ix;
            d[(iy / 4) * nx + ix / 4] += a[i] - b[i];
        }
    }
    0.5 * d.iter().map(|v| v.abs()).sum::<f64>()
}

/// Total variation (1 m blocks) between the level on (default tuning: coarsened at a spread of
/// 2 coarse cells, which this belief reaches between 1 and 2 s) and off, after (s), as measured,
/// and the largest relative difference of the p_i of three later detections (at the belief's
/// mean, 3 m and 6 m off it) between the two. The distance comes from predicting at 1 m and
/// 10 deg after coarsening and decays as both converge. p_i differs most just after coarsening
/// (12 %: the refined prior is flat over 1 m where a 0.5 m detection resolves it; with 72
/// coarse heading bins about as much, so the cell side, not the bins, is the cause) and 1 % at
/// 10 s; the threshold decision moves only for a p_i that close to the threshold.
///
/// Other spreads, TV at 2, 3, 4, 5, 10 s: 1.5 cells 0.040, 0.021, 0.008, 0.003, 0.0006; 3 cells
/// 0, 0.014, 0.007, 0.003, 0.0006 (p_i within 7 %); 4 cells 0, 0, 0.005, 0.003, 0.0005. The
/// motion model itself is 0.04 from the true dynamics at 3 s and beyond (`probmap::motion`).
const TV_MEASURED: [(f64, f64, f64); 6] = [
    (1.0, 0.0, 0.0),
    (2.0, 0.0213, 0.125),
    (3.0, 0.0163, 0.089),
    (4.0, 0.0075, 0.031),
    (5.0, 0.0028, 0.027),
    (10.0, 0.0006, 0.010),
];
const TV_MARGIN: f64 = 0.002;

/// The estimator of [`detected`] predicted to each horizon of [`TV_MEASURED`], with and
/// without the level, in two threads.
fn both_ways(config: &EstimatorConfig) -> Vec<(Estimator, Estimator)> {
    let run = |spread: Option<f64>| {
        let mut est = detected(config, spread);
        TV_MEASURED
            .iter()
            .map(|&(t, _, _)| {
                est.predict_to(t);
                est.clone()
            })
            .collect::<Vec<_>>()
    };
    let (on, off) = std::thread::scope(|scope| {
        let on = scope.spawn(|| run(Some(EstimatorTuning::default().coarsen_spread)));
        let off = run(None);
        (on.join().unwrap(), off)
    });
    on.into_iter().zip(off).collect()
}

#[test]
fn prediction_and_scores_with_the_coarse_level_stay_near_the_fine_reference() {
    let config = fine_paper();
    let states = both_ways(&config);
    for (&(t, measured, p_measured), (on, off)) in TV_MEASURED.iter().zip(&states) {
        let (a, b) = (&on.tracks()[0].belief, &off.tracks()[0].belief);
        assert!(b.level().is_fine());
        let tv = tv_on_blocks(
            &config.grid,
            &a.field_marginal(on.grid()),
            &b.field_marginal(off.grid()),
        );
        println!("{t} s: {:?}, TV {tv:.4}", a.level());
        assert!(
            tv <= measured + TV_MARGIN,
            "{t} s: TV {tv} above {measured}"
        );
        // p_i of a later detection, at the belief's mean and 3 m and 6 m off it.
        let ((mx, my), _) = b.position_moments(off.grid());
        for (dx, dy, yaw) in [(0.0, 0.0, 0.3), (3.0, -1.0, 2.0), (-2.0, 6.0, 4.5)] {
            let (x, y) = (mx + dx, my + dy);
            let scan = sighting(t, detection(x, y, yaw));
            let p = |est: &Estimator| est.clone().apply_scan(&scan).unwrap()[0].scores[0].1;
            let (p_on, p_off) = (p(on), p(off));
            let relative = (p_on - p_off).abs() / p_off;
            println!("  p_i at ({x:.1}, {y:.1}): {p_on:.4e} on, {p_off:.4e} off ({relative:.4})");
            assert!(
                relative <= p_measured + P_MARGIN,
                "{t} s at ({x}, {y}): {p_on:e} vs {p_off:e}"
            );
        }
    }
}

/// How much more than measured the relative difference of p_i may be.
const P_MARGIN: f64 = 0.01;

/// A 60 s RoboFlag run (the paper's world of `probmap::sim`, seed `seed`) on the paper's field at
/// 0.5 m cells and 72 heading bins (coarse level: 1 m, 36 bins), the level on or off; the
/// decision (kind and obstacle) of every detection, in order.
fn roboflag_decisions(seed: u64, coarse: bool) -> Vec<(DecisionKind, Option<usize>)> {
    let grid = Grid::new(60.0, 40.0, -30.0, -20.0, 0.5, 72).unwrap();
    let mut sim = Sim::new(SimConfig {
        grid: grid.clone(),
        ..SimConfig::paper(seed)
    });
    let config = EstimatorConfig {
        grid,
        tuning: tuning(coarse.then_some(EstimatorTuning::default().coarsen_spread)),
        ..EstimatorConfig::paper()
    };
    let mut est = Estimator::new(config, 0.0).unwrap();
    let mut out = Vec::new();
    while sim.time() < 60.0 - 1e-9 {
        let s = sim.step();
        let decisions = est.apply_scan(&s.scan).unwrap();
        out.extend(decisions.iter().map(|d| (d.kind, d.obstacle)));
    }
    if coarse {
        assert!(est.stats().coarsened > 0 && est.stats().refined > 0);
    }
    out
}

/// Seeds, and the share of detections whose matched/new decision (and, second, whose obstacle
/// too) was the same with the level on and off, as measured.
/// One detection assigned to another track changes the obstacle of later ones too (seed 1: from
/// its 14th detection on), hence the wider margin for the obstacle.
const ROBOFLAG_MEASURED: [(u64, f64, f64); 2] = [(1, 1.0, 0.787), (2, 1.0, 1.0)];
const ROBOFLAG_MARGIN: (f64, f64) = (0.03, 0.1);

#[test]
fn a_seeded_roboflag_run_decides_as_without_the_coarse_level() {
    let runs: Vec<_> = std::thread::scope(|scope| {
        let handles: Vec<_> = ROBOFLAG_MEASURED
            .iter()
            .flat_map(|&(seed, _, _)| [(seed, true), (seed, false)])
            .map(|(seed, coarse)| scope.spawn(move || roboflag_decisions(seed, coarse)))
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    let matched = |k: DecisionKind| matches!(k, DecisionKind::Matched | DecisionKind::Forced);
    for (&(seed, kind_measured, id_measured), pair) in ROBOFLAG_MEASURED.iter().zip(runs.chunks(2))
    {
        let (on, off) = (&pair[0], &pair[1]);
        assert_eq!(on.len(), off.len());
        let n = on.len() as f64;
        let same_kind = on
            .iter()
            .zip(off)
            .filter(|(a, b)| matched(a.0) == matched(b.0))
            .count() as f64
            / n;
        let same = on.iter().zip(off).filter(|(a, b)| a == b).count() as f64 / n;
        println!("seed {seed}: {n} detections, matched/new the same for {same_kind:.3}, and the obstacle too for {same:.3}");
        assert!(n > 30.0);
        assert!(
            same_kind >= kind_measured - ROBOFLAG_MARGIN.0,
            "seed {seed}: {same_kind}"
        );
        assert!(
            same >= id_measured - ROBOFLAG_MARGIN.1,
            "seed {seed}: {same}"
        );
    }
}

#[test]
fn the_map_of_coarse_beliefs_is_a_probability_and_one_pass_gives_every_occupancy() {
    let config = EstimatorConfig {
        obstacle_radius: 0.6,
        ..fine_paper()
    };
    let mut est = detected(&config, Some(EstimatorTuning::default().coarsen_spread));
    est.predict_to(4.0);
    assert!(!est.tracks()[0].belief.level().is_fine());
    // A second, fresh obstacle (fine) from a scan that sees it.
    let seen = scan(4.0, (10.0, 5.0, 0.0), &[detection(14.0, 5.5, 1.0)]);
    assert_eq!(est.apply_scan(&seen).unwrap()[0].kind, DecisionKind::New);
    let levels: Vec<bool> = est
        .tracks()
        .iter()
        .map(|t| t.belief.level().is_fine())
        .collect();
    assert_eq!(levels, [false, true]);
    let (mut map, mut again) = (Vec::new(), Vec::new());
    let (mut work, mut occupancy) = (Workspace::new(), Occupancies::new());
    est.fused_map(&mut work, &mut map);
    est.fused_map_and_occupancy(&mut work, &mut again, &mut occupancy);
    assert_eq!(map.len(), config.grid.cells_xy());
    assert!(map.iter().all(|p| (0.0..=1.0).contains(p)));
    assert_eq!(map, again);
    assert_eq!(occupancy.len(), config.obstacle_count);
    for (id, p) in (1..=config.obstacle_count).zip(occupancy.iter()) {
        assert_eq!(p, est.occupancy(id), "obstacle {id}");
    }
    // Without a footprint, a coarse belief's occupancy is its mass, spread evenly per block.
    let plain = EstimatorConfig {
        obstacle_radius: 0.0,
        ..config
    };
    let est = Estimator::with_tracks(plain, 4.0, est.tracks().to_vec()).unwrap();
    let p = est.occupancy(1);
    assert!((p.iter().sum::<f64>() - 1.0).abs() < 1e-12);
    let g = est.grid();
    let Cell { ix, iy } = g.cell_of(-12.0, 0.0).unwrap();
    let (bx, by) = (ix / 4 * 4, iy / 4 * 4);
    assert!(p[by * g.nx + bx] > 0.0);
    assert_eq!(p[by * g.nx + bx], p[(by + 3) * g.nx + bx + 3]);
}

#[test]
fn the_papers_field_has_no_coarse_level_and_a_switch_turns_it_off() {
    let paper = Estimator::new(EstimatorConfig::paper(), 0.0).unwrap();
    assert_eq!(paper.coarse_level(), None);
    let fine = Estimator::new(fine_paper(), 0.0).unwrap();
    assert_eq!(fine.coarse_level(), Some(Level { xy: 4, heading: 2 }));
    assert_eq!(
        fine.coarse_grid().map(|g| (g.nx, g.ny, g.heading_bins)),
        Some((60, 40, 36))
    );
    let off = EstimatorConfig {
        tuning: tuning(None),
        ..fine_paper()
    };
    assert_eq!(Estimator::new(off, 0.0).unwrap().coarse_level(), None);
    // 0.3 m cells: 3 x 3 blocks (0.9 m) where the counts allow; 40 / 0.3 does not divide.
    let odd = Grid::new(60.0, 39.0, 0.0, 0.0, 0.3, 72).unwrap();
    assert_eq!(odd.coarse_level(1.0, 36), Level { xy: 2, heading: 2 });
    assert_eq!(Grid::paper().coarse_level(1.0, 36), Level::FINE);
    for bad in [
        EstimatorTuning {
            coarse_cell: f64::NAN,
            ..EstimatorTuning::default()
        },
        EstimatorTuning {
            coarse_heading_bins: 3,
            ..EstimatorTuning::default()
        },
        EstimatorTuning {
            coarsen_spread: 0.1,
            ..EstimatorTuning::default()
        },
    ] {
        assert!(bad.validate().is_err(), "{bad:?}");
    }
}

#[test]
fn changing_the_level_refines_coarse_beliefs_with_their_mass() {
    let mut est = detected(
        &fine_paper(),
        Some(EstimatorTuning::default().coarsen_spread),
    );
    est.predict_to(5.0);
    let before = est.tracks()[0].belief.clone();
    assert!(!before.level().is_fine());
    // The same state in an estimator built without the level.
    let off = EstimatorConfig {
        tuning: tuning(None),
        ..fine_paper()
    };
    let est = Estimator::with_tracks(off, est.time(), est.tracks().to_vec()).unwrap();
    assert_eq!(est.coarse_level(), None);
    let after = &est.tracks()[0].belief;
    assert!(after.level().is_fine());
    assert!((after.total() - 1.0).abs() < 1e-13);
    let tv = tv_on_blocks(
        est.grid(),
        &before.field_marginal(est.grid()),
        &after.field_marginal(est.grid()),
    );
    assert!(tv < 1e-13, "{tv:e}");
}
