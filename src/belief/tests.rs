//! The belief's own tests: growth and the cut in place against beliefs laid out afresh, the
//! marginal the cut makes and its forgetting, the moments against their closed forms.

use super::*;

fn small_grid() -> Grid {
    Grid::new(6.0, 4.0, 0.0, 0.0, 1.0, 4).unwrap()
}

#[test]
fn uniform_belief_sums_to_one_and_spreads_evenly() {
    let g = small_grid();
    let b = Belief::uniform(&g, 0.0);
    assert!((b.total() - 1.0).abs() < 1e-12);
    let m = b.field_marginal(&g);
    assert!(m.iter().all(|p| (p - 1.0 / 24.0).abs() < 1e-15));
}

/// A belief over 2 x 2 cells of [`small_grid`], its 16 cells' masses in the ratio 1..=16.
fn numbered() -> Belief {
    let w = Window {
        x0: 2,
        y0: 1,
        nx: 2,
        ny: 2,
    };
    let mass: Vec<f64> = (1..=16).map(f64::from).collect();
    Belief::from_mass(w, 4, mass, 0.0).unwrap()
}

#[test]
fn growing_keeps_every_cell_in_place() {
    let g = small_grid();
    let mut b = numbered();
    let w = b.window();
    let before: Vec<f64> = (0..4)
        .flat_map(|k| (0..4).flat_map(move |iy| (0..6).map(move |ix| (k, iy, ix))))
        .map(|(k, iy, ix)| b.get(k, Cell::new(ix, iy)))
        .collect();
    b.grow_to(w.grown(2, &g));
    assert_eq!(b.window(), g.full_window());
    let after: Vec<f64> = (0..4)
        .flat_map(|k| (0..4).flat_map(move |iy| (0..6).map(move |ix| (k, iy, ix))))
        .map(|(k, iy, ix)| b.get(k, Cell::new(ix, iy)))
        .collect();
    assert_eq!(before, after);
    assert!((b.total() - 1.0).abs() < 1e-12);
}

#[test]
fn re_laying_in_a_buffer_that_held_other_windows_gives_what_a_fresh_belief_gets() {
    // grow_to and restrict_to re-lay the mass in place, in a buffer that held the mass of
    // larger windows before: no stale value may show in the result.
    let g = small_grid();
    let fresh = numbered();
    let small = fresh.window();
    let mut b = Belief::uniform(&g, 0.0);
    b.restrict_to(small).unwrap();
    b.mass_mut().copy_from_slice(fresh.mass());
    // (Not a clone of `b`: a clone's buffer holds its window only.)
    let (mut grown, mut b_grown) = (fresh.clone(), b);
    for window in [small.grown(1, &g), g.full_window()] {
        grown.grow_to(window);
        b_grown.grow_to(window);
        assert_eq!(b_grown, grown);
    }
    b_grown.restrict_to(small).unwrap();
    assert_eq!(b_grown, fresh);
    // A refused cut leaves the belief as it was.
    let mut c = grown.clone();
    c.mass_mut().fill(0.0);
    let zeroed = c.clone();
    assert!(c.restrict_to(small).is_err());
    assert_eq!(c, zeroed);
}

/// Seeded draws below n from an LCG.
fn seeded(mut state: u64) -> impl FnMut(usize) -> usize {
    move |n| {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1);
        (state >> 33) as usize % n
    }
}

/// Growing against the belief laid out afresh: seeded windows of a 12 x 9 field grown by
/// every margin (at the walls too, where rows overlap where they land), in buffers that held
/// larger windows before (stale values beyond the mass), cell by cell to the bit.
#[test]
fn growing_in_place_lays_every_cell_where_a_fresh_belief_has_it() {
    let g = Grid::new(12.0, 9.0, 0.0, 0.0, 1.0, 4).unwrap();
    let mut random = seeded(11);
    for _ in 0..200 {
        let (nx, ny) = (1 + random(6), 1 + random(5));
        let (x0, y0) = (random(g.nx - nx + 1), random(g.ny - ny + 1));
        let small = Window { x0, y0, nx, ny };
        let mass: Vec<f64> = (0..small.cells() * 4).map(|i| 1.0 + i as f64).collect();
        let fresh = Belief::from_mass(small, 4, mass, 0.0).unwrap();
        // A buffer that held the whole field, then cut to `small`.
        let mut b = Belief::uniform(&g, 0.0);
        b.mass_mut().iter_mut().for_each(|m| *m = f64::NAN);
        b.mass_mut()[..small.cells() * 4].copy_from_slice(fresh.mass());
        b.window = small;
        b.mass.truncate(small.cells() * 4);
        let grown = small.grown(1 + random(4), &g);
        b.grow_to(grown);
        let mut want = vec![0.0; grown.cells() * 4];
        for (k, layer) in want.chunks_exact_mut(grown.cells()).enumerate() {
            for iy in grown.y0..grown.y1() {
                for ix in grown.x0..grown.x1() {
                    let cell = Cell::new(ix, iy);
                    layer[grown.offset(cell)] = fresh.get(k, cell);
                }
            }
        }
        assert_eq!(b.window(), grown);
        let bits = |m: &[f64]| m.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(b.mass()), bits(&want), "{small:?} -> {grown:?}");
    }
}

