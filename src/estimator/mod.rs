//! The estimator: the detected set D and its beliefs, their time, prediction to a stamp, and
//! scans applied through association and the measurement update. The math it computes is
//! docs/MODEL.md; its sections are cited by name.
//!
//! An [`Estimator`] holds D (a [`Track`] per detected obstacle: id and belief, sorted by id),
//! D^c implicitly (its l - |D| obstacles have the uniform density and are not stored), the time
//! the beliefs hold for, and its counts ([`ScanStats`]). Two calls change it:
//! - [`Estimator::predict_to`] (`predict.rs`): eq. 2 in steps of at most dt, each followed by the
//!   belief's support trimming and, once it has spread, its move to the coarse level; a jump
//!   beyond the horizon makes every belief the long-run belief (docs/MODEL.md "Time");
//! - [`Estimator::apply_scan_into`] (`scan/`): the scan predicted to its stamp (or applied late),
//!   then check, score (eq. 7), associate (Algorithm 1, jointly), update (eq. 1, eq. 4),
//!   negative information and bookkeeping, each detection's [`Decision`] in a [`ScanOutcome`];
//!   or in two halves, [`Estimator::decide_scan_into`] (every decision final) and
//!   [`Estimator::finish_scan`] (negative information and bookkeeping), for a caller that
//!   reports the decisions first.
//!
//! The map of D and D^c (eq. 3) is read through `&self` ([`Estimator::fused_map`]), in a
//! `map::Workspace` the caller owns; the maps at T + h predicted with no further scan through a
//! [`Forecast`] (`forecast.rs`). The buffers prediction and the scan update reuse are one
//! field, the estimator's `Workspace` (the motion model's among them, one per worker). The
//! phases that touch every belief run across the cores above
//! [`EstimatorTuning::parallel_min_cells`]; each belief is computed the same way on any thread,
//! so the results are bit for bit those of the serial path (docs/MODEL.md "What does not change
//! the math").

mod config;
mod forecast;
mod outcome;
mod predict;
mod scan;
mod workspace;

use std::sync::{Arc, OnceLock};

use crate::belief::Belief;
use crate::error::ConfigError;
use crate::grid::{Grid, Level};
use crate::map::{self, Footprint, Occupancies};
use crate::motion::{self, MotionModel};

pub use config::{EstimatorConfig, EstimatorTuning};
pub use forecast::{Advance, Forecast};
pub use outcome::{Decision, DecisionKind, Reason, ScanOutcome, ScanStats};
pub use scan::Scan;
pub(crate) use workspace::Workspace;

/// A cell of a p_i, of negative information or of the map's fusion (a product, a sum, the
/// renormalisation) costs about a twentieth of a cell of prediction (docs/PERFORMANCE.md), so
/// those phases go parallel at this many times `parallel_min_cells`.
const CHEAP_PHASE_FACTOR: usize = 20;

/// A detected obstacle: its id and belief.
#[derive(Debug, PartialEq)]
pub struct Track {
    /// Obstacle id, 1..=l.
    pub id: usize,
    /// Its belief over X.
    pub belief: Belief,
    /// False while a new obstacle awaits `confirm_new_after` detections.
    pub confirmed: bool,
}

impl Clone for Track {
    fn clone(&self) -> Self {
        Self {
            id: self.id,
            belief: self.belief.clone(),
            confirmed: self.confirmed,
        }
    }

    /// Copies `source` into this track, its belief into this belief's own mass buffer
    /// ([`Belief::clone_from`]): no allocation while it has room.
    fn clone_from(&mut self, source: &Self) {
        self.id = source.id;
        self.belief.clone_from(&source.belief);
        self.confirmed = source.confirmed;
    }
}

/// How often an obstacle of D has been seen, for deferred confirmation.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Sightings {
    /// Scans that detected it since it entered D.
    pub detections: usize,
    /// Applied scans in a row, up to now, that did not detect it.
    pub missed: usize,
}

