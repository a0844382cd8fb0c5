//! Test idea: the prediction engine (`src/motion/`: remaps over the cells with mass only, PPM
//! as five taps prepared once per shift, the first-moment fix-up folded into the placement, the
//! AVX2 builds) gives the answer of the straightforward implementation it replaced, to rounding.
//! That implementation is kept here (`straightforward.rs`, commit 3972c9a's `src/motion.rs`,
//! sharing only the step's inputs with the library) and is the reference:
//! - `tests/data/prediction_answers.txt` holds what it gives for every model variant the crate
//!   offers (RoboFlag with the mean and the refined switch timing, and constant velocity; each
//!   shift scheme; without and with process noise) on three fields (the paper's; 13 x 9 cells
//!   and 9 bins, odd so that no mirror symmetry helps; 0.25 m cells and 24 bins), from three
//!   detections (mid-field, against a wall, in a corner), after twelve steps of 0.2 to 1.3 s:
//!   the windows after steps 4, 8 and 12 and a digest of the final belief (its moments, its
//!   peak cell with the eight around it, and eight cells spread over it). The engine must give
//!   the same windows exactly and the digest within the tolerances below;
//! - on the small field, the engine and the straightforward implementation run side by side,
//!   and every cell is compared, as is the straightforward implementation's digest with the
//!   file's (so the file is known to be that implementation's answer).
//!
//! Tolerances. The two implementations do the same arithmetic in other orders (sums of five
//! taps against edge values, a fix-up folded into three coefficients), so each cell differs by
//! a few units in the last place of the values that make it: 1e-15 absolute per cell for
//! beliefs whose peak is below 1 (a unit in the last place of 0.7 is 1.1e-16; the largest
//! difference seen is four of them). A moment is a sum over the belief of the mass times a
//! weight of size at most 1 (positions as fractions of the field, cos and sin of the heading,
//! the mass itself), so it differs by at most the sum of the cells' differences, each a few
//! units in the last place of the cell's own neighbourhood, a few of the total mass 1: 1e-14,
//! some fifty of them.
//!
//! To write the reference again (after a change of what the model computes, never to make the
//! engine pass), from the straightforward implementation:
//!
//!     PROBMAP_REGENERATE=1 cargo test --release --no-default-features --test prediction_answers

mod straightforward;
#[path = "../support/mod.rs"]
mod support;

use std::fmt::Write as _;
use std::path::PathBuf;
use std::sync::OnceLock;

use probmap::motion::{
    ConstantVelocityModel, MotionModel, MotionParams, RoboFlagModel, ShiftScheme, SwitchTiming,
    Workspace,
};
use probmap::{Belief, Grid, Window};
use straightforward::{Kind, Straightforward};
use support::sampled_detection;

const DT: f64 = 0.5;
/// The twelve steps of every case (s).
const STEPS: [f64; 12] = [DT, DT, 0.3, DT, 0.45, DT, DT, 0.2, DT, 1.3, DT, DT];
/// Per cell (see the module docs).
const CELL_TOLERANCE: f64 = 1e-15;
/// Per moment (see the module docs).
const MOMENT_TOLERANCE: f64 = 1e-14;

fn reference_file() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/prediction_answers.txt")
}

