//! Times the node's per-obstacle fills (`convert::fill_belief_grids` and
//! `convert::fill_beliefs_raw`) on this thread and across the cores, over field sizes around
//! `convert::PARALLEL_FILL_MIN_CELLS`, to place that threshold:
//! `cargo run --release --example fill_scale`.

#[cfg(feature = "node")]
fn main() {
    use probmap::ros::{convert, msg};
    use probmap::Grid;
    use std::time::Instant;

    println!("obstacles x cells  serial (us)  cores (us)  ratio");
    for (l, side) in [
        (8, 20),
        (8, 60),
        (8, 120),
        (32, 100),
        (16, 150),
        (32, 200),
        (32, 400),
    ] {
        let grid = Grid::new(side as f64, side as f64, 0.0, 0.0, 1.0, 4).expect("a valid field");
        let occupancy: Vec<Vec<f64>> = (0..l)
            .map(|i| {
                (0..grid.cells_xy())
                    .map(|c| ((c * 7 + i * 3) % 101) as f64 / 100.0)
                    .collect()
            })
            .collect();
        let mut grids = vec![msg::OccupancyGrid::default(); l];
        let mut raw = msg::Float32MultiArray::default();
        let reps = (20_000_000 / (l * grid.cells_xy())).clamp(5, 2000);
        let mut time = |min_cells: usize| {
            let mut best = f64::INFINITY;
            for _ in 0..5 {
                let start = Instant::now();
                for _ in 0..reps {
                    let mut refs: Vec<&mut msg::OccupancyGrid> = grids.iter_mut().collect();
                    let t = msg::Time::default();
                    convert::fill_belief_grids(&grid, &occupancy, t, "map", &mut refs, min_cells);
                    convert::fill_beliefs_raw(&grid, &occupancy, &mut raw, min_cells);
                }
                best = best.min(start.elapsed().as_secs_f64() / reps as f64);
            }
            best * 1e6
        };
        let (serial, cores) = (time(usize::MAX), time(0));
        println!(
            "{l:>9} x {:>6}  {serial:>11.1}  {cores:>10.1}  {:>5.2}",
            grid.cells_xy(),
            serial / cores
        );
    }
}

#[cfg(not(feature = "node"))]
fn main() {
    eprintln!("fill_scale needs the `node` feature (on by default)");
}