/// The estimator state: D with its beliefs, D^c implicit and uniform.
///
/// Cloning copies every belief (the motion model is shared): a snapshot to replay from.
/// `clone_from` restores such a snapshot into an estimator's own buffers (see
/// [`Estimator::clone_from`](#method.clone_from)).
pub struct Estimator {
    /// What it was built from, the tuning included.
    config: EstimatorConfig,
    motion: Arc<dyn MotionModel>,
    /// The coarse level, when the tuning and the grid give one.
    coarse: Option<CoarseLevel>,
    footprint: Option<Footprint>,
    time: f64,
    /// D, sorted by id.
    tracks: Vec<Track>,
    /// Sightings of obstacle id at index id - 1 (meaningful while id is in D).
    sightings: Vec<Sightings>,
    /// Mass trimmed from obstacle id's support since it entered D, at index id - 1.
    trimmed: Vec<f64>,
    stats: ScanStats,
    /// The model's long-run belief, computed on first need.
    long_run: Option<Arc<Belief>>,
    /// Buffers reused from call to call, so that a steady tick allocates nothing.
    work: Workspace,
    /// P_u(c) of an undetected obstacle (it depends only on the grid and the footprint),
    /// computed on first need and shared by every undetected id's field.
    undetected_occupancy: OnceLock<Arc<[f64]>>,
}

impl Clone for Estimator {
    fn clone(&self) -> Self {
        Self {
            config: self.config.clone(),
            motion: Arc::clone(&self.motion),
            coarse: self.coarse.clone(),
            footprint: self.footprint.clone(),
            time: self.time,
            tracks: self.tracks.clone(),
            sightings: self.sightings.clone(),
            trimmed: self.trimmed.clone(),
            stats: self.stats,
            long_run: self.long_run.clone(),
            work: self.work.clone(),
            undetected_occupancy: self.undetected_occupancy.clone(),
        }
    }

    /// Makes this estimator `source`'s state in its own buffers: each belief copied into the
    /// mass buffer of the track at its position in D ([`Track::clone_from`]), the workspace kept
    /// as warm as it is (its contents never outlive a call; a scan decided and not finished is
    /// copied). An estimator that has predicted from `source`'s state before predicts the same
    /// step again allocating nothing: its beliefs' buffers have room for the windows the step
    /// grows to, its workspaces for the step.
    fn clone_from(&mut self, source: &Self) {
        self.config.clone_from(&source.config);
        self.motion = Arc::clone(&source.motion);
        self.coarse.clone_from(&source.coarse);
        self.footprint.clone_from(&source.footprint);
        self.time = source.time;
        self.tracks.clone_from(&source.tracks);
        self.sightings.clone_from(&source.sightings);
        self.trimmed.clone_from(&source.trimmed);
        self.stats = source.stats;
        self.long_run.clone_from(&source.long_run);
        self.work.clone_from(&source.work);
        self.undetected_occupancy
            .clone_from(&source.undetected_occupancy);
    }
}

/// The coarse level of the field's grid and the motion model built for it (same parameters and
/// dt as the field's).
#[derive(Clone)]
struct CoarseLevel {
    level: Level,
    grid: Grid,
    motion: Arc<dyn MotionModel>,
}

impl std::fmt::Debug for Estimator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Estimator")
            .field("time", &self.time)
            .field(
                "detected",
                &self.tracks.iter().map(|t| t.id).collect::<Vec<_>>(),
            )
            .field("stats", &self.stats)
            .finish_non_exhaustive()
    }
}

impl Estimator {
    /// An estimator with every obstacle undetected at time `start` (s). Every number of `config`
    /// is checked first ([`EstimatorConfig::validate`]); the motion models (of the field and of
    /// the coarse level its tuning gives) and the footprint are built once, here.
    pub fn new(config: EstimatorConfig, start: f64) -> Result<Self, ConfigError> {
        config.validate()?;
        if !start.is_finite() {
            return Err(ConfigError::NotFinite {
                name: "start",
                value: start,
            });
        }
        let motion = Arc::from(motion::build(&config.grid, &config.motion, config.dt)?);
        let footprint = Footprint::disc(&config.grid, config.obstacle_radius);
        let coarse = coarse_level(&config)?;
        let l = config.obstacle_count;
        Ok(Self {
            sightings: vec![Sightings::default(); l],
            trimmed: vec![0.0; l],
            config,
            motion,
            coarse,
            footprint,
            time: start,
            tracks: Vec::with_capacity(l),
            stats: ScanStats::default(),
            long_run: None,
            work: Workspace::new(l),
            undetected_occupancy: OnceLock::new(),
        })
    }

