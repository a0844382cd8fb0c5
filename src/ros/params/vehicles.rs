//! Several vehicles on one map (`vehicles`): their names, and each one's own sensor from the
//! per-vehicle parameters `vehicles.<name>.sensor.*`.
//!
//! The names of the per-vehicle parameters depend on the value of `vehicles`, so they cannot be
//! rows of the declaration table. Each one is declared by its `sensor.*` twin instead: the same
//! type, range and unit, its default that parameter's value. The node declares (and its
//! parameter services list and describe) `vehicles.<name>.sensor.<x>` for every name in
//! `vehicles` and every `x` of [`SENSOR_FIELDS`]; `--help` and the README list each once as
//! `vehicles.<name>.sensor.<x>` ([`template_rows`]).
//!
//! In a params file the names are written as dotted keys (`vehicles.a.sensor.range: 5.0`): a
//! `vehicles:` mapping would clash with the `vehicles` list.

use std::collections::BTreeMap;

use ros2_client::parameters::{ParameterDescriptor, ParameterValue};

use super::check::ParamError;
use super::declare::{Declaration, Executable};
use super::names::valid_token;
use crate::sensor::SensorParams;

/// The list parameter naming the vehicles.
pub const VEHICLES: &str = "vehicles";

/// The `sensor.*` parameters a vehicle may override, in declaration order.
pub const SENSOR_FIELDS: [&str; 5] = [
    "sensor.range",
    "sensor.angle",
    "sensor.sigma_xy",
    "sensor.sigma_theta",
    "sensor.detection_probability",
];

/// One vehicle of `vehicles`: its name (the prefix of its topics and base frame) and sensor.
#[derive(Debug, Clone, PartialEq)]
pub struct VehicleParams {
    /// The name, a ROS name token.
    pub name: String,
    /// `sensor.*`, with this vehicle's `vehicles.<name>.sensor.*` in their place.
    pub sensor: SensorParams,
}

impl VehicleParams {
    /// The topic or frame `name` of this vehicle: `<vehicle>/<name>`.
    pub fn prefixed(&self, name: &str) -> String {
        format!("{}/{name}", self.name)
    }
}

/// `vehicles.<vehicle>.sensor.<x>` split into the vehicle's name and `sensor.<x>`; `None` for
/// a name of another form.
fn split_name(name: &str) -> Option<(&str, &str)> {
    let rest = name.strip_prefix("vehicles.")?;
    let (vehicle, field) = rest.split_once('.')?;
    field.starts_with("sensor.").then_some((vehicle, field))
}

/// Whether `name` is of the per-vehicle form `vehicles.<name>.<...>`, to be checked by
/// [`vehicle_params`] once `vehicles` is known.
pub(super) fn is_per_vehicle(name: &str) -> bool {
    name.strip_prefix("vehicles.")
        .is_some_and(|rest| !rest.is_empty())
}

/// Splits the given values of an executable that declares `vehicles` into the declared ones
/// and the per-vehicle ones (checked later, against `vehicles`).
pub(super) fn split_given(
    exe: &Executable,
    given: BTreeMap<String, ParameterValue>,
) -> (
    BTreeMap<String, ParameterValue>,
    BTreeMap<String, ParameterValue>,
) {
    if exe.declaration(VEHICLES).is_none() {
        return (given, BTreeMap::new());
    }
    given.into_iter().partition(|(n, _)| !is_per_vehicle(n))
}

/// The vehicles `names` lists, each with `base` (the `sensor.*` values) overridden by its own
/// `vehicles.<name>.sensor.*` among `given`. Refused: a name that is not a ROS name token or
/// comes twice, a per-vehicle parameter of a vehicle not listed or of a field not in
/// [`SENSOR_FIELDS`], a value its `sensor.*` twin refuses.
pub(super) fn vehicle_params(
    exe: &Executable,
    names: &[String],
    base: &SensorParams,
    given: &BTreeMap<String, ParameterValue>,
) -> Result<Vec<VehicleParams>, ParamError> {
    check_names(names)?;
    let mut vehicles: Vec<VehicleParams> = names
        .iter()
        .map(|name| VehicleParams {
            name: name.clone(),
            sensor: base.clone(),
        })
        .collect();
    for (name, value) in given {
        let unknown = |why: String| ParamError::Vehicle {
            message: format!("Parameter {name}: {why}"),
        };
        let Some((vehicle, field)) = split_name(name).filter(|(_, f)| SENSOR_FIELDS.contains(f))
        else {
            return Err(unknown(format!(
                "not a per-vehicle parameter (those are vehicles.<name>.{})",
                SENSOR_FIELDS.join(", vehicles.<name>.")
            )));
        };
        let Some(v) = vehicles.iter_mut().find(|v| v.name == vehicle) else {
            return Err(unknown(format!(
                "{vehicle:?} is not one of vehicles [{}]",
                names.join(", ")
            )));
        };
        let decl = exe.declaration(field).expect("SENSOR_FIELDS are declared");
        let checked = decl.check(value).map_err(|e| ParamError::Vehicle {
            message: e.to_string().replacen(field, name, 1),
        })?;
        let ParameterValue::Double(x) = checked else {
            unreachable!("{field} is declared double")
        };
        *sensor_field(&mut v.sensor, field) = x;
    }
    Ok(vehicles)
}

