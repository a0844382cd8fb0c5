//! Scenario tests of [`plan`], each against a truth worked out independently of the planner:
//! by hand, by geometry, or by a brute-force re-evaluation written here from the risk model's
//! definition.

use std::collections::HashSet;

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

use super::*;
use crate::error::ConfigError;
use crate::grid::Cell;

const SQRT_2: f64 = std::f64::consts::SQRT_2;

/// A field of `nx` x `ny` cells of 1 m from the origin.
fn geometry(nx: usize, ny: usize) -> MapGeometry {
    MapGeometry {
        origin_x: 0.0,
        origin_y: 0.0,
        resolution: 1.0,
        nx,
        ny,
    }
}

/// A series of all-free maps at `times` on `geometry`.
fn empty(geometry: MapGeometry, times: &[f64]) -> MapSeries {
    let cells = geometry.nx * geometry.ny;
    MapSeries {
        geometry,
        maps: times
            .iter()
            .map(|&time| TimedMap {
                time,
                occupancy: vec![0.0; cells],
            })
            .collect(),
    }
}

/// Sets `cell` of map `map` to `p`.
fn set(series: &mut MapSeries, map: usize, cell: Cell, p: f64) {
    let i = series.geometry.index(cell);
    series.maps[map].occupancy[i] = p;
}

/// The point-sized vehicle of most scenarios: it covers its own cell only.
fn point_vehicle() -> PlannerConfig {
    PlannerConfig {
        vehicle_radius: 0.4,
        ..PlannerConfig::default()
    }
}

fn try_plan(
    series: &MapSeries,
    start: (f64, f64),
    goal: (f64, f64),
    config: &PlannerConfig,
) -> Result<Plan, PlanError> {
    let (start, goal) = (Point::new(start.0, start.1), Point::new(goal.0, goal.1));
    plan(series, start, goal, config, &mut Workspace::default())
}

fn plan_of(
    series: &MapSeries,
    start: (f64, f64),
    goal: (f64, f64),
    config: &PlannerConfig,
) -> Plan {
    try_plan(series, start, goal, config).expect("a plan")
}

fn cell_at(w: &Waypoint) -> Cell {
    Cell::new(w.x.floor() as usize, w.y.floor() as usize)
}

/// The expected collisions of a path over cell centres, recomputed from the risk model's
/// definition with brute-force geometry: the nearest map by search over all of them, the
/// footprint as the set of every cell whose centre lies within the radius.
fn evaluate(series: &MapSeries, path: &[Waypoint], radius: f64) -> f64 {
    let g = &series.geometry;
    let nearest = |t: f64| {
        // The later map wins a tie, as in MapSeries::map_at.
        (0..series.maps.len())
            .rev()
            .min_by(|&a, &b| {
                let d = |i: usize| (series.maps[i].time - t).abs();
                d(a).total_cmp(&d(b))
            })
            .unwrap()
    };
    let covered = |w: &Waypoint| -> HashSet<Cell> {
        (0..g.ny)
            .flat_map(|iy| (0..g.nx).map(move |ix| Cell::new(ix, iy)))
            .filter(|&c| {
                let p = g.centre(c);
                (p.x - w.x).hypot(p.y - w.y) <= radius + 1e-9
            })
            .collect()
    };
    let mut collisions = 0.0;
    for pair in path.windows(2) {
        let (before, after) = (covered(&pair[0]), covered(&pair[1]));
        let (m0, m1) = (nearest(pair[0].t), nearest(pair[1].t));
        let mut survive = 1.0;
        for &c in &after {
            let p1 = series.probability(m1, c);
            let a = if before.contains(&c) {
                (p1 - series.probability(m0, c)).max(0.0)
            } else {
                p1
            };
            survive *= 1.0 - a;
        }
        collisions += 1.0 - survive;
    }
    collisions
}