/// The (x, y) marginal by its definition: each cell's masses added from zero, heading
/// layer after heading layer, as bits.
fn summed_layers(b: &Belief) -> Vec<u64> {
    let cells = b.window().cells();
    let mut out = vec![0.0f64; cells];
    for k in 0..b.heading_bins() {
        for (c, o) in out.iter_mut().enumerate() {
            *o += b.mass()[k * cells + c];
        }
    }
    out.iter().map(|v| v.to_bits()).collect()
}

fn marginal_bits(b: &Belief) -> Vec<u64> {
    b.xy_marginal().iter().map(|v| v.to_bits()).collect()
}

/// The cut makes the marginal as it scales the kept rows: seeded beliefs of a 12 x 9 field
/// (uneven masses, so that the order of the additions shows in the bits) cut to seeded
/// windows inside them (at their corners too, where a kept row overlaps where it lands),
/// the marginal known after the cut and, to the bit, the layers of the cut mass summed.
#[test]
fn the_cut_makes_the_marginal_of_the_mass_it_keeps_to_the_bit() {
    let g = Grid::new(12.0, 9.0, 0.0, 0.0, 1.0, 5).unwrap();
    let mut random = seeded(29);
    for _ in 0..200 {
        let (nx, ny) = (1 + random(12), 1 + random(9));
        let (x0, y0) = (random(g.nx - nx + 1), random(g.ny - ny + 1));
        let w = Window { x0, y0, nx, ny };
        let mass = (0..w.cells() * 5).map(|_| 1e-3 + random(1000) as f64 / 7.0);
        let mut b = Belief::from_mass(w, 5, mass.collect(), 0.0).unwrap();
        let (kx, ky) = (1 + random(nx), 1 + random(ny));
        let kept = Window {
            x0: x0 + random(nx - kx + 1),
            y0: y0 + random(ny - ky + 1),
            nx: kx,
            ny: ky,
        };
        b.restrict_to(kept).unwrap();
        assert_eq!(b.window(), kept);
        if kept != w {
            assert_eq!(
                b.marginal.len(),
                kept.cells(),
                "{w:?} -> {kept:?}: not made"
            );
        }
        assert_eq!(marginal_bits(&b), summed_layers(&b), "{w:?} -> {kept:?}");
    }
}