    /// An estimator whose detected set D is `tracks` at time `time` (s), every other obstacle
    /// undetected: a state saved or built elsewhere (benchmarks, replays), loaded as it is.
    ///
    /// Each track counts as detected (a confirmed one as often as confirmation needs, a
    /// tentative one once) and missed in no scan since; every belief is taken to hold for
    /// `time`. A belief held at a coarse level other than this estimator's (one built with
    /// another tuning) is refined to the field's level over its whole support, its mass
    /// conserved to rounding; the next prediction steps coarsen it again at this estimator's
    /// level if it is spread enough. Refused (`Invalid`, naming `tracks`) when an id is outside
    /// 1..=l or held twice, or a belief does not fit the grid (level, heading bins, window) or
    /// has no mass.
    pub fn with_tracks(
        config: EstimatorConfig,
        time: f64,
        mut tracks: Vec<Track>,
    ) -> Result<Self, ConfigError> {
        let mut estimator = Self::new(config, time)?;
        let l = estimator.config.obstacle_count;
        tracks.sort_unstable_by_key(|t| t.id);
        for (i, track) in tracks.iter().enumerate() {
            let id = track.id;
            if !(1..=l).contains(&id) {
                return Err(invalid_tracks(format!(
                    "Obstacle id {id} is not in 1..={l}"
                )));
            }
            if i > 0 && tracks[i - 1].id == id {
                return Err(invalid_tracks(format!("Obstacle id {id} is given twice")));
            }
            estimator.check_fits(track)?;
        }
        let confirm_after = estimator.config.confirm_new_after;
        for track in &mut tracks {
            let b = &track.belief;
            if !b.level().is_fine() && Some(b.level()) != estimator.coarse_level() {
                track.belief = b
                    .refined(b.window().refined(b.level()))
                    .expect("a belief's support overlaps itself");
            }
            track.belief.time = time;
            estimator.sightings[track.id - 1] = Sightings {
                detections: if track.confirmed { confirm_after } else { 1 },
                missed: 0,
            };
        }
        estimator.tracks.extend(tracks);
        Ok(estimator)
    }

    /// Refuses a track whose belief does not fit the grid at its own level (a level dividing the
    /// grid, its heading bins, a window inside the field) or has no mass.
    fn check_fits(&self, track: &Track) -> Result<(), ConfigError> {
        let (id, b, grid) = (track.id, &track.belief, &self.config.grid);
        let Level { xy, heading } = b.level();
        let divides = xy >= 1
            && heading >= 1
            && grid.nx.is_multiple_of(xy)
            && grid.ny.is_multiple_of(xy)
            && grid.heading_bins.is_multiple_of(heading);
        let w = b.window();
        let fits = divides && {
            let own = grid.coarsened(b.level());
            b.heading_bins() == own.heading_bins
                && w.nx > 0
                && w.ny > 0
                && w.x1() <= own.nx
                && w.y1() <= own.ny
        };
        if !fits {
            return Err(invalid_tracks(format!(
                "Obstacle {id}'s belief ({w:?}, {} heading bins, {:?}) does not fit the grid",
                b.heading_bins(),
                b.level()
            )));
        }
        let total = b.total();
        if !(total.is_finite() && total > 0.0) {
            return Err(invalid_tracks(format!(
                "Obstacle {id}'s belief has no mass (total {total})"
            )));
        }
        Ok(())
    }

    /// The configuration it was built from.
    pub fn config(&self) -> &EstimatorConfig {
        &self.config
    }

    /// The grid.
    pub fn grid(&self) -> &Grid {
        &self.config().grid
    }

    /// The time the beliefs hold for (s).
    pub fn time(&self) -> f64 {
        self.time
    }

    /// The detected obstacles D (confirmed and tentative), by id.
    pub fn tracks(&self) -> &[Track] {
        &self.tracks
    }

    /// The detected obstacle `id`, if it is in D.
    pub fn track(&self, id: usize) -> Option<&Track> {
        self.tracks.iter().find(|t| t.id == id)
    }

    /// How often obstacle `id` has been seen, while it is in D.
    pub fn sightings(&self, id: usize) -> Option<Sightings> {
        self.track(id).map(|t| self.sightings[t.id - 1])
    }

    /// |D^c|, the obstacles never detected (or dropped back): l - |D|.
    pub fn undetected(&self) -> usize {
        self.config.obstacle_count - self.tracks.len()
    }

    /// Counts of what the estimator has done (scans, prediction, support trimming).
    pub fn stats(&self) -> ScanStats {
        self.stats
    }

