//! An example of consuming the maps: a risk-aware path planner over the present map and the
//! predicted ones (issue 13).
//!
//! The paper builds Map_T so that the vehicle can plan among obstacles it has lost from view.
//! Given Map at t0 and the maps predicted for t0 + h_i (the node's `predicted/map_<ms>ms`),
//! [`plan`] finds the path from the vehicle's position at t0 to a goal that minimises
//!
//! ```text
//! travel_time + risk_weight * expected_collisions
//! ```
//!
//! by time-expanded A* over (cell, time) (`search.rs`): the vehicle moves to its 8 neighbours
//! at `vehicle_speed` or hovers in place, and each step's collision probability is read from
//! the map nearest the step's time, over the cells under the vehicle's disc. The risk model
//! (`risk.rs` derives it above the formula): a step's chance that a collision begins is
//! 1 - prod(1 - a_c) over the cells under the disc at the step's end, a_c = p_c for a cell it
//! newly covers and the rise max(0, p_c(t') - p_c(t)) for one it kept covered; the sum over the
//! steps is the expected number of collisions, a lasting contact counted once.
//! No ROS here: the node's adapter fills a [`MapSeries`] from the OccupancyGrids.
//!
//! The path runs from the start point to its cell's centre, over cell centres, and from the
//! goal cell's centre to the goal point; the legs inside the start and goal cells take time but
//! add no risk (the vehicle's disc is placed at its cell's centre, and the start's own cells
//! are where the vehicle already is).

pub mod config;
pub mod error;
mod risk;
mod search;
pub mod series;

#[cfg(test)]
mod tests;

pub use config::PlannerConfig;
pub use error::{Endpoint, PlanError};
pub use search::Workspace;
pub use series::{MapGeometry, MapSeries, Point, TimedMap};

/// A point of the plan: where the vehicle is to be, and when.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Waypoint {
    /// x (m).
    pub x: f64,
    /// y (m).
    pub y: f64,
    /// Time the vehicle is planned to be there (s, on the maps' clock).
    pub t: f64,
}

/// The cheapest path found, with what it costs.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// From the start (at t0) to the goal; the start and goal exactly, cell centres between.
    /// A wait repeats a position at a later time.
    pub path: Vec<Waypoint>,
    /// Expected number of collisions along the path (the risk model above).
    pub expected_collisions: f64,
    /// Time from the start to the goal (s).
    pub travel_time: f64,
    /// States the search expanded.
    pub expansions: usize,
}

impl Plan {
    /// The cost the plan minimises: travel_time + risk_weight * expected_collisions (s).
    pub fn cost(&self, risk_weight: f64) -> f64 {
        self.travel_time + risk_weight * self.expected_collisions
    }

    /// Length of the path (m).
    pub fn length(&self) -> f64 {
        self.path
            .windows(2)
            .map(|w| (w[1].x - w[0].x).hypot(w[1].y - w[0].y))
            .sum()
    }
}

/// Plans from `start` at the present map's time to `goal` over `series`.
///
/// Refuses a bad configuration, a bad series and a start or goal that is not finite or lies
/// outside the field, before searching; then fails only if the goal cannot be reached without
/// a blocked cell or the search hits `max_expansions`. `work` holds the search's buffers.
pub fn plan(
    series: &MapSeries,
    start: Point,
    goal: Point,
    config: &PlannerConfig,
    work: &mut Workspace,
) -> Result<Plan, PlanError> {
    config.validate()?;
    series.validate()?;
    let start_cell = series.endpoint_cell(Endpoint::Start, start)?;
    let goal_cell = series.endpoint_cell(Endpoint::Goal, goal)?;
    let geometry = &series.geometry;
    let speed = config.vehicle_speed;
    let t0 = series.start_time();
    let start_centre = geometry.centre(start_cell);
    let start_time = t0 + start.distance(start_centre) / speed;
    let found = search::search(series, config, start_cell, start_time, goal_cell, work)?;
    let mut path = Vec::with_capacity(found.states.len() + 2);
    let mut push = |p: Point, t: f64| {
        // A leg of no length and no time (an endpoint at its cell's centre) adds nothing.
        if path.last() != Some(&Waypoint { x: p.x, y: p.y, t }) {
            path.push(Waypoint { x: p.x, y: p.y, t });
        }
    };
    push(start, t0);
    for &(cell, t) in &found.states {
        push(geometry.centre(cell), t);
    }
    let arrival = found.states.last().map_or(start_time, |&(_, t)| t);
    let end = arrival + geometry.centre(goal_cell).distance(goal) / speed;
    push(goal, end);
    Ok(Plan {
        path,
        expected_collisions: found.collisions,
        travel_time: end - t0,
        expansions: found.expansions,
    })
}