/// Checks what every plan must be: from the start to the goal exactly, each step a neighbour
/// move or a wait taking its own time at `speed`.
fn assert_well_formed(plan: &Plan, start: (f64, f64), goal: (f64, f64), t0: f64, speed: f64) {
    let (first, last) = (plan.path[0], plan.path[plan.path.len() - 1]);
    assert_eq!((first.x, first.y, first.t), (start.0, start.1, t0));
    assert_eq!((last.x, last.y), goal);
    assert!((plan.travel_time - (last.t - t0)).abs() < 1e-12);
    let inner = &plan.path[1..plan.path.len() - 1];
    for pair in inner.windows(2) {
        let d = (pair[1].x - pair[0].x).hypot(pair[1].y - pair[0].y);
        assert!(d <= SQRT_2 + 1e-12, "{pair:?}");
        let dt = if d == 0.0 { 1.0 / speed } else { d / speed };
        assert!((pair[1].t - pair[0].t - dt).abs() < 1e-9, "{pair:?}");
    }
}

/// Empty maps: along an axis and a diagonal the path is the straight line (length within a
/// cell diagonal of the distance, time = distance / speed); at another angle it is the
/// 8-neighbour lattice's shortest, octile distance / speed, by hand.
#[test]
fn an_empty_map_gives_the_straight_line() {
    let series = empty(geometry(60, 40), &[0.0, 0.5, 1.0, 1.5, 2.0, 3.0]);
    let config = PlannerConfig::default();
    for (start, goal) in [((0.5, 10.5), (50.5, 10.5)), ((0.3, 0.6), (30.5, 30.5))] {
        let plan = plan_of(&series, start, goal, &config);
        assert_well_formed(&plan, start, goal, 0.0, 8.0);
        let distance = (goal.0 - start.0).hypot(goal.1 - start.1);
        assert!(
            (plan.length() - distance).abs() <= SQRT_2,
            "{}",
            plan.length()
        );
        assert!((plan.travel_time - plan.length() / 8.0).abs() < 1e-9);
        assert!(plan.travel_time >= distance / 8.0 - 1e-12);
        assert_eq!(plan.expected_collisions, 0.0);
    }
    // 45 cells across and 13 up, centre to centre: 13 diagonals and 32 side moves.
    let (start, goal) = ((2.5, 3.5), (47.5, 16.5));
    let plan = plan_of(&series, start, goal, &config);
    assert_well_formed(&plan, start, goal, 0.0, 8.0);
    let octile = 13.0 * SQRT_2 + 32.0;
    assert!(
        (plan.travel_time - octile / 8.0).abs() < 1e-9,
        "{}",
        plan.travel_time
    );
    assert_eq!(plan.expected_collisions, 0.0);
}

/// A wall of certain cells across the field, with one gap: the path goes through the gap and
/// never enters the wall; a vehicle wider than the gap cannot pass, and one that fits a wider
/// gap goes through its middle.
#[test]
fn a_wall_is_passed_through_its_gap() {
    let wall = |gap: &[usize]| {
        let mut s = empty(geometry(30, 20), &[0.0, 1.0]);
        for iy in (0..20).filter(|iy| !gap.contains(iy)) {
            for map in 0..2 {
                set(&mut s, map, Cell::new(15, iy), 1.0);
            }
        }
        s
    };
    let (start, goal) = ((5.5, 10.5), (25.5, 10.5));
    let series = wall(&[3]);
    let plan = plan_of(&series, start, goal, &point_vehicle());
    assert_well_formed(&plan, start, goal, 0.0, 8.0);
    assert!(plan.path.iter().any(|w| (w.x, w.y) == (15.5, 3.5)));
    assert!(plan
        .path
        .iter()
        .all(|w| cell_at(w).ix != 15 || cell_at(w).iy == 3));
    assert_eq!(plan.expected_collisions, 0.0);

    // A disc of radius 1 covers the cells above and below: it does not fit a one-cell gap.
    let wide = PlannerConfig::default();
    let refused = try_plan(&series, start, goal, &wide);
    assert!(
        matches!(refused, Err(PlanError::Unreachable { .. })),
        "{refused:?}"
    );
    // It fits a three-cell gap, through the middle.
    let plan = plan_of(&wall(&[2, 3, 4]), start, goal, &wide);
    assert!(plan.path.iter().any(|w| (w.x, w.y) == (15.5, 3.5)));
    assert!(plan
        .path
        .iter()
        .all(|w| cell_at(w).ix != 15 || cell_at(w).iy == 3));
}