    /// Mass trimmed from obstacle `id`'s support since it entered D (docs/MODEL.md "Support
    /// trimming"), while it is in D.
    pub fn trimmed_mass(&self, id: usize) -> Option<f64> {
        self.track(id).map(|t| self.trimmed[t.id - 1])
    }

    /// How the work is spent (the configuration's tuning).
    pub fn tuning(&self) -> EstimatorTuning {
        self.config.tuning
    }

    /// The coarse level beliefs are moved to once spread (docs/MODEL.md "The coarse level"), or
    /// `None` when the tuning or the grid gives none. Each belief says which level it is held at
    /// ([`Belief::level`]) and reads the field's grid at it, so a caller passes
    /// [`Estimator::grid`] to every belief method whatever its level.
    pub fn coarse_level(&self) -> Option<Level> {
        self.coarse.as_ref().map(|c| c.level)
    }

    /// The grid of the coarse level, when there is one ([`Grid::coarsened`]).
    pub fn coarse_grid(&self) -> Option<&Grid> {
        self.coarse.as_ref().map(|c| &c.grid)
    }

    /// The motion model in use.
    pub fn motion(&self) -> &dyn MotionModel {
        self.motion.as_ref()
    }

    /// Map_T (eq. 3) over the field, `[iy][ix]`, into `out`, in the caller's workspace
    /// ([`map::fused_map_with`]): no allocation once `work` and `out` have grown.
    pub fn fused_map(&self, work: &mut map::Workspace, out: &mut Vec<f64>) {
        let beliefs = self.tracks.iter().map(|t| &t.belief);
        let (grid, undetected, footprint) = (
            &self.config.grid,
            self.undetected(),
            self.footprint.as_ref(),
        );
        map::fused_map_with(grid, beliefs, undetected, footprint, work, out)
    }

    /// Map_T into `out` (as [`Estimator::fused_map`], in the caller's workspace `work`) and, in
    /// the same pass over the beliefs, P_i(c) of every obstacle id into `occupancy` (as
    /// [`Estimator::occupancy`] gives them; the undetected ids share one P_u(c)): what a node
    /// that publishes the map and every obstacle's occupancy needs, reading each belief once.
    /// Split across the cores (the same values) when the detected obstacles' fields hold at
    /// least 20 times [`EstimatorTuning::parallel_min_cells`] cells, a cheap phase's threshold.
    pub fn fused_map_and_occupancy(
        &self,
        work: &mut map::Workspace,
        out: &mut Vec<f64>,
        occupancy: &mut Occupancies,
    ) {
        let grid = &self.config.grid;
        // A fused cell costs about what a cheap phase's does: a sum over its heading layers and
        // a write of each obstacle's field.
        let parallel = worth_splitting(
            self.tracks.len() * grid.cells_xy(),
            self.config
                .tuning
                .parallel_min_cells
                .saturating_mul(CHEAP_PHASE_FACTOR),
        );
        map::fused_map_and_occupancy(
            grid,
            self.tracks.iter().map(|t| &t.belief),
            self.undetected(),
            self.footprint.as_ref(),
            work,
            out,
            &mut occupancy.by_track,
            parallel,
        );
        let slot = &mut occupancy.slot;
        slot.clear();
        slot.resize(self.config.obstacle_count, None);
        for (j, track) in self.tracks.iter().enumerate() {
            slot[track.id - 1] = Some(j);
        }
        occupancy.undetected = Arc::clone(self.undetected_occupancy());
    }

    /// P_u(c) of an undetected obstacle, computed on first need.
    fn undetected_occupancy(&self) -> &Arc<[f64]> {
        self.undetected_occupancy.get_or_init(|| {
            map::undetected_occupancy(&self.config.grid, self.footprint.as_ref()).into()
        })
    }

    /// P_i(c) of obstacle `id` (1..=l) over the field; uniform for an undetected id.
    ///
    /// Panics when `id` is not in 1..=l.
    pub fn occupancy(&self, id: usize) -> Vec<f64> {
        assert!(
            (1..=self.config.obstacle_count).contains(&id),
            "Obstacle id {id} is not in 1..={}",
            self.config.obstacle_count
        );
        match self.track(id) {
            Some(track) => {
                map::occupancy(&self.config.grid, &track.belief, self.footprint.as_ref())
            }
            None => self.undetected_occupancy().to_vec(),
        }
    }
}

