//! The remap's own tests: conservation, the first moment, walls, the skipping of empty rows and
//! columns, and the AVX2 build against the portable one.

use std::f64::consts::PI;

use super::*;

#[test]
fn shifts_split_into_whole_and_fraction() {
    assert_eq!(split_shift(2.5), (2, 0.5));
    assert_eq!(split_shift(-2.5), (-3, 0.5));
    assert_eq!(split_shift(3.0), (3, 0.0));
    // cos(pi/2) * 2.5 cells is 1.5e-16, not 0: snapped to no shift at all.
    assert_eq!(split_shift((0.5 * PI).cos() * 2.5), (0, 0.0));
    assert_eq!(split_shift(-1e-16), (0, 0.0));
    assert_eq!(split_shift(1.0 - 1e-12), (1, 0.0));
}

/// A smooth bump of unit mass on a row of 40 cells, centred at `centre` (cells).
fn bump(centre: f64, width: f64) -> Vec<f64> {
    let row: Vec<f64> = (0..40)
        .map(|i| (-0.5 * ((i as f64 + 0.5 - centre) / width).powi(2)).exp())
        .collect();
    let total: f64 = row.iter().sum();
    row.into_iter().map(|m| m / total).collect()
}

fn centroid(row: &[f64]) -> f64 {
    row.iter()
        .enumerate()
        .map(|(i, m)| (i as f64 + 0.5) * m)
        .sum::<f64>()
        / row.iter().sum::<f64>()
}

/// The x pass alone on one row between two walls: row shifted by `d` cells.
fn remap_row(row: &[f64], d: f64, scheme: ShiftScheme) -> Vec<f64> {
    let window = Window {
        x0: 0,
        y0: 0,
        nx: row.len(),
        ny: 1,
    };
    let mv = Move::new(scheme, (d, 0.0), 1.0);
    let mut outs = vec![vec![0.0; row.len()]];
    let mut extents = [Extent::EMPTY];
    let mut remap = Remap::default();
    remap.rows(
        Source::whole(row, window),
        None,
        window,
        (true, true),
        &[mv],
        &mut outs,
        &mut extents,
    );
    outs.pop().unwrap()
}

#[test]
fn remaps_conserve_mass_and_move_the_centroid_by_the_shift() {
    for scheme in [
        ShiftScheme::Bilinear,
        ShiftScheme::LinearLimited,
        ShiftScheme::Parabolic,
    ] {
        for d in [2.5, -1.3, 0.7, 4.0, -0.25] {
            let row = bump(17.3, 1.5);
            let out = remap_row(&row, d, scheme);
            assert!((out.iter().sum::<f64>() - 1.0).abs() < 1e-14);
            assert!(out.iter().all(|&m| m >= 0.0));
            // The first moment moves by exactly the shift: bilinear by construction, the
            // others by the fix-up after the clip.
            let tol = 1e-12;
            let moved = centroid(&out) - centroid(&row);
            assert!((moved - d).abs() < tol, "{scheme:?} by {d}: moved {moved}");
        }
    }
}

#[test]
fn a_wall_keeps_all_mass_and_a_whole_shift_is_exact() {
    let row = bump(36.0, 1.0);
    let out = remap_row(&row, 7.5, ShiftScheme::Parabolic);
    assert!((out.iter().sum::<f64>() - 1.0).abs() < 1e-14);
    assert!(out[39] > 0.9);
    let row = bump(10.0, 0.7);
    let out = remap_row(&row, 3.0, ShiftScheme::Parabolic);
    assert_eq!(out[3..], row[..37]);
}

#[test]
fn column_remap_equals_row_remap_transposed() {
    let row = bump(17.3, 1.2);
    // A 3-wide layer whose columns all carry the bump.
    let layer: Vec<f64> = row.iter().flat_map(|&m| [m, m, m]).collect();
    let window = Window {
        x0: 0,
        y0: 0,
        nx: 3,
        ny: 40,
    };
    let extent = Extent {
        x0: 0,
        x1: 3,
        y0: 0,
        y1: 40,
    };
    let mut by_columns = vec![0.0; 120];
    let shift = Shift::new(ShiftScheme::Parabolic, -2.3);
    let mut remap = Remap::default();
    let scheme = ShiftScheme::Parabolic;
    remap.columns(
        &layer,
        window,
        extent,
        shift,
        &mut by_columns,
        (true, true),
        Write::Add,
    );
    let by_row = remap_row(&row, -2.3, scheme);
    for (i, m) in by_row.iter().enumerate() {
        assert!((by_columns[3 * i] - m).abs() < 1e-16 && (by_columns[3 * i + 2] - m).abs() < 1e-16);
    }
}

