//! The two states the benchmarks run on (issue 5), built from seeded detections predicted
//! forward, and the pieces of one tick that the benchmarks time.
//!
//! - Paper: 60 x 40 cells of 1 m, 36 heading bins, l = 8, all detected 2 to 3 s ago (seeded,
//!   on the dt grid), so every belief has spread as after a few seconds of prediction.
//! - Large: 400 x 400 cells of 0.25 m (a 100 x 100 m field), 72 heading bins, l = 32, detected
//!   at ages spaced evenly over the last 10 s (0 s to 10 s, on the dt grid): supports from a
//!   fresh detection to 50 m of spread, the state a long mission leaves.
//!
//! Each belief starts as the estimator starts a new obstacle (eq. 4: the normalised likelihood
//! of its detection, [`posterior_from_uniform`]) and is predicted to `now` by an estimator of
//! its own (default tuning: support trimming at its epsilon), so the state is what the
//! estimator's prediction leaves (at the large scale most are then at the coarse level of
//! 1 m and 36 bins, see `probmap::estimator`); then one [`Estimator`] holds them all
//! ([`Estimator::with_tracks`]). The benchmarks time the estimator's own calls on clones of it.

use std::f64::consts::TAU;

use probmap::belief::Belief;
use probmap::estimator::{EstimatorTuning, Track};
use probmap::map::{self, Occupancies};
use probmap::sensor::{coverage, posterior_from_uniform, Detection, SensorParams};
use probmap::{Estimator, EstimatorConfig, Grid, Pose2, Scan};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rayon::prelude::*;

/// Which scale.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scale {
    /// The paper's RoboFlag field.
    Paper,
    /// The 100 x 100 m field at 0.25 m.
    Large,
}

impl Scale {
    /// Both scales, paper first.
    pub const ALL: [Scale; 2] = [Scale::Paper, Scale::Large];

    /// The benchmark ids' prefix.
    pub fn name(self) -> &'static str {
        match self {
            Scale::Paper => "paper",
            Scale::Large => "large",
        }
    }

    /// The scale named `name`.
    pub fn from_name(name: &str) -> Option<Scale> {
        Scale::ALL.into_iter().find(|s| s.name() == name)
    }
}

/// How the estimator may use the cores.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Cores {
    /// Every phase on the calling thread.
    One,
    /// Every phase split across the cores, however small.
    All,
}

/// One benchmark scale: the estimator holding every detected belief at time `now`.
pub struct Scene {
    /// "paper" or "large", the benchmark ids' prefix.
    pub name: &'static str,
    /// D = all l obstacles, at `now`, with the tuning it was built with (the default unless
    /// [`Scene::build_with`]).
    pub estimator: Estimator,
    /// Age (s) of each belief's detection.
    pub ages: Vec<f64>,
    /// Time the beliefs hold for (s).
    pub now: f64,
    /// The vehicle pose of the benchmark scans.
    pub vehicle: Pose2,
    /// Seed of every draw.
    pub seed: u64,
}

impl Scene {
    /// Builds the scale's state (seeded) with the default tuning; predicting it forward takes a
    /// second or so at the paper's scale, up to a minute at the large one (both cores).
    pub fn build(scale: Scale) -> Scene {
        Scene::build_with(scale, EstimatorTuning::default())
    }

    /// Builds the scale's state with `tuning`: each belief is predicted to `now` by an
    /// estimator of that tuning on one core (the beliefs in parallel), and D holds `tuning`.
    /// Its support trimming and coarse level shape the state (`support_epsilon` 0 and
    /// `coarse_cell` 0 leave every belief whole and fine, as before issue 5). One recipe in one
    /// function: the seeded draws (ages, detections, vehicle) come in a fixed order that the
    /// benchmark figures depend on, which a split would spread out.
    pub fn build_with(scale: Scale, tuning: EstimatorTuning) -> Scene {
        let (grid, l, seed) = match scale {
            Scale::Paper => (Grid::paper(), 8, 5),
            Scale::Large => (
                Grid::new(100.0, 100.0, -50.0, -50.0, 0.25, 72).expect("a valid field"),
                32,
                6,
            ),
        };
        let config = EstimatorConfig {
            grid: grid.clone(),
            obstacle_count: l,
            tuning,
            ..EstimatorConfig::paper()
        };
        let dt = config.dt;
        let mut rng = StdRng::seed_from_u64(seed);
        let ages: Vec<f64> = match scale {
            // 2, 2.5 or 3 s.
            Scale::Paper => (0..l)
                .map(|_| dt * f64::from(rng.gen_range(4u32..=6)))
                .collect(),
            // Evenly from 0 to 10 s, on the dt grid, in a seeded order.
            Scale::Large => {
                let mut ages: Vec<f64> = (0..l)
                    .map(|i| dt * (20.0 * i as f64 / (l - 1) as f64).round())
                    .collect();
                for i in (1..l).rev() {
                    ages.swap(i, rng.gen_range(0..=i));
                }
                ages
            }
        };
        // Detections a metre or more inside the walls, headings uniform.
        let detections: Vec<Detection> = (0..l)
            .map(|_| Detection {
                x: grid.origin_x + rng.gen_range(1.0..grid.length() - 1.0),
                y: grid.origin_y + rng.gen_range(1.0..grid.width() - 1.0),
                yaw: rng.gen_range(0.0..TAU),
            })
            .collect();
        let vehicle = Pose2::new(
            grid.origin_x + 0.5 * grid.length(),
            grid.origin_y + 0.5 * grid.width(),
            rng.gen_range(0.0..TAU),
        );
        let now = 10.0;
        // A fresh obstacle's belief is its likelihood, whatever cone saw it: one that sees all.
        let wide = SensorParams {
            range: 2.0 * (grid.length() + grid.width()),
            angle: TAU,
            ..config.sensor.clone()
        };
        let seen = coverage(&grid, &wide.cone(Pose2::default()));
        let tracks: Vec<Track> = detections
            .par_iter()
            .zip(&ages)
            .enumerate()
            .map(|(i, (d, &age))| {
                let likelihood = wide.likelihood(&grid, &seen, d).expect("inside the field");
                let track = Track {
                    id: i + 1,
                    belief: posterior_from_uniform(&grid, &likelihood, now - age),
                    confirmed: true,
                };
                let one = on_cores(&config, Cores::One);
                let mut alone =
                    Estimator::with_tracks(one, now - age, vec![track]).expect("a valid track");
                alone.predict_to(now);
                alone.tracks()[0].clone()
            })
            .collect();
        let estimator = Estimator::with_tracks(config, now, tracks).expect("valid tracks");
        Scene {
            name: scale.name(),
            estimator,
            ages,
            now,
            vehicle,
            seed,
        }
    }

