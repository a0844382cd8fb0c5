//! The planner's parameters, each with its meaning, unit, default and effect.

use crate::error::ConfigError;

/// How the planner weighs time against risk and how far it may search.
///
/// The defaults are the example planner's: a vehicle at the paper's speed, a disc of 1 m, and
/// a collision priced at 100 s of travel.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannerConfig {
    /// Speed of the vehicle along the path (m/s, default 8, > 0). A move to a side neighbour
    /// takes `resolution / vehicle_speed` seconds, to a diagonal one sqrt(2) times that; this
    /// time is also the planner's time step (a wait lasts one) and sets where the vehicle is
    /// when each predicted map holds.
    pub vehicle_speed: f64,
    /// Radius of the disc that collides with an obstacle (m, default 1, >= 0). The vehicle at a
    /// cell covers the cells whose centres lie within this radius of the cell's centre (the
    /// convention of the map's `obstacle_radius` footprint). If the map was built with
    /// `obstacle_radius` 0 (obstacle centres only), use the vehicle's radius plus an obstacle's;
    /// if with the obstacle's radius, the vehicle's alone. 0 covers the vehicle's own cell only.
    pub vehicle_radius: f64,
    /// Price of one expected collision in seconds of travel time (s, default 100, >= 0). The
    /// plan minimises `travel_time + risk_weight * expected_collisions`: at 100 the vehicle
    /// takes a 1 s detour to avoid a 1 % chance of collision. 0 plans the shortest path in
    /// time regardless of risk (blocked cells are still avoided).
    pub risk_weight: f64,
    /// Whether the vehicle may wait in place for one time step (default true: a UAV can hover).
    /// Waiting lets the plan let a predicted obstacle pass; without it the vehicle must keep
    /// moving and can only detour.
    pub hover: bool,
    /// Probability from which a cell is a wall (default 1, in (0, 1]). No step may bring a cell
    /// this likely to be occupied under the vehicle's disc, nor stay over a cell whose
    /// probability rises by this much during the step (see `risk::step_collision`); 1 blocks
    /// only certain cells. A cell already under the disc at the start does not hold the
    /// vehicle there. The goal is unreachable when every way to it crosses a blocked cell.
    pub blocking_probability: f64,
    /// Most states the search may expand before it gives up (default 1 000 000, >= 1). The
    /// search state is (cell, time) and, past the last map's time, (cell) alone, so the search
    /// ends on its own; this bound caps its work on a large field.
    pub max_expansions: usize,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        Self {
            vehicle_speed: 8.0,
            vehicle_radius: 1.0,
            risk_weight: 100.0,
            hover: true,
            blocking_probability: 1.0,
            max_expansions: 1_000_000,
        }
    }
}

impl PlannerConfig {
    /// Checks every field against its range; the error names the first field out of it.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let positive = |name: &'static str, value: f64| {
            if !value.is_finite() {
                Err(ConfigError::NotFinite { name, value })
            } else if value <= 0.0 {
                Err(ConfigError::NotPositive { name, value })
            } else {
                Ok(())
            }
        };
        positive("vehicle_speed", self.vehicle_speed)?;
        ConfigError::require_in("vehicle_radius", self.vehicle_radius, 0.0, f64::MAX)?;
        ConfigError::require_in("risk_weight", self.risk_weight, 0.0, f64::MAX)?;
        positive("blocking_probability", self.blocking_probability)?;
        ConfigError::require_in("blocking_probability", self.blocking_probability, 0.0, 1.0)?;
        if self.max_expansions == 0 {
            return Err(ConfigError::NotPositive {
                name: "max_expansions",
                value: 0.0,
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_is_valid() {
        assert_eq!(PlannerConfig::default().validate(), Ok(()));
    }

    /// Each bad field is refused with its own name.
    #[test]
    fn a_bad_field_is_named() {
        type Spoil = fn(&mut PlannerConfig);
        let cases: [(&str, Spoil); 8] = [
            ("vehicle_speed", |c| c.vehicle_speed = 0.0),
            ("vehicle_speed", |c| c.vehicle_speed = f64::NAN),
            ("vehicle_radius", |c| c.vehicle_radius = -0.1),
            ("vehicle_radius", |c| c.vehicle_radius = f64::INFINITY),
            ("risk_weight", |c| c.risk_weight = -1.0),
            ("blocking_probability", |c| c.blocking_probability = 0.0),
            ("blocking_probability", |c| c.blocking_probability = 1.5),
            ("max_expansions", |c| c.max_expansions = 0),
        ];
        for (field, spoil) in cases {
            let mut config = PlannerConfig::default();
            spoil(&mut config);
            let name = match config.validate() {
                Err(ConfigError::NotFinite { name, .. })
                | Err(ConfigError::NotPositive { name, .. })
                | Err(ConfigError::OutOfRange { name, .. }) => name,
                other => panic!("{field}: expected a range error, got {other:?}"),
            };
            assert_eq!(name, field);
        }
    }

    #[test]
    fn zero_radius_and_weight_are_allowed() {
        let config = PlannerConfig {
            vehicle_radius: 0.0,
            risk_weight: 0.0,
            ..PlannerConfig::default()
        };
        assert_eq!(config.validate(), Ok(()));
    }
}