/// A marginal made by a cut is forgotten by every method that writes the mass or changes
/// the window (a stale marginal of NaNs planted before each shows otherwise), carried by a
/// clone, kept by what leaves the mass as it was, and not part of equality.
#[test]
fn no_write_of_the_mass_leaves_the_cut_marginal_stale() {
    let g = small_grid();
    let cut = || {
        let mut b = Belief::uniform(&g, 0.0);
        b.mass_mut()
            .iter_mut()
            .enumerate()
            .for_each(|(i, m)| *m = 1.0 + (i % 7) as f64);
        b.restrict_to(numbered().window()).unwrap();
        b
    };
    let stale = |mut b: Belief| {
        b.marginal = vec![f64::NAN; b.window().cells()];
        b
    };
    type Write = (&'static str, fn(&mut Belief));
    let writes: [Write; 6] = [
        ("mass_mut", |b| b.mass_mut()[0] *= 2.0),
        ("normalize", |b| {
            b.mass[0] *= 2.0;
            b.normalize().unwrap()
        }),
        ("swap_mass", |b| {
            let mut other = vec![0.5; b.mass().len()];
            b.swap_mass(&mut other)
        }),
        ("grow_to", |b| b.grow_to(small_grid().full_window())),
        ("grow_unlaid", |b| {
            b.grow_unlaid(small_grid().full_window());
        }),
        ("restrict_to", |b| {
            let w = b.window();
            b.restrict_to(Window { nx: 1, ..w }).unwrap()
        }),
    ];
    for (what, write) in writes {
        let mut b = stale(cut());
        write(&mut b);
        if what != "grow_unlaid" {
            assert_eq!(marginal_bits(&b), summed_layers(&b), "{what}");
        } else {
            assert!(b.marginal.is_empty(), "{what}");
        }
    }
    // Refused, or cut to its own window: the mass as it was, and so the marginal.
    let b = cut();
    let mut kept = b.clone();
    assert_eq!(kept.marginal, b.marginal);
    kept.restrict_to(b.window()).unwrap();
    let mut zero = b.clone();
    zero.mass.fill(0.0);
    zero.marginal.clone_from(&b.marginal);
    assert!(zero
        .restrict_to(Window {
            nx: 1,
            ..b.window()
        })
        .is_err());
    assert_eq!((&kept.marginal, &zero.marginal), (&b.marginal, &b.marginal));
    // A clone_from carries it; equality ignores it.
    let mut into = Belief::uniform(&g, 0.0);
    into.clone_from(&b);
    assert_eq!(marginal_bits(&into), summed_layers(&b));
    let mut forgotten = b.clone();
    forgotten.marginal.clear();
    assert_eq!(forgotten, b);
    // A new belief from this one starts without.
    let coarse = b.coarsened(Level { xy: 2, heading: 2 });
    assert!(coarse.marginal.is_empty() && b.refined(b.window()).unwrap().marginal.is_empty());
}

#[test]
fn zero_mass_is_refused_and_leaves_the_belief_as_it_was() {
    let g = small_grid();
    let mut b = Belief::uniform(&g, 0.0);
    b.mass_mut().iter_mut().for_each(|m| *m = 0.0);
    assert!(matches!(b.normalize(), Err(EstimateError::NoMass { .. })));
    assert_eq!(b.total(), 0.0);
}

/// Moments against their closed forms, to 1e-12 relative (of each mean and variance; of
/// sqrt(var_x var_y) for the covariance). On windows of n_x x n_y cells (centres u, v in
/// cells, means u_bar, v_bar), 12 bins theta_k, the mass is proportional to
/// (1 + a (u - u_bar)(v - v_bar)) (1 + cos(theta_k - theta_0)): the odd sums about the
/// centre vanish, so the mean is the window's centre, var_x = (n_x^2 - 1)/12 cells^2 (the
/// variance of n equally weighted cells), cov_xy = a var_x var_y (in cells); the weights sum
/// to 12, their resultant to 6 (cos theta_0, sin theta_0) (cos theta_k, cos 2 theta_k sum
/// to zero over 12 bins), so the mean heading is theta_0 and the resultant length 1/2.
/// Windows far from the origin, narrow and wide (600 columns: two blocks of `COLUMNS`).
#[test]
fn moments_match_their_closed_forms_on_every_width() {
    let g = Grid::new(200.0, 200.0, -1000.0, 250.0, 0.25, 12).unwrap();
    let res = g.resolution;
    let theta0 = 2.0;
    for (x0, y0, nx, ny) in [
        (5, 3, 2, 3),
        (1, 700, 7, 5),
        (130, 20, 61, 37),
        (100, 9, 600, 3),
    ] {
        let w = Window { x0, y0, nx, ny };
        let (ub, vb) = ((nx as f64 - 1.0) / 2.0, (ny as f64 - 1.0) / 2.0);
        let a = 0.9 / (ub * vb);
        let mut mass = Vec::with_capacity(w.cells() * 12);
        for k in 0..12 {
            let heading = 1.0 + (g.bin_heading(k) - theta0).cos();
            for r in 0..ny {
                for c in 0..nx {
                    let xy = 1.0 + a * (c as f64 - ub) * (r as f64 - vb);
                    mass.push(xy * heading);
                }
            }
        }
        let b = Belief::from_mass(w, 12, mass, 0.0).unwrap();
        let ((x, y), cov) = b.position_moments(&g);
        let var = |n: usize| (n * n - 1) as f64 / 12.0 * res * res;
        let (vx, vy) = (var(nx), var(ny));
        let want_x = g.origin_x + (x0 as f64 + nx as f64 / 2.0) * res;
        let want_y = g.origin_y + (y0 as f64 + ny as f64 / 2.0) * res;
        let want_xy = a * vx * vy / (res * res);
        let close = |got: f64, want: f64, scale: f64| (got - want).abs() <= 1e-12 * scale;
        let shape = format!("{nx} x {ny}");
        assert!(close(x, want_x, want_x.abs()), "{shape}: x {x} vs {want_x}");
        assert!(close(y, want_y, want_y.abs()), "{shape}: y {y} vs {want_y}");
        assert!(
            close(cov[0][0], vx, vx),
            "{shape}: xx {} vs {vx}",
            cov[0][0]
        );
        assert!(
            close(cov[1][1], vy, vy),
            "{shape}: yy {} vs {vy}",
            cov[1][1]
        );
        for xy in [cov[0][1], cov[1][0]] {
            assert!(
                close(xy, want_xy, (vx * vy).sqrt()),
                "{shape}: xy {xy} vs {want_xy}"
            );
        }
        let (theta, r) = b.mean_heading(&g);
        assert!(close(theta, theta0, theta0), "{shape}: heading {theta}");
        assert!(close(r, 0.5, 0.5), "{shape}: resultant length {r}");
    }
}

#[test]
fn moments_of_a_point_mass_are_its_cell_centre() {
    let g = small_grid();
    let w = Window {
        x0: 3,
        y0: 2,
        nx: 1,
        ny: 1,
    };
    let b = Belief::from_mass(w, 4, vec![0.0, 1.0, 0.0, 0.0], 0.0).unwrap();
    let ((x, y), cov) = b.position_moments(&g);
    assert_eq!((x, y), (3.5, 2.5));
    assert!(cov.iter().flatten().all(|c| c.abs() < 1e-12));
    let (theta, r) = b.mean_heading(&g);
    assert!((theta - std::f64::consts::FRAC_PI_2).abs() < 1e-12 && (r - 1.0).abs() < 1e-12);
}