    /// The field.
    pub fn grid(&self) -> &Grid {
        self.estimator.grid()
    }

    /// The beliefs of D, by id.
    pub fn beliefs(&self) -> impl Iterator<Item = &Belief> + Clone {
        self.estimator.tracks().iter().map(|t| &t.belief)
    }

    /// A copy of the estimator that uses the cores as `cores` says.
    pub fn estimator_on(&self, cores: Cores) -> Estimator {
        let config = on_cores(self.estimator.config(), cores);
        let tracks = self.estimator.tracks().to_vec();
        Estimator::with_tracks(config, self.now, tracks).expect("the scene's valid tracks")
    }

    /// An estimator holding only the belief with the largest support (the oldest detection),
    /// on one core: "one obstacle".
    pub fn widest(&self) -> Estimator {
        let track = self
            .estimator
            .tracks()
            .iter()
            .max_by_key(|t| (t.belief.mass().len(), usize::MAX - t.id))
            .expect("at least one track")
            .clone();
        let config = on_cores(self.estimator.config(), Cores::One);
        Estimator::with_tracks(config, self.now, vec![track]).expect("a valid track")
    }

    /// Bytes of probability mass over all beliefs (f64 each, without the scratch buffers).
    pub fn mass_bytes(&self) -> usize {
        self.beliefs()
            .map(|b| std::mem::size_of_val(b.mass()))
            .sum()
    }

    /// A scan stamped at the beliefs' time with `n` detections drawn uniformly over the
    /// vehicle's cone (seeded by `n`), inside the field.
    pub fn scan(&self, n: usize) -> Scan {
        let mut rng = StdRng::seed_from_u64(self.seed * 1000 + n as u64);
        let cone = self.estimator.config().sensor.cone(self.vehicle);
        let mut detections = Vec::with_capacity(n);
        while detections.len() < n {
            // Uniform over the sector: radius by the square root of a uniform draw.
            let r = cone.range * rng.gen_range(0.0f64..1.0).sqrt();
            let a = self.vehicle.yaw + rng.gen_range(-cone.half_angle..cone.half_angle);
            let (x, y) = (self.vehicle.x + r * a.cos(), self.vehicle.y + r * a.sin());
            if self.grid().contains(x, y) {
                detections.push(Detection {
                    x,
                    y,
                    yaw: rng.gen_range(0.0..TAU),
                });
            }
        }
        Scan {
            stamp: self.now,
            vehicle: self.vehicle,
            detections,
        }
    }

    /// Every obstacle's P_i(c) over the field, asked of the estimator one id after the other,
    /// as the node does after fusing the map.
    pub fn occupancy_all(estimator: &Estimator, occupancy: &mut Vec<Vec<f64>>) {
        occupancy.clear();
        let l = estimator.config().obstacle_count;
        occupancy.extend((1..=l).map(|id| estimator.occupancy(id)));
    }

    /// Map_T and every obstacle's P_i(c) in one pass over the beliefs, as the node asks for
    /// them ([`Estimator::fused_map_and_occupancy`], in the caller's workspace).
    pub fn fuse_and_occupancy(
        estimator: &Estimator,
        work: &mut map::Workspace,
        out: &mut Vec<f64>,
        occupancy: &mut Occupancies,
    ) {
        estimator.fused_map_and_occupancy(work, out, occupancy);
    }

