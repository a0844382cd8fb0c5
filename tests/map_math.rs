//! Test idea: Map_T (eq. 3) recomputed independently, cell by cell, from the beliefs' masses
//! (summed over heading with `Belief::get`, not through the map code): 1 - prod_i (1 - P_i(c)),
//! with cell_area/|R| for every undetected obstacle, so that with nothing detected every cell is
//! 1 - (1 - cell_area/|R|)^l. Footprints are checked against a brute-force disc over cell
//! centres in metres, at the walls too.

mod support;

use probmap::map::{fused_map, occupancy, undetected_occupancy, Footprint};
use probmap::sensor::SensorParams;
use probmap::{Belief, Cell, Grid, Window};
use support::{detection, fresh_belief};

/// An obstacle just detected at (x, y) (heading 0.7) by the default sensor with position noise
/// `sigma_xy`, seen whole (eq. 4).
fn blob(grid: &Grid, x: f64, y: f64, sigma_xy: f64) -> Belief {
    let sensor = SensorParams {
        sigma_xy,
        ..SensorParams::default()
    };
    fresh_belief(grid, &sensor, detection(x, y, 0.7))
}

/// P_i(c) by hand: the mass of `cell` summed over heading.
fn cell_mass(grid: &Grid, b: &Belief, cell: Cell) -> f64 {
    (0..grid.heading_bins).map(|k| b.get(k, cell)).sum()
}

#[test]
fn map_is_one_minus_the_product_cell_by_cell() {
    let grid = Grid::paper();
    // Overlapping blobs, one against a wall, one in a corner.
    let beliefs = [
        blob(&grid, 0.0, 0.0, 0.5),
        blob(&grid, 1.0, 0.5, 2.0),
        blob(&grid, -29.8, 3.0, 1.0),
        blob(&grid, 29.9, 19.9, 0.5),
    ];
    let undetected = 3;
    let mut map = vec![7.0; 5]; // wrong length and contents: fused_map must replace both
    fused_map(&grid, &beliefs, undetected, None, &mut map);
    assert_eq!(map.len(), grid.cells_xy());
    let uniform = grid.cell_area() / grid.area();
    let mut peak: f64 = 0.0;
    for iy in 0..grid.ny {
        for ix in 0..grid.nx {
            let mut free = (1.0 - uniform).powi(undetected as i32);
            for b in &beliefs {
                free *= 1.0 - cell_mass(&grid, b, Cell::new(ix, iy));
            }
            let want = 1.0 - free;
            let got = map[iy * grid.nx + ix];
            assert!(
                (got - want).abs() < 1e-14,
                "cell ({ix}, {iy}): {got} vs {want}"
            );
            assert!((0.0..=1.0).contains(&got));
            peak = peak.max(got);
        }
    }
    assert!(peak > 0.3, "the sharp blob shows: {peak}");
    // Each belief's own occupancy is its marginal.
    for b in &beliefs {
        let p = occupancy(&grid, b, None);
        for iy in 0..grid.ny {
            for ix in 0..grid.nx {
                assert!(
                    (p[iy * grid.nx + ix] - cell_mass(&grid, b, Cell::new(ix, iy))).abs() < 1e-16
                );
            }
        }
    }
}

#[test]
fn with_nothing_detected_every_cell_is_the_uniform_value() {
    for grid in [
        Grid::paper(),
        Grid::new(10.0, 5.0, 0.0, 0.0, 0.5, 8).unwrap(),
    ] {
        for l in [1usize, 8, 32] {
            let mut map = Vec::new();
            fused_map(&grid, std::iter::empty::<&Belief>(), l, None, &mut map);
            // 1 - (1 - cell_area/|R|)^l, e.g. 1 - (1 - 1/2400)^8 = 8/2400 - 28/2400^2 + ... = 3.328476...e-3
            // on the paper's.
            let p = grid.cell_area() / grid.area();
            let want = 1.0 - (1.0 - p).powi(l as i32);
            assert!(map.iter().all(|&v| ((v - want) / want).abs() < 1e-12));
        }
    }
    let mut map = Vec::new();
    fused_map(
        &Grid::paper(),
        std::iter::empty::<&Belief>(),
        8,
        None,
        &mut map,
    );
    assert!((map[0] - 3.328476e-3).abs() < 1e-9, "{}", map[0]);
}