#[test]
fn zero_rows_and_columns_are_skipped_without_changing_the_result() {
    // A layer whose mass fills only a block: the passes over the block's extent give what
    // the passes over the whole window give.
    let window = Window {
        x0: 0,
        y0: 0,
        nx: 12,
        ny: 10,
    };
    let mut layer = vec![0.0; 120];
    for iy in 3..6 {
        for ix in 4..8 {
            layer[iy * 12 + ix] = 1.0 + (ix * iy) as f64 * 0.1;
        }
    }
    for scheme in [ShiftScheme::Parabolic, ShiftScheme::LinearLimited] {
        let mv = Move::new(scheme, (1.4, -1.7), 0.8);
        let mut outs = vec![vec![0.0; 120]];
        let mut extents = [Extent::EMPTY];
        let mut remap = Remap::default();
        let (src, walls) = (Source::whole(&layer, window), (false, false));
        remap.rows(src, None, window, walls, &[mv], &mut outs, &mut extents);
        // The rows with mass, and the line of their columns 4..8 and one more, rounded up
        // to eight cells, moved by one and clipped to the row.
        assert_eq!(
            extents[0],
            Extent {
                x0: 5,
                x1: 12,
                y0: 3,
                y1: 6
            }
        );
        let full = Extent {
            x0: 0,
            x1: 12,
            y0: 0,
            y1: 10,
        };
        // Set overwrites whatever was there; Add onto zeros gives the same.
        let (mut skipped, mut whole) = (vec![7.0; 120], vec![0.0; 120]);
        remap.columns(
            &outs[0],
            window,
            extents[0],
            mv.y,
            &mut skipped,
            walls,
            Write::Set,
        );
        // (The whole window's edge rows are empty, but as far as the pass knows its mass
        // could reach past them: walls there.)
        let edges = (true, true);
        remap.columns(&outs[0], window, full, mv.y, &mut whole, edges, Write::Add);
        assert_eq!(skipped, whole);
        let total: f64 = whole.iter().sum();
        assert!((total - 0.8 * layer.iter().sum::<f64>()).abs() < 1e-12);
    }
}

/// The layer the builds are compared on: 23 x 17 cells (lines of 23 leave masked tails) of
/// uneven mass, its first 40 cells empty, with uneven heading weights `h` and its full extent.
#[cfg(target_arch = "x86_64")]
fn build_comparison_layer() -> (Window, Vec<f64>, Vec<f64>, Extent) {
    let window = Window {
        x0: 0,
        y0: 0,
        nx: 23,
        ny: 17,
    };
    let mut layer: Vec<f64> = (0..window.cells())
        .map(|i| ((i * 7919) % 101) as f64 * 0.01)
        .collect();
    layer[..40].iter_mut().for_each(|m| *m = 0.0);
    let h: Vec<f64> = (0..window.cells())
        .map(|i| 0.2 + (i % 13) as f64 * 0.05)
        .collect();
    let full = Extent {
        x0: 0,
        x1: 23,
        y0: 0,
        y1: 17,
    };
    (window, layer, h, full)
}

