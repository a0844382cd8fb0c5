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
//! of its detection, [`posterior_from_uniform`]) and is predicted forward in dt steps by the
//! configured motion model, exactly as `Estimator::predict_to` steps it. The scan update is the
//! same chain of library calls as `Estimator::apply_scan` (cone coverage, likelihoods, p_i,
//! joint association, eq. 1 for the chosen obstacles, negative information for the others),
//! without the decision bookkeeping: the estimator offers no way to be loaded with a given set
//! of beliefs, so the benchmarks hold the beliefs themselves.

use std::f64::consts::TAU;

use probmap::association::{associate, score, AssociationSpace, Choice};
use probmap::belief::Belief;
use probmap::grid::{Grid, Pose2};
use probmap::map::{
    fused_map_and_occupancy, fused_map_with, occupancy_with, Footprint, MapScratch,
};
use probmap::motion::{self, MotionModel, MotionParams};
use probmap::sensor::{
    coverage, measurement_update, negative_update, posterior_from_uniform, Detection, SensorParams,
};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

/// One benchmark scale: the field, the models and the detected beliefs at time `now`.
pub struct Scene {
    /// "paper" or "large", the benchmark ids' prefix.
    pub name: &'static str,
    /// The field.
    pub grid: Grid,
    /// l: every obstacle is detected, so D^c is empty.
    pub obstacle_count: usize,
    /// The prediction step (s).
    pub dt: f64,
    /// The sensor (default parameters).
    pub sensor: SensorParams,
    /// The motion model (default parameters: RoboFlag, 5 m/s, lambda 1.6).
    pub motion: Box<dyn MotionModel>,
    /// Map footprint (none: the paper's map of centres).
    pub footprint: Option<Footprint>,
    /// The beliefs of D, all at time `now`.
    pub beliefs: Vec<Belief>,
    /// Age (s) of each belief's detection.
    pub ages: Vec<f64>,
    /// Time the beliefs hold for (s).
    pub now: f64,
    /// The vehicle pose of the benchmark scans.
    pub vehicle: Pose2,
    /// Seed of every draw.
    pub seed: u64,
}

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

/// A sensor that sees the whole field undistorted, for making the seeded detections' beliefs
/// (a fresh obstacle's belief is its likelihood, whatever cone saw it).
fn everywhere(grid: &Grid, sensor: &SensorParams) -> SensorParams {
    SensorParams {
        range: 2.0 * (grid.length() + grid.width()),
        angle: TAU,
        ..sensor.clone()
    }
}

impl Scene {
    /// Builds the scale's state (seeded); predicting it forward takes a second or two at the
    /// paper's scale, a minute or so at the large one (both cores).
    pub fn build(scale: Scale) -> Scene {
        let (grid, l, seed) = match scale {
            Scale::Paper => (Grid::paper(), 8, 5),
            Scale::Large => (
                Grid::new(100.0, 100.0, -50.0, -50.0, 0.25, 72).expect("a valid field"),
                32,
                6,
            ),
        };
        let dt = 0.5;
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
        let sensor = SensorParams::default();
        let motion = motion::build(&grid, &MotionParams::default(), dt).expect("default motion");
        let now = 10.0;
        let wide = everywhere(&grid, &sensor);
        let seen = coverage(&grid, &wide.cone(Pose2::default()));
        let fresh: Vec<Belief> = detections
            .iter()
            .zip(&ages)
            .map(|(d, &age)| {
                let likelihood = wide
                    .likelihood(&grid, &seen, d)
                    .expect("a detection inside the field has a likelihood");
                posterior_from_uniform(&grid, &likelihood, now - age)
            })
            .collect();
        // Predict each forward to `now` in dt steps, on both cores (the beliefs are independent).
        let beliefs = parallel_map(fresh, |mut b| {
            while now - b.time > 1e-9 {
                let tau = (now - b.time).min(dt);
                motion.predict(&grid, &mut b, tau);
            }
            b.time = now;
            b
        });
        Scene {
            name: scale.name(),
            grid,
            obstacle_count: l,
            dt,
            sensor,
            motion,
            footprint: None,
            beliefs,
            ages,
            now,
            vehicle,
            seed,
        }
    }

    /// The index of the belief with the largest support (the oldest detection): "one obstacle".
    pub fn widest(&self) -> usize {
        (0..self.beliefs.len())
            .max_by_key(|&i| (self.beliefs[i].mass().len(), usize::MAX - i))
            .expect("at least one belief")
    }

    /// Bytes of probability mass over all beliefs (f64 each, without the scratch buffers).
    pub fn mass_bytes(&self) -> usize {
        self.beliefs
            .iter()
            .map(|b| std::mem::size_of_val(b.mass()))
            .sum()
    }