/// The same wall made of likely (0.99, not blocking) cells is routed through the gap by the
/// risk term alone: the detour costs seconds, a crossing 99 s.
#[test]
fn a_likely_wall_is_avoided_by_its_risk() {
    let mut series = empty(geometry(30, 20), &[0.0]);
    for iy in (0..20).filter(|&iy| iy != 3) {
        set(&mut series, 0, Cell::new(15, iy), 0.99);
    }
    let (start, goal) = ((5.5, 10.5), (25.5, 10.5));
    let plan = plan_of(&series, start, goal, &point_vehicle());
    assert!(plan.path.iter().any(|w| (w.x, w.y) == (15.5, 3.5)));
    assert_eq!(plan.expected_collisions, 0.0);
}

/// A band across a corridor, likely occupied (0.9) only in the map predicted for t = 1 s (in
/// effect from 0.5 s to 1.5 s). Where the vehicle would reach the band at 1 s, the plan waits
/// (or dawdles) so that it crosses after 1.5 s; where it would cross before 0.5 s it goes
/// straight. A planner on the present map alone could not tell the two apart.
#[test]
fn a_predicted_obstacle_is_avoided_only_when_it_would_be_met() {
    let corridor = |band: [usize; 2]| {
        let mut s = empty(geometry(20, 3), &[0.0, 1.0, 2.0]);
        for ix in band {
            for iy in 0..3 {
                set(&mut s, 1, Cell::new(ix, iy), 0.9);
            }
        }
        s
    };
    let (start, goal) = ((0.5, 1.5), (19.5, 1.5));
    let config = point_vehicle();
    let straight = 19.0 / 8.0;

    // Columns 2 and 3 are crossed at 0.25 s and 0.375 s, before the band appears.
    let early = plan_of(&corridor([2, 3]), start, goal, &config);
    assert!((early.travel_time - straight).abs() < 1e-9);
    assert_eq!(early.expected_collisions, 0.0);

    // Columns 8 and 9 would be crossed at 1 s and 1.125 s: inside the band's time.
    let series = corridor([8, 9]);
    let late = plan_of(&series, start, goal, &config);
    assert_well_formed(&late, start, goal, 0.0, 8.0);
    assert_eq!(late.expected_collisions, 0.0);
    for w in &late.path {
        let in_band = (8..=9).contains(&cell_at(w).ix);
        assert!(!in_band || !(0.5..1.5).contains(&w.t), "{w:?}");
    }
    // Crossing after 1.5 s, it reaches the goal at least 1.5 s + 10 cells later.
    assert!(
        late.travel_time >= 1.5 + 10.0 / 8.0 - 1e-9,
        "{}",
        late.travel_time
    );
    assert!((evaluate(&series, &late.path, 0.4) - late.expected_collisions).abs() < 1e-12);

    // Without hovering it must dawdle by moving about, and still avoids the band in time.
    let restless = PlannerConfig {
        hover: false,
        ..config
    };
    let late = plan_of(&series, start, goal, &restless);
    assert_eq!(late.expected_collisions, 0.0);
    for pair in late.path.windows(2) {
        assert_ne!((pair[0].x, pair[0].y), (pair[1].x, pair[1].y), "a wait");
    }

    // The band known in the present map only (gone by 0.5 s) is met at no time of the plan.
    let mut present = empty(geometry(20, 3), &[0.0, 1.0]);
    for iy in 0..3 {
        set(&mut present, 0, Cell::new(8, iy), 0.9);
    }
    let plan = plan_of(&present, start, goal, &config);
    assert!((plan.travel_time - straight).abs() < 1e-9);
    assert_eq!(plan.expected_collisions, 0.0);
}

/// A likely (0.9) block across most of a corridor: with risk_weight 0 the plan is the shortest
/// (straight through, 0.9 expected collisions: one cell of 0.9 newly covered); with the default
/// weight it goes round by the free row.
#[test]
fn risk_weight_zero_gives_the_shortest_path() {
    let mut series = empty(geometry(20, 5), &[0.0, 1.0]);
    for iy in 0..4 {
        for map in 0..2 {
            set(&mut series, map, Cell::new(10, iy), 0.9);
        }
    }
    let (start, goal) = ((0.5, 1.5), (19.5, 1.5));
    let reckless = PlannerConfig {
        risk_weight: 0.0,
        ..point_vehicle()
    };
    let plan = plan_of(&series, start, goal, &reckless);
    assert!((plan.travel_time - 19.0 / 8.0).abs() < 1e-9);
    assert!((plan.expected_collisions - 0.9).abs() < 1e-12);
    let careful = plan_of(&series, start, goal, &point_vehicle());
    assert!(careful.travel_time > plan.travel_time);
    assert_eq!(careful.expected_collisions, 0.0);
    assert!(careful.path.iter().any(|w| (w.x, w.y) == (10.5, 4.5)));
}