/// The three fields, by name.
fn grids() -> [(&'static str, Grid); 3] {
    [
        ("paper", Grid::paper()),
        ("odd", Grid::new(13.0, 9.0, 0.0, 0.0, 1.0, 9).unwrap()),
        (
            "fine",
            Grid::new(20.0, 12.0, -10.0, -6.0, 0.25, 24).unwrap(),
        ),
    ]
}

/// Every model variant: its name, the engine's model, and how to build the straightforward one.
fn variants(grid: &Grid) -> Vec<(String, Box<dyn MotionModel>, Reference)> {
    let quiet = MotionParams::default();
    let noisy = MotionParams {
        position_noise: 0.3,
        heading_noise: 0.2,
        ..MotionParams::default()
    };
    let refined = SwitchTiming::Refined { nodes: 2 };
    let mut out: Vec<(String, Box<dyn MotionModel>, Reference)> = Vec::new();
    for (label, params) in [("quiet", quiet), ("noisy", noisy)] {
        // (The h table built once per field and noise, and copied.)
        let roboflag = RoboFlagModel::new(grid, &params, DT).unwrap();
        for scheme in [
            ShiftScheme::Parabolic,
            ShiftScheme::LinearLimited,
            ShiftScheme::Bilinear,
        ] {
            let reference = |kind| Reference {
                params: params.clone(),
                kind,
                scheme,
            };
            let rf = roboflag.clone().with_shift(scheme);
            out.push((
                format!("roboflag_{scheme:?}_{label}"),
                Box::new(rf.clone()),
                reference(Kind::RoboFlag(SwitchTiming::Mean)),
            ));
            out.push((
                format!("roboflag_refined_{scheme:?}_{label}"),
                Box::new(rf.with_timing(refined)),
                reference(Kind::RoboFlag(refined)),
            ));
            let cv = ConstantVelocityModel::new(grid, &params, DT).unwrap();
            out.push((
                format!("cv_{scheme:?}_{label}"),
                Box::new(cv.with_shift(scheme)),
                reference(Kind::ConstantVelocity),
            ));
        }
    }
    out
}

/// What the straightforward model of a variant is built from.
struct Reference {
    params: MotionParams,
    kind: Kind,
    scheme: ShiftScheme,
}

impl Reference {
    fn build(&self, grid: &Grid) -> Straightforward {
        Straightforward::new(grid, &self.params, DT, self.kind, self.scheme)
    }
}

/// The three detections of a field: name, x, y, yaw.
fn starts(grid: &Grid) -> [(&'static str, f64, f64, f64); 3] {
    let (x1, y1) = (grid.origin_x + grid.length(), grid.origin_y + grid.width());
    [
        (
            "mid",
            grid.origin_x + 0.3 * grid.length(),
            grid.origin_y + 0.55 * grid.width(),
            0.4,
        ),
        ("wall", x1 - 0.6, grid.origin_y + 0.5 * grid.width(), 0.1),
        ("corner", grid.origin_x + 0.3, y1 - 0.2, 2.0),
    ]
}

/// The twelve steps of `model` from `belief`; the windows after steps 4, 8 and 12.
fn run(model: &dyn MotionModel, grid: &Grid, belief: &mut Belief) -> Vec<Window> {
    let mut work = Workspace::new();
    let mut windows = Vec::new();
    for (i, &tau) in STEPS.iter().enumerate() {
        model.predict(grid, belief, tau, &mut work);
        if i % 4 == 3 {
            windows.push(belief.window());
        }
    }
    windows
}

/// Sum over the belief of its mass times: 1, x and y as fractions of the field, their squares,
/// cos and sin of the heading, the mass itself.
fn moments(grid: &Grid, belief: &Belief) -> [f64; 8] {
    let w = belief.window();
    let mut out = [0.0; 8];
    for (k, layer) in belief.mass().chunks_exact(w.cells()).enumerate() {
        let (s, c) = grid.bin_heading(k).sin_cos();
        for (i, &m) in layer.iter().enumerate() {
            let u = (w.x0 + i % w.nx) as f64 / grid.nx as f64;
            let v = (w.y0 + i / w.nx) as f64 / grid.ny as f64;
            for (o, weight) in out.iter_mut().zip([1.0, u, v, u * u, v * v, c, s, m]) {
                *o += m * weight;
            }
        }
    }
    out
}

/// The cells of the digest, as indices into the mass: the peak (the first largest value) and
/// the cells around it in x and y, and eight spread evenly over the mass.
fn sample_cells(belief: &Belief) -> Vec<usize> {
    let (w, mass) = (belief.window(), belief.mass());
    let peak = (0..mass.len()).fold(0, |best, i| if mass[i] > mass[best] { i } else { best });
    let (k, rest) = (peak / w.cells(), peak % w.cells());
    let (ix, iy) = ((rest % w.nx) as isize, (rest / w.nx) as isize);
    let mut cells = Vec::new();
    for dy in -1..=1 {
        for dx in -1..=1 {
            let (x, y) = (ix + dx, iy + dy);
            if (0..w.nx as isize).contains(&x) && (0..w.ny as isize).contains(&y) {
                cells.push(k * w.cells() + y as usize * w.nx + x as usize);
            }
        }
    }
    cells.extend((0..8).map(|j| (2 * j + 1) * mass.len() / 16));
    cells
}

/// What the reference file holds for one case.
#[derive(Debug, Clone, PartialEq)]
struct Digest {
    windows: Vec<Window>,
    moments: [f64; 8],
    cells: Vec<(usize, f64)>,
}

impl Digest {
    /// The digest of `belief` (after `windows`) at the given cells.
    fn of(grid: &Grid, belief: &Belief, windows: Vec<Window>, cells: &[usize]) -> Digest {
        Digest {
            windows,
            moments: moments(grid, belief),
            cells: cells.iter().map(|&i| (i, belief.mass()[i])).collect(),
        }
    }

    fn write(&self, name: &str, out: &mut String) {
        writeln!(out, "case {name}").unwrap();
        for w in &self.windows {
            writeln!(out, "window {} {} {} {}", w.x0, w.y0, w.nx, w.ny).unwrap();
        }
        let moments: Vec<String> = self.moments.iter().map(|m| format!("{m:?}")).collect();
        writeln!(out, "moments {}", moments.join(" ")).unwrap();
        let cells: Vec<String> = self
            .cells
            .iter()
            .map(|(i, m)| format!("{i}:{m:?}"))
            .collect();
        writeln!(out, "cells {}", cells.join(" ")).unwrap();
    }

    /// The digests of the reference file, by case name, in order.
    fn read_all(text: &str) -> Vec<(String, Digest)> {
        let mut out: Vec<(String, Digest)> = Vec::new();
        for line in text.lines() {
            let (key, rest) = line.split_once(' ').expect("a keyed line");
            let fields: Vec<&str> = rest.split(' ').collect();
            if key == "case" {
                let empty = Digest {
                    windows: Vec::new(),
                    moments: [0.0; 8],
                    cells: Vec::new(),
                };
                out.push((rest.to_string(), empty));
                continue;
            }
            let digest = &mut out.last_mut().expect("a case first").1;
            match key {
                "window" => {
                    let n: Vec<usize> = fields.iter().map(|f| f.parse().unwrap()).collect();
                    digest.windows.push(Window {
                        x0: n[0],
                        y0: n[1],
                        nx: n[2],
                        ny: n[3],
                    });
                }
                "moments" => {
                    for (m, f) in digest.moments.iter_mut().zip(&fields) {
                        *m = f.parse().unwrap();
                    }
                }
                "cells" => {
                    digest.cells = fields
                        .iter()
                        .map(|f| {
                            let (i, m) = f.split_once(':').unwrap();
                            (i.parse().unwrap(), m.parse().unwrap())
                        })
                        .collect();
                }
                _ => panic!("unknown line {line:?}"),
            }
        }
        out
    }

    /// The largest differences (cell, moment) from `reference`, after checking the windows and
    /// the cells sampled.
    fn differences(&self, reference: &Digest, name: &str) -> (f64, f64) {
        assert_eq!(self.windows, reference.windows, "{name}: windows differ");
        let cells = self.cells.iter().zip(&reference.cells);
        let worst_cell = cells
            .map(|((i, a), (j, b))| {
                assert_eq!(i, j, "{name}: other cells sampled");
                (a - b).abs()
            })
            .fold(0.0, f64::max);
        let moments = self.moments.iter().zip(&reference.moments);
        let worst_moment = moments.map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        (worst_cell, worst_moment)
    }
}

/// Runs `f` on every case of the fields `only` accepts: its name, field, the engine's model,
/// the straightforward one's recipe and the start.
fn for_each_case(
    only: impl Fn(&str) -> bool,
    mut f: impl FnMut(&str, &Grid, &dyn MotionModel, &Reference, &Belief),
) {
    for (gname, grid) in grids().into_iter().filter(|(name, _)| only(name)) {
        for (vname, model, reference) in variants(&grid) {
            for (sname, x, y, yaw) in starts(&grid) {
                let name = format!("{gname} {sname} {vname}");
                f(
                    &name,
                    &grid,
                    &*model,
                    &reference,
                    &sampled_detection(&grid, x, y, yaw),
                );
            }
        }
    }
}

/// The straightforward implementation's digest of every case, as the reference file holds it.
fn reference_text() -> String {
    let mut text = String::new();
    for_each_case(
        |_| true,
        |name, grid, _, reference, start| {
            let mut belief = start.clone();
            let windows = run(&reference.build(grid), grid, &mut belief);
            let cells = sample_cells(&belief);
            Digest::of(grid, &belief, windows, &cells).write(name, &mut text);
        },
    );
    text
}

/// The reference file's digests; written first (once, for both tests) when
/// `PROBMAP_REGENERATE` is set.
fn reference() -> &'static [(String, Digest)] {
    static REFERENCE: OnceLock<Vec<(String, Digest)>> = OnceLock::new();
    REFERENCE.get_or_init(|| {
        let path = reference_file();
        if std::env::var_os("PROBMAP_REGENERATE").is_some() {
            std::fs::create_dir_all(path.parent().unwrap()).unwrap();
            std::fs::write(&path, reference_text()).unwrap();
            println!("wrote {}", path.display());
        }
        let text = std::fs::read_to_string(&path).expect("tests/data/prediction_answers.txt");
        Digest::read_all(&text)
    })
}

#[test]
fn the_engine_gives_the_straightforward_answers_to_rounding() {
    let reference = reference();
    let mut case = 0;
    let (mut worst_cell, mut worst_moment) = (0.0f64, 0.0f64);
    for_each_case(
        |_| true,
        |name, grid, model, _, start| {
            let (expected_name, expected) = &reference[case];
            assert_eq!(name, expected_name, "the reference file lists other cases");
            case += 1;
            let mut belief = start.clone();
            let windows = run(model, grid, &mut belief);
            let cells: Vec<usize> = expected.cells.iter().map(|&(i, _)| i).collect();
            let digest = Digest::of(grid, &belief, windows, &cells);
            let (cell, moment) = digest.differences(expected, name);
            assert!(cell <= CELL_TOLERANCE, "{name}: a cell off by {cell:e}");
            assert!(
                moment <= MOMENT_TOLERANCE,
                "{name}: a moment off by {moment:e}"
            );
            (worst_cell, worst_moment) = (worst_cell.max(cell), worst_moment.max(moment));
        },
    );
    assert_eq!(
        case,
        reference.len(),
        "the reference file lists other cases"
    );
    println!("{case} cases: largest difference {worst_cell:.1e} in a cell, {worst_moment:.1e} in a moment");
}

#[test]
fn on_a_small_field_every_cell_is_the_straightforward_ones_to_rounding() {
    let filed = reference();
    let mut worst: f64 = 0.0;
    let mut compared = 0;
    for_each_case(
        |field| field == "odd",
        |name, grid, model, reference, start| {
            let (mut engine, mut expected) = (start.clone(), start.clone());
            let windows = run(model, grid, &mut engine);
            let straightforward = reference.build(grid);
            assert_eq!(
                windows,
                run(&straightforward, grid, &mut expected),
                "{name}"
            );
            for (a, b) in engine.mass().iter().zip(expected.mass()) {
                assert!(
                    (a - b).abs() <= CELL_TOLERANCE,
                    "{name}: {a:e} against {b:e}"
                );
                worst = worst.max((a - b).abs());
            }
            // The file holds this implementation's answer.
            let (_, filed) = filed.iter().find(|(n, _)| n == name).expect("in the file");
            let cells: Vec<usize> = filed.cells.iter().map(|&(i, _)| i).collect();
            let digest = Digest::of(grid, &expected, windows, &cells);
            let (cell, moment) = digest.differences(filed, name);
            assert!(
                cell <= CELL_TOLERANCE && moment <= MOMENT_TOLERANCE,
                "{name}: not the file's"
            );
            compared += 1;
        },
    );
    assert_eq!(compared, 54);
    println!("{compared} cases on the small field: largest difference {worst:.1e} in a cell");
}