#[cfg(target_arch = "x86_64")]
#[test]
fn the_avx2_build_gives_the_portable_builds_bits() {
    // Rust never fuses a multiply and an add on its own, so the AVX2 build of the passes
    // does the same operations in the same order as the portable one.
    if !std::is_x86_feature_detected!("avx2") {
        println!("no AVX2 on this CPU: only the portable build runs");
        return;
    }
    let (window, layer, h, full) = build_comparison_layer();
    for scheme in [
        ShiftScheme::Parabolic,
        ShiftScheme::LinearLimited,
        ShiftScheme::Bilinear,
    ] {
        let moves = [
            Move::new(scheme, (1.3, -2.6), 0.7),
            Move::new(scheme, (-0.4, 0.0), 0.3),
        ];
        let walls = (true, true);
        let mut remap = Remap::default();
        let (mut fast, mut portable) = (vec![vec![0.0; 391]; 2], vec![vec![0.0; 391]; 2]);
        let (mut e1, mut e2) = ([Extent::EMPTY; 2], [Extent::EMPTY; 2]);
        let (src, weights) = (Source::whole(&layer, window), Some((&h[..], 23)));
        // SAFETY: the CPU has AVX2, checked above.
        unsafe { remap.rows_avx2(src, weights, window, walls, &moves, &mut fast, &mut e1) };
        remap.rows_portable(src, weights, window, walls, &moves, &mut portable, &mut e2);
        assert_eq!((&fast, e1), (&portable, e2), "{scheme:?} x pass");
        for write in [Write::Set, Write::Add] {
            let (mut a, mut b) = (layer.clone(), layer.clone());
            let y = moves[0].y;
            // SAFETY: as above.
            unsafe { remap.columns_avx2(&fast[0], window, full, y, &mut a, walls, write) };
            remap.columns_portable(&fast[0], window, full, y, &mut b, walls, write);
            assert_eq!(a, b, "{scheme:?} y pass");
        }
    }
}