/// Expected collisions by hand on a 5 x 1 corridor, one map p = (0, 0.1, 0.2, 0, 0), speed
/// 1 m/s, risk_weight 0 (so the straight path), start at cell 0 and goal at cell 4:
/// - radius 0 (own cell): the cells 1 and 2 are newly covered: 0.1 + 0.2 = 0.3;
/// - radius 1 (the cells either side): the start covers 0 and 1, the move to 1 newly covers 2
///   (0.2), the moves to 2 and 3 newly cover 3 and 4 (0): 0.2, cell 1 being where the vehicle
///   already is.
///
/// And on a 3 x 1 corridor with maps at 0 s, p = (0, 0, 0.2), and 1 s, p = (0, 0.1, 0.5),
/// radius 1: the move to 1 at t = 1 (map 1) keeps 0 (rise 0) and 1 (rise 0.1) and newly covers
/// 2 (0.5): 1 - 0.9 * 0.5 = 0.55; the move to 2 at t = 2 keeps 1 and 2 under map 1: 0.
#[test]
fn expected_collisions_by_hand() {
    let mut series = empty(geometry(5, 1), &[0.0]);
    series.maps[0].occupancy = vec![0.0, 0.1, 0.2, 0.0, 0.0];
    let config = |vehicle_radius| PlannerConfig {
        vehicle_speed: 1.0,
        vehicle_radius,
        risk_weight: 0.0,
        ..PlannerConfig::default()
    };
    let (start, goal) = ((0.5, 0.5), (4.5, 0.5));
    let plan = plan_of(&series, start, goal, &config(0.0));
    assert!((plan.expected_collisions - 0.3).abs() < 1e-15);
    assert_eq!(plan.travel_time, 4.0);
    let plan = plan_of(&series, start, goal, &config(1.0));
    assert!((plan.expected_collisions - 0.2).abs() < 1e-15);

    let mut series = empty(geometry(3, 1), &[0.0, 1.0]);
    series.maps[0].occupancy = vec![0.0, 0.0, 0.2];
    series.maps[1].occupancy = vec![0.0, 0.1, 0.5];
    let plan = plan_of(&series, start, (2.5, 0.5), &config(1.0));
    assert!((plan.expected_collisions - 0.55).abs() < 1e-15);
    let times: Vec<f64> = plan.path.iter().map(|w| w.t).collect();
    assert_eq!(times, [0.0, 1.0, 2.0]);
}

/// Every bad input is refused with its own error, before any search.
#[test]
fn bad_inputs_are_refused() {
    let good = empty(geometry(10, 10), &[0.0, 1.0]);
    let config = PlannerConfig::default();
    let run = try_plan;
    let (inside, other) = ((1.5, 1.5), (8.5, 8.5));
    assert!(run(&good, inside, other, &config).is_ok());

    assert_eq!(
        run(&empty(geometry(10, 10), &[]), inside, other, &config),
        Err(PlanError::NoMap)
    );
    let mut short = good.clone();
    short.maps[1].occupancy.truncate(99);
    let mismatch = PlanError::SizeMismatch {
        map: 1,
        len: 99,
        expected: 100,
    };
    assert_eq!(run(&short, inside, other, &config), Err(mismatch));
    for value in [f64::NAN, -0.5, 1.5] {
        let mut bad = good.clone();
        bad.maps[0].occupancy[42] = value;
        let refused = run(&bad, inside, other, &config);
        assert!(
            matches!(
                refused,
                Err(PlanError::BadProbability {
                    map: 0,
                    index: 42,
                    ..
                })
            ),
            "{refused:?}"
        );
    }
    let nan = (f64::NAN, 1.0);
    let cases = [
        (nan, other, Endpoint::Start, true),
        (inside, (1.0, f64::INFINITY), Endpoint::Goal, true),
        ((-0.1, 5.0), other, Endpoint::Start, false),
        (inside, (5.0, 10.01), Endpoint::Goal, false),
    ];
    for (start, goal, which, not_finite) in cases {
        match run(&good, start, goal, &config) {
            Err(PlanError::NonFinitePoint { endpoint, .. }) if not_finite => {
                assert_eq!(endpoint, which)
            }
            Err(PlanError::OutsideField { endpoint, .. }) if !not_finite => {
                assert_eq!(endpoint, which)
            }
            other => panic!("{start:?} -> {goal:?}: {other:?}"),
        }
    }
    let slow = PlannerConfig {
        vehicle_speed: -1.0,
        ..PlannerConfig::default()
    };
    let named = Err(PlanError::Config(ConfigError::NotPositive {
        name: "vehicle_speed",
        value: -1.0,
    }));
    assert_eq!(run(&good, inside, other, &slow), named);
}