/// The field of `sensor` that parameter `field` (one of [`SENSOR_FIELDS`]) sets.
fn sensor_field<'a>(sensor: &'a mut SensorParams, field: &str) -> &'a mut f64 {
    match field {
        "sensor.range" => &mut sensor.range,
        "sensor.angle" => &mut sensor.angle,
        "sensor.sigma_xy" => &mut sensor.sigma_xy,
        "sensor.sigma_theta" => &mut sensor.sigma_theta,
        "sensor.detection_probability" => &mut sensor.detection_probability,
        other => unreachable!("{other} is not a sensor field"),
    }
}

/// The value of `sensor`'s field named by `field` (one of [`SENSOR_FIELDS`]).
fn sensor_value(sensor: &SensorParams, field: &str) -> f64 {
    *sensor_field(&mut sensor.clone(), field)
}

/// Each vehicle name a ROS name token (it prefixes topics and a frame), none twice.
fn check_names(names: &[String]) -> Result<(), ParamError> {
    for (i, name) in names.iter().enumerate() {
        let why = if !valid_token(name) {
            "is not a ROS name token ([A-Za-z_][A-Za-z0-9_]*): it prefixes the vehicle's topics"
        } else if names[..i].contains(name) {
            "is named twice"
        } else {
            continue;
        };
        return Err(ParamError::Vehicle {
            message: format!("Parameter {VEHICLES}[{i}] = {name:?} {why}"),
        });
    }
    Ok(())
}

/// The per-vehicle parameters the node declares, vehicle by vehicle, field by field, with the
/// values it runs with.
pub(super) fn declared_values(vehicles: &[VehicleParams]) -> Vec<(String, ParameterValue)> {
    vehicles
        .iter()
        .flat_map(|v| {
            SENSOR_FIELDS.iter().map(move |field| {
                let value = ParameterValue::Double(sensor_value(&v.sensor, field));
                (format!("vehicles.{}.{field}", v.name), value)
            })
        })
        .collect()
}

/// The descriptor of per-vehicle parameter `name` (its `sensor.*` twin's, renamed), `None`
/// for any other name.
pub fn descriptor(exe: &Executable, name: &str) -> Option<ParameterDescriptor> {
    let (vehicle, field) = split_name(name)?;
    let twin = exe.declaration(field).filter(|_| is_sensor_field(field))?;
    let mut d = twin.descriptor();
    d.name = name.to_string();
    d.description = format!("Vehicle {vehicle}'s own {field}: {}", d.description);
    Some(d)
}

fn is_sensor_field(field: &str) -> bool {
    SENSOR_FIELDS.contains(&field)
}