    /// `n` detections drawn uniformly over the vehicle's cone (seeded by `n`), inside the field.
    pub fn scan(&self, n: usize) -> Vec<Detection> {
        let mut rng = StdRng::seed_from_u64(self.seed * 1000 + n as u64);
        let cone = self.sensor.cone(self.vehicle);
        let mut out = Vec::with_capacity(n);
        while out.len() < n {
            // Uniform over the sector: radius by the square root of a uniform draw.
            let r = cone.range * rng.gen_range(0.0f64..1.0).sqrt();
            let a = self.vehicle.yaw + rng.gen_range(-cone.half_angle..cone.half_angle);
            let (x, y) = (self.vehicle.x + r * a.cos(), self.vehicle.y + r * a.sin());
            if self.grid.contains(x, y) {
                out.push(Detection {
                    x,
                    y,
                    yaw: rng.gen_range(0.0..TAU),
                });
            }
        }
        out
    }

    /// One prediction step of dt of every belief, on the calling thread.
    pub fn predict_all(&self, beliefs: &mut [Belief]) {
        for b in beliefs {
            self.motion.predict(&self.grid, b, self.dt);
        }
    }

    /// One prediction step of dt of every belief, the beliefs split over `threads` threads
    /// (largest first, each to the least loaded thread, by mass length).
    pub fn predict_all_threads(&self, beliefs: &mut [Belief], threads: usize) {
        let mut order: Vec<&mut Belief> = beliefs.iter_mut().collect();
        order.sort_by_key(|b| std::cmp::Reverse(b.mass().len()));
        let mut shares: Vec<(usize, Vec<&mut Belief>)> =
            (0..threads).map(|_| (0, Vec::new())).collect();
        for b in order {
            let lightest = shares
                .iter_mut()
                .min_by_key(|(load, _)| *load)
                .expect("at least one thread");
            lightest.0 += b.mass().len();
            lightest.1.push(b);
        }
        std::thread::scope(|s| {
            let mut shares = shares.into_iter();
            let own = shares.next().expect("at least one thread").1;
            for (_, share) in shares {
                s.spawn(move || share.into_iter().for_each(|b| self.step(b)));
            }
            own.into_iter().for_each(|b| self.step(b));
        });
    }

    fn step(&self, b: &mut Belief) {
        self.motion.predict(&self.grid, b, self.dt);
    }

    /// The scan update of `Estimator::apply_scan` on `beliefs` (D^c empty): coverage,
    /// likelihoods, p_i (xyt), the joint assignment, eq. 1 on each chosen belief (eq. 4 afresh if
    /// it does not overlap the detection), negative information on the others. Returns how many
    /// detections were applied.
    pub fn scan_update(&self, beliefs: &mut [Belief], detections: &[Detection]) -> usize {
        let grid = &self.grid;
        let space = AssociationSpace::Xyt;
        let seen = coverage(grid, &self.sensor.cone(self.vehicle));
        let likelihoods: Vec<_> = detections
            .iter()
            .filter_map(|d| self.sensor.likelihood(grid, &seen, d))
            .collect();
        let scores: Vec<Vec<f64>> = likelihoods
            .iter()
            .map(|lik| beliefs.iter().map(|b| score(grid, space, lik, b)).collect())
            .collect();
        let choices = associate(&scores, space.threshold(grid), 0);
        let mut detected = vec![false; beliefs.len()];
        for (lik, choice) in likelihoods.iter().zip(choices) {
            if let Choice::Matched(j) | Choice::Forced(j) = choice {
                if measurement_update(&mut beliefs[j], lik).is_err() {
                    beliefs[j] = posterior_from_uniform(grid, lik, self.now);
                }
                detected[j] = true;
            }
        }
        let p_d = self.sensor.detection_probability;
        for (b, _) in beliefs.iter_mut().zip(&detected).filter(|(_, &d)| !d) {
            // A refusal (P_d = 1 with all the mass in the cone) leaves the belief as it was.
            let _ = negative_update(b, &seen, p_d);
        }
        detected.iter().filter(|&&d| d).count()
    }

    /// Map_T (eq. 3) of `beliefs` into `out` (D^c empty), with the caller's buffers.
    pub fn fuse(&self, beliefs: &[Belief], scratch: &mut MapScratch, out: &mut Vec<f64>) {
        fused_map_with(
            &self.grid,
            beliefs,
            self.obstacle_count - beliefs.len(),
            self.footprint.as_ref(),
            scratch,
            out,
        );
    }

    /// Each belief's P_i(c) over the field into `occupancy[i]`, one belief after the other (as
    /// the node asks the estimator for them after fusing the map).
    pub fn occupancy_all(
        &self,
        beliefs: &[Belief],
        scratch: &mut MapScratch,
        occupancy: &mut Vec<Vec<f64>>,
    ) {
        occupancy.resize_with(beliefs.len(), Vec::new);
        for (b, out) in beliefs.iter().zip(occupancy) {
            occupancy_with(&self.grid, b, self.footprint.as_ref(), scratch, out);
        }
    }