/// Whether a phase touching `cells` cells is worth splitting across the cores, at `threshold`
/// (and there is more than one).
pub fn worth_splitting(cells: usize, threshold: usize) -> bool {
    cells >= threshold && rayon::current_num_threads() > 1
}

/// The refusal of `with_tracks`' tracks, saying why.
fn invalid_tracks(reason: String) -> ConfigError {
    ConfigError::Invalid {
        name: "tracks",
        reason,
    }
}

/// The coarse level the tuning of `config` gives its grid, with its motion model, or `None`.
fn coarse_level(config: &EstimatorConfig) -> Result<Option<CoarseLevel>, ConfigError> {
    let tuning = &config.tuning;
    let level = config
        .grid
        .coarse_level(tuning.coarse_cell, tuning.coarse_heading_bins);
    if level.is_fine() {
        return Ok(None);
    }
    let grid = config.grid.coarsened(level);
    let motion = Arc::from(motion::build(&grid, &config.motion, config.dt)?);
    Ok(Some(CoarseLevel {
        level,
        grid,
        motion,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The map pass gives each detected id its own field and every undetected id the one
    /// shared P_u(c), each equal to `occupancy(id)`; a buffer reused from a call with other
    /// tracks holds nothing stale.
    #[test]
    fn occupancies_hold_every_id_and_share_the_undetected_field() {
        // A belief uniform over a 4 x 4 corner of the field: P_i(c) unlike P_u(c).
        let corner = Grid::new(4.0, 4.0, 0.0, 0.0, 1.0, 36).unwrap();
        let fresh = |id| Track {
            id,
            belief: Belief::uniform(&corner, 2.0),
            confirmed: true,
        };
        let mut occupancy = Occupancies::new();
        let (mut work, mut map) = (map::Workspace::new(), Vec::new());
        for ids in [vec![2, 5], vec![1, 5, 8], vec![]] {
            let tracks = ids.iter().map(|&id| fresh(id)).collect();
            let est = Estimator::with_tracks(EstimatorConfig::paper(), 2.0, tracks).unwrap();
            est.fused_map_and_occupancy(&mut work, &mut map, &mut occupancy);
            assert_eq!(occupancy.len(), 8);
            for id in 1..=8 {
                assert_eq!(
                    occupancy.of(id),
                    est.occupancy(id),
                    "obstacle {id} of {ids:?}"
                );
                assert_eq!(occupancy.is_undetected(id), !ids.contains(&id));
            }
            let shared: Vec<*const f64> = (1..=8)
                .filter(|&id| occupancy.is_undetected(id))
                .map(|id| occupancy.of(id).as_ptr())
                .collect();
            assert!(
                shared.windows(2).all(|w| w[0] == w[1]),
                "one P_u(c) for all"
            );
            assert_eq!(occupancy.iter().count(), 8);
        }
    }

    #[test]
    fn tracks_that_do_not_fit_are_refused() {
        let g = Grid::paper();
        let track = |id| Track {
            id,
            belief: Belief::uniform(&g, 0.0),
            confirmed: true,
        };
        let load = |tracks| Estimator::with_tracks(EstimatorConfig::paper(), 2.0, tracks);
        let est = load(vec![track(3), track(1)]).unwrap();
        assert_eq!(
            est.tracks().iter().map(|t| t.id).collect::<Vec<_>>(),
            [1, 3]
        );
        assert_eq!((est.undetected(), est.tracks()[0].belief.time), (6, 2.0));
        assert!(load(vec![track(2), track(2)]).is_err());
        assert!(load(vec![track(9)]).is_err());
        let small = Grid::new(4.0, 4.0, 0.0, 0.0, 1.0, 36).unwrap();
        let foreign = Track {
            id: 1,
            belief: Belief::uniform(&small, 0.0),
            confirmed: true,
        };
        // A 4 x 4 window fits the paper's grid; 8 heading bins do not.
        assert!(load(vec![foreign]).is_ok());
        let coarse = Grid::new(4.0, 4.0, 0.0, 0.0, 1.0, 8).unwrap();
        let foreign = Track {
            id: 1,
            belief: Belief::uniform(&coarse, 0.0),
            confirmed: true,
        };
        assert!(matches!(
            load(vec![foreign]),
            Err(ConfigError::Invalid { name: "tracks", .. })
        ));
    }
}