/// The per-vehicle parameters as `--help` and the README list them: for each of
/// [`SENSOR_FIELDS`], its name `vehicles.<name>.sensor.<x>` and its `sensor.*` twin.
pub(super) fn template_rows(exe: &Executable) -> Vec<(String, &'static Declaration)> {
    SENSOR_FIELDS
        .iter()
        .filter_map(|field| exe.declaration(field))
        .map(|d| (format!("vehicles.<name>.{}", d.name), d))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::super::testing::{err, run};
    use super::*;
    use crate::ros::params::PROBMAP_NODE;

    #[test]
    fn no_vehicles_by_default_and_no_per_vehicle_parameters() {
        let p = run(&[]).unwrap();
        assert!(p.vehicles.is_empty());
        assert_eq!(p.scan_reorder_window, 0.1);
        assert!(!p
            .ros_parameters()
            .iter()
            .any(|q| q.name.starts_with("vehicles.")));
    }

    /// Each vehicle takes `sensor.*` unless it has its own value; the per-vehicle parameters
    /// are declared with the values the node runs with.
    #[test]
    fn a_vehicle_overrides_the_sensor_field_by_field() {
        let p = run(&[
            "--ros-args",
            "-p",
            "vehicles:=[a, b]",
            "-p",
            "sensor.range:=12.0",
            "-p",
            "vehicles.b.sensor.range:=4",
            "-p",
            "vehicles.b.sensor.detection_probability:=0.5",
        ])
        .unwrap();
        let base = SensorParams {
            range: 12.0,
            ..SensorParams::default()
        };
        assert_eq!(p.vehicles[0].name, "a");
        assert_eq!(p.vehicles[0].sensor, base);
        let b = SensorParams {
            range: 4.0,
            detection_probability: 0.5,
            ..base.clone()
        };
        assert_eq!(p.vehicles[1].sensor, b);
        assert_eq!(p.estimator.sensor, base);
        assert_eq!(
            p.value("vehicles.b.sensor.range"),
            Some(&ParameterValue::Double(4.0))
        );
        assert_eq!(
            p.value("vehicles.a.sensor.range"),
            Some(&ParameterValue::Double(12.0))
        );
        let names: Vec<String> = p.ros_parameters().into_iter().map(|q| q.name).collect();
        assert_eq!(names.len(), PROBMAP_NODE.parameters.len() + 10);
        assert_eq!(
            names.last().unwrap(),
            "vehicles.b.sensor.detection_probability"
        );
        assert_eq!(p.vehicles[1].prefixed("detections"), "b/detections");
    }

    /// A dotted key in a params file sets a vehicle's parameter beside the `vehicles` list.
    #[test]
    fn a_params_file_sets_a_vehicle_by_a_dotted_key() {
        let path = super::super::testing::temp_file(
            "vehicles.yaml",
            "probmap:\n  ros__parameters:\n    vehicles: [uav1, uav2]\n    \
             vehicles.uav2.sensor.angle: 1.0\n",
        );
        let p = run(&["--ros-args", "--params-file", path.to_str().unwrap()]).unwrap();
        assert_eq!(p.vehicles[1].sensor.angle, 1.0);
        assert_eq!(p.vehicles[0].sensor, SensorParams::default());
    }

    #[test]
    fn bad_vehicles_and_per_vehicle_parameters_are_refused_by_name() {
        for (args, needle) in [
            (
                vec!["-p", "vehicles:=[a, a]"],
                "vehicles[1] = \"a\" is named twice",
            ),
            (vec!["-p", "vehicles:=[a, 1b]"], "vehicles[1] = \"1b\""),
            (vec!["-p", "vehicles:=[a/b]"], "ROS name token"),
            (
                vec!["-p", "vehicles:=[a]", "-p", "vehicles.c.sensor.range:=3.0"],
                "vehicles.c.sensor.range: \"c\" is not one of vehicles [a]",
            ),
            (
                vec!["-p", "vehicles.a.sensor.range:=3.0"],
                "\"a\" is not one of vehicles []",
            ),
            (
                vec!["-p", "vehicles:=[a]", "-p", "vehicles.a.sensor.rnage:=3.0"],
                "vehicles.a.sensor.rnage: not a per-vehicle parameter",
            ),
            (
                vec!["-p", "vehicles:=[a]", "-p", "vehicles.a.dt:=3.0"],
                "vehicles.a.dt: not a per-vehicle parameter",
            ),
            (
                vec!["-p", "vehicles:=[a]", "-p", "vehicles.a.sensor.range:=-1.0"],
                "Parameter vehicles.a.sensor.range = -1.0 is outside (0.0, inf)",
            ),
            (
                vec!["-p", "vehicles:=[a]", "-p", "vehicles.a.sensor.angle:=wide"],
                "Parameter vehicles.a.sensor.angle must be a double",
            ),
            (
                vec!["-p", "scan_reorder_window:=-0.1"],
                "scan_reorder_window",
            ),
        ] {
            let mut line = vec!["--ros-args"];
            line.extend(args.iter().copied());
            let e = err(&line);
            assert!(e.contains(needle), "{args:?}: {e}");
        }
    }

    /// `--help` and the README list each per-vehicle parameter once, by its template name.
    #[test]
    fn help_and_the_readme_table_list_the_per_vehicle_parameters() {
        let help = crate::ros::params::help_text();
        assert!(help.contains(
            "vehicles.<name>.sensor.sigma_xy               double (m) = the sensor.sigma_xy \
             value; allowed: (0.0, inf)"
        ));
        let table = crate::ros::params::markdown_table();
        assert!(table.contains(
            "| `vehicles.<name>.sensor.detection_probability` | double | as \
             `sensor.detection_probability` | (0.0, 1.0] | That vehicle's own \
             sensor.detection_probability |"
        ));
        assert_eq!(
            table.matches("vehicles.<name>.").count(),
            SENSOR_FIELDS.len()
        );
    }

    #[test]
    fn per_vehicle_descriptors_are_their_sensor_twins_renamed() {
        let d = descriptor(&PROBMAP_NODE, "vehicles.a.sensor.range").unwrap();
        let twin = PROBMAP_NODE
            .declaration("sensor.range")
            .unwrap()
            .descriptor();
        assert_eq!(d.name, "vehicles.a.sensor.range");
        assert_eq!(d.param_type, twin.param_type);
        assert_eq!(d.additional_constraints, twin.additional_constraints);
        assert!(d.description.starts_with("Vehicle a's own sensor.range"));
        assert!(descriptor(&PROBMAP_NODE, "vehicles.a.dt").is_none());
        assert!(descriptor(&PROBMAP_NODE, "sensor.range").is_none());
    }
}