    /// Map_T and every P_i(c) in one pass over the beliefs ([`fused_map_and_occupancy`]).
    pub fn fuse_and_occupancy(
        &self,
        beliefs: &[Belief],
        scratch: &mut MapScratch,
        out: &mut Vec<f64>,
        occupancy: &mut Vec<Vec<f64>>,
    ) {
        fused_map_and_occupancy(
            &self.grid,
            beliefs,
            self.obstacle_count - beliefs.len(),
            self.footprint.as_ref(),
            scratch,
            out,
            occupancy,
        );
    }

    /// One line describing the state, for the benchmark log.
    pub fn describe(&self) -> String {
        let windows: Vec<usize> = self.beliefs.iter().map(|b| b.window().cells()).collect();
        let (min, max) = (
            windows.iter().min().copied().unwrap_or(0),
            windows.iter().max().copied().unwrap_or(0),
        );
        let age = |pick: fn(f64, f64) -> f64| self.ages.iter().copied().fold(self.ages[0], pick);
        format!(
            "{}: {} x {} cells of {} m, {} heading bins, l = {}, detected {}..{} s ago, windows \
             {}..{} of {} cells, {:.1} MB of mass",
            self.name,
            self.grid.nx,
            self.grid.ny,
            self.grid.resolution,
            self.grid.heading_bins,
            self.obstacle_count,
            age(f64::min),
            age(f64::max),
            min,
            max,
            self.grid.cells_xy(),
            self.mass_bytes() as f64 / 1e6
        )
    }
}

/// The messages the node publishes after a step, kept between ticks as the node keeps them.
#[cfg(feature = "node")]
#[derive(Default)]
pub struct Messages {
    map: probmap::ros::msg::OccupancyGrid,
    map_raw: probmap::ros::msg::Float32MultiArray,
    beliefs: Vec<probmap::ros::msg::OccupancyGrid>,
    beliefs_raw: probmap::ros::msg::Float32MultiArray,
    occupancy: Vec<f64>,
}

#[cfg(feature = "node")]
impl Scene {
    /// `probability_map` and `probability_map_raw` of `map` (Map_T) filled as the node fills
    /// them (`probmap::ros::convert`) and encoded to CDR bytes; returns the bytes' length.
    pub fn encode_map(&self, map: &[f64], msgs: &mut Messages) -> usize {
        use probmap::ros::{convert, msg};
        let stamp = msg::Time::default();
        convert::fill_occupancy_grid(&self.grid, map, stamp, "map", &mut msgs.map);
        convert::fill_map_raw(&self.grid, map, &mut msgs.map_raw);
        let grid = msg::to_cdr(&msgs.map).expect("an OccupancyGrid encodes");
        let raw = msg::to_cdr(&msgs.map_raw).expect("a Float32MultiArray encodes");
        grid.len() + raw.len()
    }

    /// `beliefs/obstacle_<i>` and `beliefs_raw`: each obstacle's P_i(c) over the field
    /// ([`occupancy_with`]), filled and encoded as the node does with its default parameters;
    /// returns the bytes' length.
    pub fn encode_beliefs(
        &self,
        beliefs: &[Belief],
        scratch: &mut MapScratch,
        msgs: &mut Messages,
    ) -> usize {
        use probmap::ros::{convert, msg};
        let stamp = msg::Time::default();
        let l = self.obstacle_count;
        msgs.beliefs.resize_with(l, Default::default);
        convert::set_layout(
            &mut msgs.beliefs_raw,
            &convert::beliefs_layout_dims(&self.grid, l),
        );
        let mut bytes = 0;
        for (b, out) in beliefs.iter().zip(&mut msgs.beliefs) {
            let fp = self.footprint.as_ref();
            occupancy_with(&self.grid, b, fp, scratch, &mut msgs.occupancy);
            convert::fill_occupancy_grid(&self.grid, &msgs.occupancy, stamp, "map", out);
            convert::push_belief_raw(&self.grid, &msgs.occupancy, &mut msgs.beliefs_raw);
            bytes += msg::to_cdr(out).expect("an OccupancyGrid encodes").len();
        }
        bytes
            + msg::to_cdr(&msgs.beliefs_raw)
                .expect("a Float32MultiArray encodes")
                .len()
    }
}

/// `f` over `items` on two threads, order kept.
fn parallel_map<T: Send, U: Send>(items: Vec<T>, f: impl Fn(T) -> U + Sync) -> Vec<U> {
    let mut items: Vec<(usize, T)> = items.into_iter().enumerate().collect();
    let odd: Vec<(usize, T)> = {
        let (even, odd): (Vec<_>, Vec<_>) = items.drain(..).partition(|(i, _)| i % 2 == 0);
        items = even;
        odd
    };
    let f = &f;
    let mut out: Vec<(usize, U)> = std::thread::scope(|s| {
        let other = s.spawn(move || odd.into_iter().map(|(i, t)| (i, f(t))).collect::<Vec<_>>());
        let mut mine: Vec<(usize, U)> = items.into_iter().map(|(i, t)| (i, f(t))).collect();
        mine.extend(other.join().expect("a prediction thread panicked"));
        mine
    });
    out.sort_by_key(|(i, _)| *i);
    out.into_iter().map(|(_, u)| u).collect()
}