/// A goal walled in by certain cells in the last map (the one that holds for ever) is
/// unreachable, and the search ends by itself; walled in only in the present map, it is
/// reached once the wall has gone.
#[test]
fn a_walled_in_goal_is_unreachable() {
    let ring = |series: &mut MapSeries, map: usize| {
        for (ix, iy) in (6..=10).flat_map(|ix| (6..=10).map(move |iy| (ix, iy))) {
            if ix == 6 || ix == 10 || iy == 6 || iy == 10 {
                set(series, map, Cell::new(ix, iy), 1.0);
            }
        }
    };
    let (start, goal) = ((1.5, 1.5), (8.5, 8.5));
    let config = point_vehicle();
    let mut series = empty(geometry(15, 15), &[0.0, 1.0]);
    ring(&mut series, 1);
    let refused = try_plan(&series, start, goal, &config);
    assert!(
        matches!(refused, Err(PlanError::Unreachable { .. })),
        "{refused:?}"
    );

    let mut series = empty(geometry(15, 15), &[0.0, 1.0]);
    ring(&mut series, 0);
    let plan = plan_of(&series, start, goal, &config);
    assert_eq!(plan.expected_collisions, 0.0);
}

#[test]
fn the_search_bound_gives_its_error() {
    let series = empty(geometry(60, 40), &[0.0, 3.0]);
    let config = PlannerConfig {
        max_expansions: 3,
        ..PlannerConfig::default()
    };
    let hit = try_plan(&series, (0.5, 0.5), (59.5, 39.5), &config);
    assert_eq!(hit, Err(PlanError::SearchBound { max_expansions: 3 }));
}

/// A start and goal in one cell: by the cell's centre, as every path; a start and goal at
/// centres add no leg of their own.
#[test]
fn a_goal_in_the_start_cell_goes_by_its_centre() {
    let series = empty(geometry(4, 4), &[2.0]);
    let plan = plan_of(&series, (1.2, 1.2), (1.8, 1.2), &PlannerConfig::default());
    let xs: Vec<(f64, f64)> = plan.path.iter().map(|w| (w.x, w.y)).collect();
    assert_eq!(xs, [(1.2, 1.2), (1.5, 1.5), (1.8, 1.2)]);
    let leg = 0.3 * SQRT_2 / 8.0;
    assert!((plan.path[1].t - (2.0 + leg)).abs() < 1e-12);
    assert!((plan.travel_time - 2.0 * leg).abs() < 1e-12);
    let plan = plan_of(&series, (1.5, 1.5), (2.5, 1.5), &PlannerConfig::default());
    assert_eq!(plan.path.len(), 2);
    assert_eq!(plan.travel_time, 1.0 / 8.0);
}

/// Seeded random-ish series: the maps a blob of moving obstacles would give.
fn random_series(rng: &mut StdRng, nx: usize, ny: usize, times: &[f64]) -> MapSeries {
    let mut series = empty(geometry(nx, ny), times);
    let blobs: Vec<[f64; 4]> = (0..4)
        .map(|_| {
            let (x, y) = (rng.gen_range(0.0..nx as f64), rng.gen_range(0.0..ny as f64));
            [x, y, rng.gen_range(-4.0..4.0), rng.gen_range(-4.0..4.0)]
        })
        .collect();
    for (map, &t) in times.iter().enumerate() {
        for iy in 0..ny {
            for ix in 0..nx {
                let free: f64 = blobs
                    .iter()
                    .map(|b| {
                        let d2 = (ix as f64 + 0.5 - b[0] - b[2] * t).powi(2)
                            + (iy as f64 + 0.5 - b[1] - b[3] * t).powi(2);
                        1.0 - 0.9 * (-d2 / (2.0 * (1.0 + t))).exp()
                    })
                    .product();
                set(&mut series, map, Cell::new(ix, iy), 1.0 - free);
            }
        }
    }
    series
}

