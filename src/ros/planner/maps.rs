//! The maps as the planner reads them: an OccupancyGrid to probabilities, and the present and
//! predicted maps of one base time gathered into a [`MapSeries`].
//!
//! The encoding is the node's `probability_map` one (docs/INTERFACE.md): `data[iy * width + ix]`
//! is the occupancy probability in percent, 0 to 100, and -1 marks a cell the map knows nothing
//! of, read here as `unknown_probability`. A map predicted for horizon h at base time T is
//! stamped T + h; the present map is stamped T. Maps are grouped by T = stamp - h, so that one
//! series holds the maps computed from one belief.

use std::collections::BTreeMap;

use thiserror::Error;

use crate::planner::{MapGeometry, MapSeries, TimedMap};
use crate::ros::clock::{nanos_from_secs, secs_from_nanos, Nanos};
use crate::ros::msg::OccupancyGrid;

/// Largest rotation of a map's origin accepted as none (the quaternion's |z| and |x|, |y|).
const ROTATION_TOLERANCE: f64 = 1e-9;

/// Why an OccupancyGrid gives no map to plan on.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum MapError {
    /// The grid is not in the planner's frame.
    #[error("Map frame {frame:?} is not the planner's frame {expected:?}")]
    Frame {
        /// The grid's `header.frame_id`.
        frame: String,
        /// `frame_id`.
        expected: String,
    },
    /// `data` does not hold `width * height` cells.
    #[error("Map has {len} cells, its info says {width} x {height}")]
    Size {
        /// Cells given.
        len: usize,
        /// `info.width`.
        width: u32,
        /// `info.height`.
        height: u32,
    },
    /// A cell value that is neither -1 nor in 0..=100.
    #[error("Map cell {index} holds {value}, neither -1 nor a percentage")]
    Value {
        /// Row-major index of the cell.
        index: usize,
        /// The value given.
        value: i8,
    },
    /// The grid's origin is rotated; the planner reads axis-aligned maps only.
    #[error("Map origin is rotated; only axis-aligned maps are read")]
    Rotated,
}

/// One received map: its stamp (ns), its geometry and its probabilities.
#[derive(Debug, Clone, PartialEq)]
pub struct ReceivedMap {
    /// `header.stamp` (ns of ROS time).
    pub stamp: Nanos,
    /// Where its cells lie.
    pub geometry: MapGeometry,
    /// Occupancy probability per cell, row-major, x fastest.
    pub occupancy: Vec<f64>,
}

/// The map a grid carries, each cell `value / 100`, unknown cells `unknown_probability`.
pub fn read_grid(
    grid: &OccupancyGrid,
    frame_id: &str,
    unknown_probability: f64,
) -> Result<ReceivedMap, MapError> {
    if grid.header.frame_id != frame_id {
        return Err(MapError::Frame {
            frame: grid.header.frame_id.clone(),
            expected: frame_id.into(),
        });
    }
    let info = &grid.info;
    if (info.width as usize).checked_mul(info.height as usize) != Some(grid.data.len()) {
        return Err(MapError::Size {
            len: grid.data.len(),
            width: info.width,
            height: info.height,
        });
    }
    let q = &info.origin.orientation;
    if q.x.abs().max(q.y.abs()).max(q.z.abs()) > ROTATION_TOLERANCE {
        return Err(MapError::Rotated);
    }
    let occupancy = grid
        .data
        .iter()
        .enumerate()
        .map(|(index, &value)| match value {
            -1 => Ok(unknown_probability),
            0..=100 => Ok(f64::from(value) / 100.0),
            _ => Err(MapError::Value { index, value }),
        })
        .collect::<Result<Vec<f64>, MapError>>()?;
    Ok(ReceivedMap {
        stamp: grid.header.stamp.to_nanos(),
        geometry: MapGeometry {
            origin_x: info.origin.position.x,
            origin_y: info.origin.position.y,
            resolution: f64::from(info.resolution),
            nx: info.width as usize,
            ny: info.height as usize,
        },
        occupancy,
    })
}

/// The maps received for one base time T: the present one (slot 0) and one per horizon.
#[derive(Debug, Clone)]
struct Group {
    /// Slot i: the map for horizon i - 1 (slot 0 the present map), once received.
    maps: Vec<Option<ReceivedMap>>,
}

/// The present and predicted maps gathered by base time, the newest groups kept.
#[derive(Debug, Clone)]
pub struct MapGroups {
    /// The horizons (s), ascending.
    horizons: Vec<f64>,
    /// By base time (ns).
    groups: BTreeMap<Nanos, Group>,
}

/// How many base times are kept waiting for their maps (older ones are dropped).
const KEPT_GROUPS: usize = 4;

impl MapGroups {
    /// No maps yet, for `horizons` (s, ascending).
    pub fn new(horizons: Vec<f64>) -> Self {
        MapGroups {
            horizons,
            groups: BTreeMap::new(),
        }
    }

