//! Map_T and P_i(c) as `nav_msgs/OccupancyGrid`s and `std_msgs/Float32MultiArray`s, the
//! OccupancyGrid convention stated where it is applied. The `fill_*` functions write into a
//! message kept by the caller, so that publishing every tick reuses its buffers.

use rayon::prelude::*;

use super::set_header;
use crate::estimator::worth_splitting;
use crate::grid::Grid;
use crate::ros::msg::{
    Float32MultiArray, MultiArrayDimension, OccupancyGrid, Point, Pose, Quaternion, Time,
};

/// The published occupancy of a probability `p` in [0, 1]: `round(100 * p)` (halves away from
/// zero), clamped to [0, 100]; a NaN (which the estimator never produces) becomes -1, "unknown".
pub fn occupancy_value(p: f64) -> i8 {
    occupancy_percent(p) as i8
}

/// [`occupancy_value`] as an `i32`, in a form the fill loop vectorises (`f64::round` is a libm
/// call on baseline x86-64, and a saturating float-to-int cast costs more than the rest).
///
/// Clamping before rounding gives the same value as after it (0 and 100 are integers, rounding
/// is monotone), and `max` maps NaN to 0 so the clamped value is always in [0, 100]. Adding the
/// largest double below 0.5 and truncating rounds halves away from zero exactly, with no double
/// rounding near `k + 0.5` (LLVM lowers `round` the same way where SSE4.1 gives it a truncation).
#[inline(always)]
// `max` then `min`, not `clamp`: `clamp` keeps a NaN, which the unchecked cast must not see.
#[allow(clippy::manual_clamp)]
fn occupancy_percent(p: f64) -> i32 {
    const BELOW_HALF: f64 = 0.49999999999999994;
    let shifted = (100.0 * p).max(0.0).min(100.0) + BELOW_HALF;
    // SAFETY: `shifted` is finite and in [0, 101), so it truncates to an i32 without overflow.
    let rounded = unsafe { shifted.to_int_unchecked::<i32>() };
    if p.is_nan() {
        -1
    } else {
        rounded
    }
}

/// Writes a field of probabilities as a `nav_msgs/OccupancyGrid` into `out`.
///
/// The OccupancyGrid convention, as nav_msgs defines it and we apply it here: `data` is
/// row-major with x fastest, `data[iy * width + ix]` being cell (ix, iy); `width` = nx cells
/// along x, `height` = ny along y; `info.origin` is the lower-left corner of cell (0, 0), i.e.
/// the field's corner (`field.origin_x`, `field.origin_y`), with the identity orientation, so
/// row 0 is the field's lower (min y) edge; each value is `round(100 * p)` in [0, 100].
/// `values` is `[iy][ix]`, the estimator's field layout, which is the same order.
pub fn fill_occupancy_grid(
    grid: &Grid,
    values: &[f64],
    stamp: Time,
    frame_id: &str,
    out: &mut OccupancyGrid,
) {
    assert_eq!(
        values.len(),
        grid.cells_xy(),
        "values do not cover the field"
    );
    restamp_occupancy_grid(out, stamp, frame_id);
    out.info.resolution = grid.resolution as f32;
    out.info.width = grid.nx as u32;
    out.info.height = grid.ny as u32;
    out.info.origin = Pose {
        position: Point {
            x: grid.origin_x,
            y: grid.origin_y,
            z: 0.0,
        },
        orientation: Quaternion::IDENTITY,
    };
    // Widening to i32 in one loop and narrowing to i8 in another vectorises both; fused into one
    // loop, the compiler's narrowing of each lane costs more than the conversion itself.
    const CHUNK: usize = 64;
    out.data.clear();
    out.data.resize(values.len(), 0);
    for (out, values) in out.data.chunks_mut(CHUNK).zip(values.chunks(CHUNK)) {
        let mut percent = [0i32; CHUNK];
        for (q, &p) in percent.iter_mut().zip(values) {
            *q = occupancy_percent(p);
        }
        for (o, &q) in out.iter_mut().zip(&percent) {
            *o = q as i8;
        }
    }
}