/// The cost of the cheapest way between two cells under one map, by plain Dijkstra over the
/// cells with brute-force footprints: under an unchanging map time is no part of the state, so
/// the planner's A* must find exactly this cost.
fn dijkstra(series: &MapSeries, start: Cell, goal: Cell, config: &PlannerConfig) -> f64 {
    let g = &series.geometry;
    let r = config.vehicle_radius;
    let index = |c: Cell| c.iy * g.nx + c.ix;
    let mut best = vec![f64::INFINITY; g.nx * g.ny];
    let mut done = vec![false; g.nx * g.ny];
    best[index(start)] = 0.0;
    loop {
        let (i, _) = (0..best.len())
            .filter(|&i| !done[i])
            .map(|i| (i, best[i]))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap();
        let from = Cell::new(i % g.nx, i / g.nx);
        if from == goal {
            return best[i];
        }
        done[i] = true;
        for (dx, dy) in (-1..=1).flat_map(|dx| (-1..=1).map(move |dy| (dx, dy))) {
            let Some(to) = g.offset(from, dx, dy).filter(|&to| to != from) else {
                continue;
            };
            let (a, b) = (g.centre(from), g.centre(to));
            let mut survive = 1.0;
            for iy in 0..g.ny {
                for ix in 0..g.nx {
                    let c = g.centre(Cell::new(ix, iy));
                    let near = |p: Point| p.distance(c) <= r + 1e-9;
                    if near(b) && !near(a) {
                        survive *= 1.0 - series.probability(0, Cell::new(ix, iy));
                    }
                }
            }
            let cost = a.distance(b) / config.vehicle_speed + config.risk_weight * (1.0 - survive);
            best[index(to)] = best[index(to)].min(best[i] + cost);
        }
    }
}

/// On seeded random maps, single (time drops out) and series: a single map's plan costs
/// exactly what Dijkstra finds, and a series' plan reports the expected collisions that the
/// brute-force evaluation of its path gives. A reused workspace plans the same as a fresh one.
#[test]
fn random_maps_agree_with_brute_force() {
    let mut rng = StdRng::seed_from_u64(13);
    let mut work = Workspace::default();
    for round in 0..12 {
        let config = PlannerConfig {
            vehicle_radius: [0.0, 1.0, 1.5][round % 3],
            risk_weight: [0.0, 3.0, 100.0][round / 4 % 3],
            ..PlannerConfig::default()
        };
        let pick = |rng: &mut StdRng| {
            Point::new(
                rng.gen_range(0..14) as f64 + 0.5,
                rng.gen_range(0..9) as f64 + 0.5,
            )
        };
        let (start, goal) = (pick(&mut rng), pick(&mut rng));
        let single = random_series(&mut rng, 14, 9, &[0.0]);
        let planned = plan(&single, start, goal, &config, &mut work).unwrap();
        let cells = |p| single.geometry.cell_of(p).unwrap();
        let truth = dijkstra(&single, cells(start), cells(goal), &config);
        let cost = planned.cost(config.risk_weight);
        assert!(
            (cost - truth).abs() < 1e-9 * truth.max(1.0),
            "{round}: {cost} {truth}"
        );
        let r = config.vehicle_radius;
        let evaluated = evaluate(&single, &planned.path, r);
        assert!((evaluated - planned.expected_collisions).abs() < 1e-12);

        let series = random_series(&mut rng, 14, 9, &[0.0, 0.5, 1.0, 1.5, 2.0, 3.0]);
        let planned = plan(&series, start, goal, &config, &mut work).unwrap();
        let fresh = plan(&series, start, goal, &config, &mut Workspace::default());
        assert_eq!(fresh.as_ref(), Ok(&planned));
        let evaluated = evaluate(&series, &planned.path, r);
        assert!(
            (evaluated - planned.expected_collisions).abs() < 1e-12,
            "{round}"
        );
        assert_well_formed(&planned, (start.x, start.y), (goal.x, goal.y), 0.0, 8.0);
    }
}