    /// Files `map` of slot `slot` (0 the present map, i the map of horizon i - 1) under its
    /// base time, and returns that base time (ns).
    pub fn insert(&mut self, slot: usize, map: ReceivedMap) -> Nanos {
        let h = slot
            .checked_sub(1)
            .map_or(0, |i| nanos_from_secs(self.horizons[i]));
        let base = map.stamp - h;
        let slots = self.horizons.len() + 1;
        let group = self.groups.entry(base).or_insert_with(|| Group {
            maps: vec![None; slots],
        });
        group.maps[slot] = Some(map);
        while self.groups.len() > KEPT_GROUPS {
            self.groups.pop_first();
        }
        base
    }

    /// Whether every map of base time `base` has arrived.
    pub fn complete(&self, base: Nanos) -> bool {
        self.groups
            .get(&base)
            .is_some_and(|g| g.maps.iter().all(Option::is_some))
    }

    /// Takes the maps of base time `base` (and forgets every older group) as a series whose
    /// times are seconds after `base`: the present map and the predicted ones that arrived on
    /// its geometry. `None` without the present map.
    pub fn take_series(&mut self, base: Nanos) -> Option<MapSeries> {
        let group = self.groups.remove(&base)?;
        self.groups.retain(|&b, _| b > base);
        let mut maps = group.maps.into_iter().flatten();
        let present = maps.next().filter(|m| m.stamp == base)?;
        let geometry = present.geometry.clone();
        let timed = |m: ReceivedMap| TimedMap {
            time: secs_from_nanos(m.stamp - base),
            occupancy: m.occupancy,
        };
        let mut series = vec![timed(present)];
        series.extend(maps.filter(|m| m.geometry == geometry).map(timed));
        Some(MapSeries {
            geometry,
            maps: series,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ros::msg::{Header, MapMetaData, Time};

    fn grid(stamp: Nanos, data: Vec<i8>) -> OccupancyGrid {
        let mut g = OccupancyGrid {
            header: Header {
                stamp: Time::from_nanos(stamp),
                frame_id: "map".into(),
            },
            info: MapMetaData {
                resolution: 0.5,
                width: 3,
                height: 2,
                ..Default::default()
            },
            data,
        };
        g.info.origin.position.x = -1.0;
        g.info.origin.orientation.w = 1.0;
        g
    }

    #[test]
    fn cells_are_percentages_and_unknown_is_the_parameter() {
        let m = read_grid(&grid(5, vec![0, 50, 100, -1, 1, 99]), "map", 0.75).unwrap();
        assert_eq!(m.occupancy, [0.0, 0.5, 1.0, 0.75, 0.01, 0.99]);
        assert_eq!(
            (m.geometry.nx, m.geometry.ny, m.geometry.origin_x),
            (3, 2, -1.0)
        );
        assert_eq!(m.stamp, 5);
    }

    #[test]
    fn bad_grids_are_refused_by_name() {
        let e = |g: &OccupancyGrid| read_grid(g, "map", 1.0).unwrap_err().to_string();
        assert_eq!(
            e(&grid(0, vec![0; 5])),
            "Map has 5 cells, its info says 3 x 2"
        );
        assert_eq!(
            e(&grid(0, vec![0, 0, 101, 0, 0, 0])),
            "Map cell 2 holds 101, neither -1 nor a percentage"
        );
        let mut g = grid(0, vec![0; 6]);
        g.header.frame_id = "odom".into();
        assert_eq!(
            e(&g),
            "Map frame \"odom\" is not the planner's frame \"map\""
        );
        let mut g = grid(0, vec![0; 6]);
        g.info.origin.orientation.z = 0.5;
        assert_eq!(
            e(&g),
            "Map origin is rotated; only axis-aligned maps are read"
        );
    }

    #[test]
    fn maps_are_grouped_by_their_base_time() {
        let mut groups = MapGroups::new(vec![0.5, 1.0]);
        let map = |stamp| read_grid(&grid(stamp, vec![0; 6]), "map", 1.0).unwrap();
        let t = 10 * 1_000_000_000;
        assert_eq!(groups.insert(2, map(t + 1_000_000_000)), t);
        assert!(!groups.complete(t));
        assert_eq!(groups.insert(0, map(t)), t);
        assert_eq!(groups.insert(1, map(t + 500_000_000)), t);
        assert!(groups.complete(t));
        let series = groups.take_series(t).unwrap();
        let times: Vec<f64> = series.maps.iter().map(|m| m.time).collect();
        assert_eq!(times, [0.0, 0.5, 1.0]);
        assert_eq!(series.validate(), Ok(()));
        assert!(groups.take_series(t).is_none());
    }

    #[test]
    fn a_group_without_its_present_map_gives_no_series() {
        let mut groups = MapGroups::new(vec![0.5]);
        let map = |stamp| read_grid(&grid(stamp, vec![0; 6]), "map", 1.0).unwrap();
        let base = groups.insert(1, map(1_500_000_000));
        assert!(groups.take_series(base).is_none());
        // Without horizons every present map is a complete group of its own.
        let mut groups = MapGroups::new(vec![]);
        let base = groups.insert(0, map(7));
        assert!(groups.complete(base));
        assert_eq!(groups.take_series(base).unwrap().maps.len(), 1);
    }
}