#[test]
fn a_certain_obstacle_makes_its_cell_one_and_nothing_exceeds_it() {
    let grid = Grid::paper();
    let w = Window {
        x0: 10,
        y0: 5,
        nx: 1,
        ny: 1,
    };
    let certain =
        Belief::from_mass(w, grid.heading_bins, vec![1.0; grid.heading_bins], 0.0).unwrap();
    let mut map = Vec::new();
    fused_map(&grid, [&certain, &certain], 8, None, &mut map);
    assert_eq!(map[5 * grid.nx + 10], 1.0);
    assert!(map.iter().all(|v| (0.0..=1.0).contains(v)));
}

#[test]
fn footprints_are_discs_of_cell_centres() {
    let grid = Grid::paper();
    assert_eq!(Footprint::disc(&grid, 0.0), None);
    // Centres within r of the centre cell's: r < 1 -> itself; r = 1 -> plus the 4 neighbours;
    // r = 1.5 -> the 3 x 3 block (diagonals at 1.414); r = 2 -> 13; r = 2.3 -> 21.
    for (r, n) in [(0.5, 1), (1.0, 5), (1.5, 9), (2.0, 13), (2.3, 21)] {
        let fp = Footprint::disc(&grid, r).unwrap();
        assert_eq!(fp.offsets.len(), n, "radius {r}");
    }
    let fine = Grid::new(10.0, 10.0, 0.0, 0.0, 0.25, 4).unwrap();
    assert_eq!(Footprint::disc(&fine, 0.25).unwrap().offsets.len(), 5);
}

#[test]
fn footprint_occupancy_is_the_mass_within_the_radius() {
    let grid = Grid::paper();
    let radius = 1.8;
    let fp = Footprint::disc(&grid, radius).unwrap();
    // One in the open, one against the left wall.
    for b in [blob(&grid, 2.3, -1.2, 0.7), blob(&grid, -29.6, 0.0, 0.7)] {
        let got = occupancy(&grid, &b, Some(&fp));
        for iy in 0..grid.ny {
            for ix in 0..grid.nx {
                let (cx, cy) = grid.cell_centre(Cell::new(ix, iy));
                let mut want = 0.0;
                for jy in 0..grid.ny {
                    for jx in 0..grid.nx {
                        let (ox, oy) = grid.cell_centre(Cell::new(jx, jy));
                        if (ox - cx).hypot(oy - cy) <= radius {
                            want += cell_mass(&grid, &b, Cell::new(jx, jy));
                        }
                    }
                }
                let want: f64 = want.min(1.0);
                let g = got[iy * grid.nx + ix];
                assert!((g - want).abs() < 1e-14, "cell ({ix}, {iy}): {g} vs {want}");
            }
        }
    }
    // Undetected: |footprint inside the field| * cell_area/|R|. Radius 1.8 takes the 3 x 3
    // block (the next ring is 2 away): 9 cells in the open, 4 in a corner.
    let u = undetected_occupancy(&grid, Some(&fp));
    let per_cell = grid.cell_area() / grid.area();
    assert_eq!(fp.offsets.len(), 9);
    assert!((u[10 * grid.nx + 30] - 9.0 * per_cell).abs() < 1e-18);
    assert!((u[0] - 4.0 * per_cell).abs() < 1e-18);
    assert!(undetected_occupancy(&grid, None)
        .iter()
        .all(|&p| p == per_cell));
}

#[test]
fn footprint_map_fuses_the_footprint_occupancies() {
    let grid = Grid::paper();
    let fp = Footprint::disc(&grid, 1.0).unwrap();
    let beliefs = [blob(&grid, 5.0, 5.0, 0.5), blob(&grid, 5.5, 4.0, 1.0)];
    let mut map = Vec::new();
    fused_map(&grid, &beliefs, 2, Some(&fp), &mut map);
    let occ: Vec<Vec<f64>> = beliefs
        .iter()
        .map(|b| occupancy(&grid, b, Some(&fp)))
        .collect();
    let u = undetected_occupancy(&grid, Some(&fp));
    for c in 0..grid.cells_xy() {
        let want = 1.0 - (1.0 - u[c]).powi(2) * (1.0 - occ[0][c]) * (1.0 - occ[1][c]);
        assert!((map[c] - want).abs() < 1e-14, "cell {c}");
    }
    // A footprint spreads the same obstacle over more cells: the map near it rises.
    let mut centres = Vec::new();
    fused_map(&grid, &beliefs, 2, None, &mut centres);
    let at = |ix: usize, iy: usize| iy * grid.nx + ix;
    let Cell { ix, iy } = grid.cell_of(6.7, 5.2).unwrap();
    assert!(map[at(ix, iy)] > centres[at(ix, iy)]);
}