/// The layout of `probability_map_raw`: dims `[row, col]`, row = iy (ny rows), col = ix.
pub fn map_layout_dims(grid: &Grid) -> [(&'static str, usize, usize); 2] {
    let (nx, ny) = (grid.nx, grid.ny);
    [("row", ny, ny * nx), ("col", nx, nx)]
}

/// The layout of `beliefs_raw`: dims `[obstacle, row, col]`, obstacle k holding id k + 1.
pub fn beliefs_layout_dims(grid: &Grid, obstacles: usize) -> [(&'static str, usize, usize); 3] {
    let (nx, ny) = (grid.nx, grid.ny);
    [
        ("obstacle", obstacles, obstacles * ny * nx),
        ("row", ny, ny * nx),
        ("col", nx, nx),
    ]
}

/// Sets a multi-array layout (std_msgs convention: dims outermost first, `stride` = entries
/// spanned by one step of that dim and all inner ones, `data_offset` 0), and clears the data.
pub fn set_layout(out: &mut Float32MultiArray, dims: &[(&'static str, usize, usize)]) {
    set_dims(out, dims);
    out.data.clear();
}

/// [`set_layout`]'s dims and offset, leaving the data as it is.
fn set_dims(out: &mut Float32MultiArray, dims: &[(&'static str, usize, usize)]) {
    let same = out.layout.dim.len() == dims.len()
        && out
            .layout
            .dim
            .iter()
            .zip(dims)
            .all(|(d, &(label, size, stride))| {
                d.label == label && d.size as usize == size && d.stride as usize == stride
            });
    if !same {
        out.layout.dim = dims
            .iter()
            .map(|&(label, size, stride)| MultiArrayDimension {
                label: label.to_string(),
                size: size as u32,
                stride: stride as u32,
            })
            .collect();
    }
    out.layout.data_offset = 0;
}

/// Writes Map_T at full (f32) precision as `probability_map_raw`: dims `[row, col]`,
/// `data[iy * nx + ix]`, the OccupancyGrid's order.
pub fn fill_map_raw(grid: &Grid, values: &[f64], out: &mut Float32MultiArray) {
    assert_eq!(
        values.len(),
        grid.cells_xy(),
        "values do not cover the field"
    );
    set_layout(out, &map_layout_dims(grid));
    out.data.extend(values.iter().map(|&p| p as f32));
}

/// Stamps a grid [`fill_occupancy_grid`] wrote, its values kept: the header and the map's load
/// time, as that would write them.
pub fn restamp_occupancy_grid(out: &mut OccupancyGrid, stamp: Time, frame_id: &str) {
    set_header(&mut out.header, stamp, frame_id);
    out.info.map_load_time = stamp;
}

/// Cells of all obstacles' fields together (l x nx x ny) from which [`fill_belief_grids`] and
/// [`fill_beliefs_raw`] split the obstacles across the cores. A cell is cheap to fill against a
/// hand-off to the pool, so the split pays only on large fields: 250 000 keeps the paper's field
/// (8 x 2 400 cells) on one thread and splits from about 32 obstacles on a 90 x 90 field. The
/// measurements behind the figure are in docs/PERFORMANCE.md ("Figures from the code's
/// comments", src/ros/convert/).
pub const PARALLEL_FILL_MIN_CELLS: usize = 250_000;

/// Every obstacle's P_i(c) (`occupancy[id - 1]`, `[iy][ix]`) as its `beliefs/obstacle_<id>`
/// grid `grids[id - 1]`, each as [`fill_occupancy_grid`] writes it. The obstacles are
/// independent, so with at least `parallel_min_cells` cells in all (normally
/// [`PARALLEL_FILL_MIN_CELLS`]) they are filled across the cores: the same bytes either way.
pub fn fill_belief_grids<F: AsRef<[f64]> + Sync>(
    grid: &Grid,
    occupancy: &[F],
    stamp: Time,
    frame_id: &str,
    grids: &mut [&mut OccupancyGrid],
    parallel_min_cells: usize,
) {
    assert_eq!(occupancy.len(), grids.len(), "one grid per obstacle");
    let fill = |(p, out): (&F, &mut &mut OccupancyGrid)| {
        fill_occupancy_grid(grid, p.as_ref(), stamp, frame_id, out)
    };
    if worth_splitting(occupancy.len() * grid.cells_xy(), parallel_min_cells) {
        occupancy.par_iter().zip(grids).for_each(fill);
    } else {
        occupancy.iter().zip(grids).for_each(fill);
    }
}

/// Writes every obstacle's P_i(c) (`occupancy[id - 1]`, `[iy][ix]`) at full (f32) precision as
/// `beliefs_raw`: dims [`beliefs_layout_dims`], `data[(id - 1) * ny * nx + iy * nx + ix]`. Split
/// across the cores as [`fill_belief_grids`], with the same bytes either way.
pub fn fill_beliefs_raw<F: AsRef<[f64]> + Sync>(
    grid: &Grid,
    occupancy: &[F],
    out: &mut Float32MultiArray,
    parallel_min_cells: usize,
) {
    let cells = grid.cells_xy();
    assert!(
        occupancy.iter().all(|p| p.as_ref().len() == cells),
        "values do not cover the field"
    );
    set_dims(out, &beliefs_layout_dims(grid, occupancy.len()));
    // Every entry is written below; a buffer already of this length (every tick but the first)
    // is not cleared first, which would cost a pass over all of it.
    let total = occupancy.len() * cells;
    out.data.truncate(total);
    out.data.resize(total, 0.0);
    let fill = |(to, p): (&mut [f32], &F)| {
        to.iter_mut()
            .zip(p.as_ref())
            .for_each(|(t, &p)| *t = p as f32);
    };
    if worth_splitting(total, parallel_min_cells) {
        out.data.par_chunks_mut(cells).zip(occupancy).for_each(fill);
    } else {
        out.data.chunks_mut(cells).zip(occupancy).for_each(fill);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Cell;

    #[test]
    fn occupancy_grid_is_row_major_x_fastest_from_the_lower_left_corner() {
        let g = Grid::new(3.0, 2.0, -1.5, -1.0, 0.5, 4).unwrap();
        // 6 x 4 cells; value = cell index / 100 so that data reads back the index.
        let values: Vec<f64> = (0..g.cells_xy()).map(|i| i as f64 / 100.0).collect();
        let mut msg = OccupancyGrid::default();
        let stamp = Time { sec: 3, nanosec: 7 };
        fill_occupancy_grid(&g, &values, stamp, "map", &mut msg);
        assert_eq!((msg.info.width, msg.info.height), (6, 4));
        assert_eq!(msg.info.resolution, 0.5);
        assert_eq!(
            (msg.info.origin.position.x, msg.info.origin.position.y),
            (-1.5, -1.0)
        );
        assert_eq!(msg.info.origin.orientation, Quaternion::IDENTITY);
        assert_eq!(msg.header.frame_id, "map");
        assert_eq!(msg.header.stamp, stamp);
        // Cell (ix 2, iy 1) covers [-0.5, 0) x [-0.5, 0).
        let Cell { ix, iy } = g.cell_of(-0.25, -0.25).unwrap();
        assert_eq!((ix, iy), (2, 1));
        assert_eq!(msg.data[iy * 6 + ix], (iy * 6 + ix) as i8);
        // Refilling reuses the buffer.
        let ptr = msg.data.as_ptr();
        fill_occupancy_grid(&g, &values, stamp, "map", &mut msg);
        assert_eq!(msg.data.as_ptr(), ptr);
    }

    #[test]
    fn occupancy_values_round_and_clamp() {
        assert_eq!(occupancy_value(0.0), 0);
        assert_eq!(occupancy_value(0.004), 0);
        assert_eq!(occupancy_value(0.005), 1);
        assert_eq!(occupancy_value(0.5), 50);
        assert_eq!(occupancy_value(1.0), 100);
        assert_eq!(occupancy_value(1.0 + 1e-12), 100);
        assert_eq!(occupancy_value(-1e-12), 0);
        assert_eq!(occupancy_value(f64::NAN), -1);
    }

    /// Probabilities next to every rounding boundary of `100 p` (the halves `k + 0.5` and the
    /// integers, with their neighbouring doubles), out of range, non-finite, and pseudo-random.
    fn awkward_probabilities() -> Vec<f64> {
        let mut ps = vec![
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            -0.0,
            f64::MIN_POSITIVE,
            f64::from_bits(1),
            1e300,
            -1e300,
            -0.5,
            1.5,
        ];
        for k in 0..=201 {
            let p = k as f64 * 0.005;
            for ulps in 0..=8 {
                ps.push(f64::from_bits(p.to_bits() + ulps));
                ps.push(f64::from_bits(p.to_bits().saturating_sub(ulps)));
            }
        }
        let mut state = 0x2545_f491_4f6c_dd1du64;
        for _ in 0..10_000 {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            ps.push((state >> 11) as f64 / (1u64 << 53) as f64 * 1.2 - 0.1);
        }
        ps
    }

    /// The vectorising rounding is libm's: `round(100 p)` (halves away from zero) clamped to
    /// [0, 100], NaN as -1, for single values and for a whole field (whose length is no
    /// multiple of the fill's chunk).
    #[test]
    fn occupancy_values_equal_libm_rounding_at_every_boundary() {
        let libm = |p: f64| -> i8 {
            if p.is_nan() {
                -1
            } else {
                (100.0 * p).round().clamp(0.0, 100.0) as i8
            }
        };
        let ps = awkward_probabilities();
        for &p in &ps {
            assert_eq!(
                occupancy_value(p),
                libm(p),
                "p = {p:e} ({:#x})",
                p.to_bits()
            );
        }
        // The double just below 0.5 rounds down, where adding 0.5 would round it up.
        assert_eq!(occupancy_value(0.49999999999999994 / 100.0), 0);

        let g = Grid::new(6.5, 5.5, 0.0, 0.0, 0.5, 4).unwrap();
        let mut msg = OccupancyGrid::default();
        for start in (0..ps.len() - g.cells_xy()).step_by(g.cells_xy()) {
            let values = &ps[start..start + g.cells_xy()];
            fill_occupancy_grid(&g, values, Time::ZERO, "map", &mut msg);
            let want: Vec<i8> = values.iter().map(|&p| libm(p)).collect();
            assert_eq!(msg.data, want);
        }
    }

    #[test]
    fn raw_arrays_carry_labelled_dims_with_strides() {
        let g = Grid::new(3.0, 2.0, 0.0, 0.0, 1.0, 4).unwrap();
        let values: Vec<f64> = (0..6).map(|i| i as f64 * 0.1).collect();
        let mut map = Float32MultiArray::default();
        fill_map_raw(&g, &values, &mut map);
        let dims: Vec<(String, u32, u32)> = map
            .layout
            .dim
            .iter()
            .map(|d| (d.label.clone(), d.size, d.stride))
            .collect();
        assert_eq!(dims, [("row".to_string(), 2, 6), ("col".to_string(), 3, 3)]);
        assert_eq!(map.data[4], 0.4f32);

        let mut beliefs = Float32MultiArray::default();
        fill_beliefs_raw(
            &g,
            &[values.clone(), values.clone()],
            &mut beliefs,
            usize::MAX,
        );
        assert_eq!(beliefs.layout.dim[0].label, "obstacle");
        assert_eq!(
            (beliefs.layout.dim[0].size, beliefs.layout.dim[0].stride),
            (2, 12)
        );
        // Element [1][1][2] sits at 1 * stride[1] + 1 * stride[2] + 2 = 6 + 3 + 2.
        assert_eq!(beliefs.data.len(), 12);
        assert_eq!(beliefs.data[6 + 3 + 2], 0.5f32);
    }

    #[test]
    fn belief_fills_across_the_cores_write_the_serial_bytes() {
        let g = Grid::new(7.0, 5.0, -1.0, 2.0, 1.0, 4).unwrap();
        // Values over [0, 1] with halves and the ends, different per obstacle.
        let occupancy: Vec<Vec<f64>> = (0..5)
            .map(|i| {
                (0..g.cells_xy())
                    .map(|c| ((c * 7 + i * 3) % 21) as f64 / 20.0)
                    .collect()
            })
            .collect();
        let stamp = Time { sec: 3, nanosec: 5 };
        let run = |parallel_min_cells: usize| {
            let mut grids = vec![OccupancyGrid::default(); occupancy.len()];
            let mut refs: Vec<&mut OccupancyGrid> = grids.iter_mut().collect();
            fill_belief_grids(&g, &occupancy, stamp, "map", &mut refs, parallel_min_cells);
            // A raw buffer left longer by an earlier tick, which every entry must overwrite.
            let mut raw = Float32MultiArray {
                data: vec![7.0; 3 * occupancy.len() * g.cells_xy()],
                ..Default::default()
            };
            fill_beliefs_raw(&g, &occupancy, &mut raw, parallel_min_cells);
            (grids, raw)
        };
        let (serial_grids, serial_raw) = run(usize::MAX);
        let (parallel_grids, parallel_raw) = run(0);
        assert_eq!(serial_grids, parallel_grids);
        assert_eq!(serial_raw, parallel_raw);
        for (p, out) in occupancy.iter().zip(&serial_grids) {
            let mut one = OccupancyGrid::default();
            fill_occupancy_grid(&g, p, stamp, "map", &mut one);
            assert_eq!(&one, out);
        }
        let expected: Vec<f32> = occupancy.iter().flatten().map(|&p| p as f32).collect();
        assert_eq!(serial_raw.data, expected);
    }
}