    /// One line describing the state, for the benchmark log.
    pub fn describe(&self) -> String {
        let windows: Vec<usize> = self.beliefs().map(|b| b.window().cells()).collect();
        let (min, max) = (
            windows.iter().min().copied().unwrap_or(0),
            windows.iter().max().copied().unwrap_or(0),
        );
        let age = |pick: fn(f64, f64) -> f64| self.ages.iter().copied().fold(self.ages[0], pick);
        let g = self.grid();
        let coarse = self.beliefs().filter(|b| !b.level().is_fine()).count();
        let level = match self.estimator.coarse_grid() {
            Some(c) => format!(
                "{coarse} at the coarse level ({} m, {} bins)",
                c.resolution, c.heading_bins
            ),
            None => "no coarse level".to_string(),
        };
        format!(
            "{}: {} x {} cells of {} m, {} heading bins, l = {}, detected {}..{} s ago, {level}, \
             windows {}..{} of {} cells, {:.1} MB of mass",
            self.name,
            g.nx,
            g.ny,
            g.resolution,
            g.heading_bins,
            self.estimator.config().obstacle_count,
            age(f64::min),
            age(f64::max),
            min,
            max,
            g.cells_xy(),
            self.mass_bytes() as f64 / 1e6
        )
    }
}

/// `config` with its tuning using the cores as `cores` says, the rest of the tuning the same.
fn on_cores(config: &EstimatorConfig, cores: Cores) -> EstimatorConfig {
    let parallel_min_cells = match cores {
        Cores::One => usize::MAX,
        Cores::All => 0,
    };
    EstimatorConfig {
        tuning: EstimatorTuning {
            parallel_min_cells,
            ..config.tuning
        },
        ..config.clone()
    }
}

/// The messages the node publishes after a step, kept between ticks as the node keeps them.
#[cfg(feature = "node")]
pub struct Messages {
    map: probmap::ros::msg::OccupancyGrid,
    map_raw: probmap::ros::msg::Float32MultiArray,
    beliefs: Vec<probmap::ros::msg::OccupancyGrid>,
    beliefs_raw: probmap::ros::msg::Float32MultiArray,
    /// Cells from which the per-obstacle fills are split across the cores.
    fill_min_cells: usize,
}

#[cfg(feature = "node")]
impl Default for Messages {
    /// As the node fills them: split from `convert::PARALLEL_FILL_MIN_CELLS`.
    fn default() -> Self {
        Messages::on(Cores::All)
    }
}

#[cfg(feature = "node")]
impl Messages {
    /// Empty messages whose per-obstacle fills use the cores as `cores` says: all of them as
    /// the node does (from `convert::PARALLEL_FILL_MIN_CELLS`), or this thread only.
    pub fn on(cores: Cores) -> Messages {
        Messages {
            map: Default::default(),
            map_raw: Default::default(),
            beliefs: Vec::new(),
            beliefs_raw: Default::default(),
            fill_min_cells: match cores {
                Cores::One => usize::MAX,
                Cores::All => probmap::ros::convert::PARALLEL_FILL_MIN_CELLS,
            },
        }
    }

    /// `probability_map` and `probability_map_raw` of `map` (Map_T) filled as the node fills
    /// them (`probmap::ros::convert`) and encoded to CDR bytes; returns the bytes' length.
    pub fn encode_map(&mut self, grid: &Grid, map: &[f64]) -> usize {
        use probmap::ros::{convert, msg};
        let stamp = msg::Time::default();
        convert::fill_occupancy_grid(grid, map, stamp, "map", &mut self.map);
        convert::fill_map_raw(grid, map, &mut self.map_raw);
        let bytes = msg::to_cdr(&self.map).expect("an OccupancyGrid encodes");
        let raw = msg::to_cdr(&self.map_raw).expect("a Float32MultiArray encodes");
        bytes.len() + raw.len()
    }

    /// `beliefs/obstacle_<i>` and `beliefs_raw` of every obstacle's P_i(c) (`occupancy`, by id),
    /// filled and encoded as the node does with its default parameters (the fills across the
    /// cores as [`Messages::on`] says); returns the bytes' length.
    pub fn encode_beliefs<F: AsRef<[f64]> + Sync>(
        &mut self,
        grid: &Grid,
        occupancy: &[F],
    ) -> usize {
        use probmap::ros::{convert, msg};
        let stamp = msg::Time::default();
        let min_cells = self.fill_min_cells;
        self.beliefs.resize_with(occupancy.len(), Default::default);
        let mut grids: Vec<&mut msg::OccupancyGrid> = self.beliefs.iter_mut().collect();
        convert::fill_belief_grids(grid, occupancy, stamp, "map", &mut grids, min_cells);
        convert::fill_beliefs_raw(grid, occupancy, &mut self.beliefs_raw, min_cells);
        let bytes: usize = self
            .beliefs
            .iter()
            .map(|out| msg::to_cdr(out).expect("an OccupancyGrid encodes").len())
            .sum();
        bytes
            + msg::to_cdr(&self.beliefs_raw)
                .expect("a Float32MultiArray encodes")
                .len()
    }
}