/// The largest difference between two layers' values.
fn largest_difference(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

/// Whether this CPU runs the AVX-512 build (AVX-512F and FMA); says so when it does not, so
/// that a test that returns early is seen to.
#[cfg(target_arch = "x86_64")]
fn avx512_runs_here() -> bool {
    let runs = wide();
    if !runs {
        println!("no AVX-512F and FMA on this CPU: the AVX-512 build does not run");
    }
    runs
}

#[cfg(target_arch = "x86_64")]
#[test]
fn the_avx512_build_is_the_portable_one_to_rounding() {
    // The AVX-512 build fuses the multiply-adds of the parabolic pieces and the placement, so
    // each value rounds once where the portable build rounds twice: the same passes, a few
    // units in the last place apart (values here up to 1.7, so 1e-15 is some eight of them),
    // and still non-negative and mass-conserving. Lines of 23 cells leave masked tails.
    if !avx512_runs_here() {
        return;
    }
    let (window, mut layer, h, full) = build_comparison_layer();
    layer[200..205].iter_mut().for_each(|m| *m = 0.0);
    let tolerance = 1e-15;
    for scheme in [
        ShiftScheme::Parabolic,
        ShiftScheme::LinearLimited,
        ShiftScheme::Bilinear,
    ] {
        for (d, walls) in [((1.3, -2.6), (true, true)), ((-0.4, 0.7), (true, true))] {
            let moves = [
                Move::new(scheme, d, 0.7),
                Move::new(scheme, (-2.4, 0.0), 0.3),
            ];
            let mut remap = Remap::default();
            let (mut fast, mut portable) = (vec![vec![0.0; 391]; 2], vec![vec![0.0; 391]; 2]);
            let (mut e1, mut e2) = ([Extent::EMPTY; 2], [Extent::EMPTY; 2]);
            let src = Source::whole(&layer, window);
            for weights in [None, Some((&h[..], 23))] {
                // SAFETY: the CPU has AVX-512F, FMA and AVX2, checked above.
                unsafe {
                    remap.rows_avx512(src, weights, window, walls, &moves, &mut fast, &mut e1)
                };
                let out = &mut portable;
                remap.rows_portable(src, weights, window, walls, &moves, out, &mut e2);
                assert_eq!(e1, e2, "{scheme:?} x pass extents");
                for (f, p) in fast.iter().zip(&portable) {
                    let worst = largest_difference(f, p);
                    assert!(worst <= tolerance, "{scheme:?} x pass: {worst:e}");
                    assert!(f.iter().all(|&m| m >= 0.0), "{scheme:?} x pass negative");
                }
            }
            let moved: f64 = fast[0].iter().sum();
            let expected = 0.7 * layer.iter().zip(&h).map(|(m, h)| m * h).sum::<f64>();
            assert!(
                (moved - expected).abs() < 1e-13,
                "{scheme:?}: {moved} {expected}"
            );
            for write in [Write::Set, Write::Add] {
                let (mut a, mut b) = (layer.clone(), layer.clone());
                let y = moves[0].y;
                // SAFETY: as above.
                unsafe { remap.columns_avx512(&fast[0], window, full, y, &mut a, walls, write) };
                remap.columns_portable(&fast[0], window, full, y, &mut b, walls, write);
                let worst = largest_difference(&a, &b);
                assert!(worst <= tolerance, "{scheme:?} y pass: {worst:e}");
                assert!(a.iter().all(|&m| m >= 0.0), "{scheme:?} y pass negative");
                let (sum_a, sum_b): (f64, f64) = (a.iter().sum(), b.iter().sum());
                assert!((sum_a - sum_b).abs() < 1e-13, "{scheme:?} y pass mass");
            }
            // A part of the layer (zero outside it, columns 3..18 leaving a tail of 7 and rows
            // 2..15) written over stale values, and piled at both walls by long shifts.
            let part = Extent {
                x0: 3,
                x1: 18,
                y0: 2,
                y1: 15,
            };
            let src: Vec<f64> = (0..window.cells())
                .map(|i| {
                    let (ix, iy) = (i % 23, i / 23);
                    let inside = (3..18).contains(&ix) && (2..15).contains(&iy);
                    if inside {
                        fast[0][i]
                    } else {
                        0.0
                    }
                })
                .collect();
            for dy in [-4.3, 5.6] {
                let y = Shift::new(scheme, dy);
                let (mut a, mut b) = (vec![7.0; 391], vec![7.0; 391]);
                // SAFETY: as above.
                unsafe { remap.columns_avx512(&src, window, part, y, &mut a, walls, Write::Set) };
                remap.columns_portable(&src, window, part, y, &mut b, walls, Write::Set);
                let worst = largest_difference(&a, &b);
                assert!(worst <= tolerance, "{scheme:?} part by {dy}: {worst:e}");
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[test]
fn the_avx512_y_pass_over_short_and_piled_columns_is_the_portable_one_to_rounding() {
    // The AVX-512 y pass runs a strip's rows in parts: those whose stencil reaches a source row
    // three below, the last three, and the placement's rows below the window, inside it and
    // above it, then the row after the last. Extents of one to five rows and of one to
    // seventeen columns (a strip, a masked tail, both), shifted inside the window and far
    // enough to pile at either wall, set and added onto stale values.
    if !avx512_runs_here() {
        return;
    }
    let window = Window {
        x0: 0,
        y0: 0,
        nx: 21,
        ny: 9,
    };
    let walls = (true, true);
    for (rows, (x0, x1)) in
        (1..=5).flat_map(|r| [(0, 1), (2, 10), (3, 20), (0, 21)].map(|x| (r, x)))
    {
        let (y0, y1) = (2, 2 + rows);
        let part = Extent { x0, x1, y0, y1 };
        let src: Vec<f64> = (0..window.cells())
            .map(|i| {
                let (ix, iy) = (i % 21, i / 21);
                let inside = (x0..x1).contains(&ix) && (y0..y1).contains(&iy);
                if inside {
                    0.05 + ((i * 37) % 23) as f64 * 0.04
                } else {
                    0.0
                }
            })
            .collect();
        for dy in [-9.5, -2.6, -0.3, 0.45, 1.7, 4.2, 8.9] {
            let y = Shift::new(ShiftScheme::Parabolic, dy);
            for write in [Write::Set, Write::Add] {
                let (mut a, mut b) = (vec![0.3; 189], vec![0.3; 189]);
                let mut remap = Remap::default();
                // SAFETY: the CPU has AVX-512F, FMA and AVX2, checked above.
                unsafe { remap.columns_avx512(&src, window, part, y, &mut a, walls, write) };
                remap.columns_portable(&src, window, part, y, &mut b, walls, write);
                let worst = largest_difference(&a, &b);
                let case = format!("{rows} rows, columns {x0}..{x1}, by {dy}, {write:?}");
                assert!(worst <= 1e-15, "{case}: {worst:e}");
                assert!(a.iter().all(|&m| m >= 0.0), "{case}: negative");
                let (sum_a, sum_b): (f64, f64) = (a.iter().sum(), b.iter().sum());
                assert!((sum_a - sum_b).abs() < 1e-13, "{case}: mass");
            }
        }
    }
}

#[test]
fn a_pass_over_the_same_source_gives_what_a_fresh_one_does() {
    // The later legs read one pooled layer once per heading, each time with other weights:
    // the lines and spans kept from the first pass must give what a fresh search does, also
    // where the new weights zero a row's end cells.
    let window = Window {
        x0: 0,
        y0: 0,
        nx: 19,
        ny: 11,
    };
    let layer: Vec<f64> = (0..window.cells())
        .map(|i| {
            if (i / 19) % 4 == 0 {
                0.0
            } else {
                ((i * 31) % 17) as f64 * 0.1
            }
        })
        .collect();
    let first: Vec<f64> = (0..window.cells())
        .map(|i| 0.3 + (i % 5) as f64 * 0.1)
        .collect();
    let mut second: Vec<f64> = (0..window.cells())
        .map(|i| 0.9 - (i % 7) as f64 * 0.1)
        .collect();
    second.iter_mut().step_by(19).for_each(|h| *h = 0.0);
    let mv = [Move::new(ShiftScheme::Parabolic, (1.6, -0.7), 0.5)];
    let walls = (true, true);
    let pass = |remap: &mut Remap, h: &[f64]| {
        let (mut out, mut extent) = (vec![vec![0.0; window.cells()]], [Extent::EMPTY]);
        let (src, weights) = (Source::whole(&layer, window), Some((h, 19)));
        remap.rows(src, weights, window, walls, &mv, &mut out, &mut extent);
        (out, extent)
    };
    let mut kept = Remap::default();
    pass(&mut kept, &first);
    kept.same_source();
    let again = pass(&mut kept, &second);
    assert_eq!(again, pass(&mut Remap::default(), &second));
}

/// The x passes of the AVX-512 and the portable build over `layer` (and `h`), from outputs of
/// stale values: their outputs and extents ([`x_pass_of`]).
#[cfg(target_arch = "x86_64")]
fn both_x_passes(
    layer: &[f64],
    weights: Option<(&[f64], usize)>,
    window: Window,
    walls: (bool, bool),
    moves: &[Move],
) -> [(Vec<Vec<f64>>, Vec<Extent>); 2] {
    let src = Source::whole(layer, window);
    [true, false].map(|wide| x_pass_of(wide, src, weights, window, walls, moves))
}

#[cfg(target_arch = "x86_64")]
#[test]
fn the_avx512_x_pass_eight_rows_at_a_time_is_the_portable_one_to_rounding() {
    // 21 rows (two blocks of eight and one of five) of 29 cells, rows of uneven spans: some
    // against the left wall, some against the right, some of one cell, rows 4 and 9..12
    // empty; the weights zero row 14 and the end cells of others. The moves: fractions either
    // way, a whole shift among them (done row by row), and long shifts that pile at either
    // wall, where some rows land wholly beyond it (done row by row) and others do not.
    if !avx512_runs_here() {
        return;
    }
    let window = Window {
        x0: 0,
        y0: 0,
        nx: 29,
        ny: 21,
    };
    let layer: Vec<f64> = (0..window.cells())
        .map(|i| {
            let (ix, iy) = (i % 29, i / 29);
            let (a, b) = match iy {
                4 | 9..=11 => (0, 0),
                _ if iy % 3 == 0 => (0, 5 + iy),
                _ if iy % 3 == 1 => (20 - iy % 7, 29),
                _ => (3 + iy % 11, 4 + iy % 11 + (iy % 2) * 9),
            };
            if (a..b).contains(&ix) {
                0.05 + ((i * 7919) % 97) as f64 * 0.015
            } else {
                0.0
            }
        })
        .collect();
    let h: Vec<f64> = (0..window.cells())
        .map(|i| match (i % 29, i / 29) {
            (_, 14) => 0.0,
            (ix, iy) if (ix + iy) % 9 == 0 => 0.0,
            _ => 0.3 + (i % 11) as f64 * 0.06,
        })
        .collect();
    let walls = (true, true);
    let tolerance = 1e-15;
    let scheme = ShiftScheme::Parabolic;
    let sets: [&[(f64, f64)]; 3] = [
        &[(1.3, 0.9), (-2.6, 0.4), (3.0, 0.2), (0.45, 1.0)],
        &[(-21.7, 0.6), (19.4, 0.8)],
        &[(-7.2, 1.0)],
    ];
    for set in sets {
        let moves: Vec<Move> = set
            .iter()
            .map(|&(d, scale)| Move::new(scheme, (d, 0.0), scale))
            .collect();
        for weights in [None, Some((&h[..], 29))] {
            let [(fast, e1), (portable, e2)] =
                both_x_passes(&layer, weights, window, walls, &moves);
            assert_eq!(e1, e2, "extents of {set:?}");
            for (((f, p), &(d, scale)), e) in fast.iter().zip(&portable).zip(set).zip(&e1) {
                // (Piles at a wall hold most of a row, values up to some 15: the tolerance is
                // relative to the largest value.)
                let worst = largest_difference(f, p);
                let largest = p.iter().fold(1.0, |m: f64, &v| m.max(v));
                assert!(
                    worst <= tolerance * largest,
                    "by {d}: {worst:e} of {largest}"
                );
                assert!(f.iter().all(|&m| m >= 0.0), "by {d}: negative");
                // Every row keeps its mass, scaled, inside the extent (outside it the stale
                // values stand): none leaves at the walls.
                let weighted = |i: usize| layer[i] * weights.map_or(1.0, |(h, _)| h[i]);
                for iy in e.y0..e.y1 {
                    let moved: f64 = f[iy * 29 + e.x0..iy * 29 + e.x1].iter().sum();
                    let had: f64 = (iy * 29..(iy + 1) * 29).map(weighted).sum();
                    assert!((moved - scale * had).abs() < 1e-13, "row {iy} by {d}");
                }
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[test]
fn the_avx512_x_pass_inside_a_window_with_margins_is_the_portable_one_to_rounding() {
    // No walls: a window whose margin keeps every piece inside, mass in a block of rows
    // 3..14 and columns 6..17 (the line's columns from there), 11 rows with mass.
    if !avx512_runs_here() {
        return;
    }
    let window = Window {
        x0: 2,
        y0: 1,
        nx: 24,
        ny: 16,
    };
    let layer: Vec<f64> = (0..window.cells())
        .map(|i| {
            let (ix, iy) = (i % 24, i / 24);
            let inside = (6..17).contains(&ix) && (3..14).contains(&iy);
            if inside {
                ((i * 31) % 13) as f64 * 0.1
            } else {
                0.0
            }
        })
        .collect();
    // Whole-field weights: rows of 30 cells, read from (2, 1).
    let h: Vec<f64> = (0..30 * 20).map(|i| 0.1 + (i % 7) as f64 * 0.12).collect();
    let moves = [
        Move::new(ShiftScheme::Parabolic, (2.7, 0.0), 0.5),
        Move::new(ShiftScheme::Parabolic, (-3.35, 0.0), 0.5),
    ];
    for weights in [None, Some((&h[..], 30))] {
        let [(fast, e1), (portable, e2)] =
            both_x_passes(&layer, weights, window, (false, false), &moves);
        assert_eq!(e1, e2);
        for (f, p) in fast.iter().zip(&portable) {
            let worst = largest_difference(f, p);
            assert!(worst <= 1e-15, "{worst:e}");
        }
    }
}

/// One x pass of `moves` over `src`, from outputs of stale values, in the portable build or
/// (`wide`) the AVX-512 one (the caller checks that the CPU runs it): the outputs and extents.
fn x_pass_of(
    wide: bool,
    src: Source<'_>,
    weights: Option<(&[f64], usize)>,
    window: Window,
    walls: (bool, bool),
    moves: &[Move],
) -> (Vec<Vec<f64>>, Vec<Extent>) {
    let mut remap = Remap::default();
    let mut outs = vec![vec![7.0; window.cells()]; moves.len()];
    let mut extents = vec![Extent::EMPTY; moves.len()];
    let (o, e) = (&mut outs[..], &mut extents[..]);
    #[cfg(target_arch = "x86_64")]
    if wide {
        // SAFETY: the caller checks that the CPU has AVX-512F, FMA and AVX2.
        unsafe { remap.rows_avx512(src, weights, window, walls, moves, o, e) };
        return (outs, extents);
    }
    assert!(!wide, "the AVX-512 build exists on x86_64 only");
    remap.rows_portable(src, weights, window, walls, moves, o, e);
    (outs, extents)
}

/// A seeded layer for [`a_pass_over_a_layer_laid_in_the_old_window_is_the_pass_over_it_re_laid_to_the_bit`]:
/// an old window of a `field` (nx, ny) of up to 20 x 18 cells, grown by 0 to 5 cells on each
/// side and clipped at the field's edges; the ends of a row that are field edges or have a
/// margin under 4 cells walls; values laid over the old window (some cells and, with more than
/// two rows, one row empty) and the same values re-laid over the grown one, zero around them.
/// Returns (old, grown, walls, values, re-laid).
fn seeded_laid_layer(
    random: &mut impl FnMut() -> f64,
    (field_nx, field_ny): (usize, usize),
) -> (Window, Window, (bool, bool), Vec<f64>, Vec<f64>) {
    let mut pick = |n: usize| (random() * n as f64) as usize;
    let (nx, ny) = (1 + pick(20), 1 + pick(18));
    let old = Window {
        x0: pick(field_nx - nx + 1),
        y0: pick(field_ny - ny + 1),
        nx,
        ny,
    };
    // The margins left, right, below, above, clipped at the field's edges.
    let [l, r, b, a] = [(); 4].map(|_| pick(6));
    let (x0, y0) = (old.x0.saturating_sub(l), old.y0.saturating_sub(b));
    let (x1, y1) = ((old.x1() + r).min(field_nx), (old.y1() + a).min(field_ny));
    let window = Window {
        x0,
        y0,
        nx: x1 - x0,
        ny: y1 - y0,
    };
    let walls = (
        x0 == 0 || old.x0 - x0 < 4,
        x1 == field_nx || x1 - old.x1() < 4,
    );
    let mut values: Vec<f64> = (0..old.cells())
        .map(|_| (random() - 0.2).max(0.0))
        .collect();
    if ny > 2 {
        let empty = (random() * ny as f64) as usize;
        values[empty * nx..(empty + 1) * nx].fill(0.0);
    }
    let mut relaid = vec![0.0; window.cells()];
    for (row, iy) in values.chunks_exact(nx).zip(old.y0..) {
        let start = (iy - y0) * window.nx + old.x0 - x0;
        relaid[start..start + nx].copy_from_slice(row);
    }
    (old, window, walls, values, relaid)
}

/// The outputs of an x pass as bits, with its extents.
fn pass_bits((outs, extents): &(Vec<Vec<f64>>, Vec<Extent>)) -> (Vec<Vec<u64>>, Vec<Extent>) {
    let outs = outs
        .iter()
        .map(|o| o.iter().map(|v| v.to_bits()).collect())
        .collect();
    (outs, extents.clone())
}

/// The first x pass of a prediction step reads each layer where the belief's old window laid
/// it inside the grown window (`Source::within`): it must give, to the bit, what the pass over
/// the layer re-laid over the grown window (as `Belief::grow_to` lays it) gives, in the
/// portable build and the AVX-512 one (its blocks of eight rows and the rows it leaves). Seeded
/// layers of old windows of a 37 x 29 field grown on every side, on some, on none
/// ([`seeded_laid_layer`]); moves with and without a fraction, of each scheme, some long enough
/// to pile at the walls; with and without whole-field weights.
#[test]
fn a_pass_over_a_layer_laid_in_the_old_window_is_the_pass_over_it_re_laid_to_the_bit() {
    let field = (37, 29);
    let mut state = 15u64;
    let mut random = move || {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1);
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let h: Vec<f64> = (0..field.0 * field.1)
        .map(|i| 0.1 + (i % 11) as f64 * 0.08)
        .collect();
    let mut builds = vec![false];
    #[cfg(target_arch = "x86_64")]
    if avx512_runs_here() {
        builds.push(true);
    }
    for case in 0..60 {
        let (old, window, walls, values, relaid) = seeded_laid_layer(&mut random, field);
        for scheme in [ShiftScheme::Parabolic, ShiftScheme::Bilinear] {
            let moves: Vec<Move> = [
                (1.3, 0.7),
                (-2.6, 0.3),
                (2.0, 0.5),
                (-7.4, 0.2),
                (0.45, 1.0),
            ]
            .iter()
            .map(|&(d, scale)| Move::new(scheme, (d, 0.0), scale))
            .collect();
            for weights in [None, Some((&h[..], field.0))] {
                for &wide in &builds {
                    let pass = |src| x_pass_of(wide, src, weights, window, walls, &moves);
                    let laid = pass(Source::within(&values, old, window));
                    let whole = pass(Source::whole(&relaid, window));
                    let what = format!("case {case}: {old:?} in {window:?}, {scheme:?}");
                    let what = format!("{what}, weights {}, wide {wide}", weights.is_some());
                    assert_eq!(pass_bits(&laid), pass_bits(&whole), "{what}");
                    assert!(
                        laid.1.iter().any(|e| !e.is_empty()),
                        "{what}: nothing moved"
                    );
                }
            }
        }
    }
}
