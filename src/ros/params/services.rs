//! The six `rcl_interfaces` parameter services of the node, served from the parameters it
//! started with, so that `ros2 param list/get/describe` (and rclpy's `AsyncParameterClient`)
//! see them.
//!
//! Why not ros2-client's own services (`NodeOptions::start_parameter_services`): they answer
//! list and get correctly, but `describe_parameters` replies a generic descriptor for every name
//! (`read_only: false`, no range, description "(description missing, not implemented)"), and a
//! remote `set_parameters` of `use_sim_time` bypasses every validator and replies success although
//! nothing changes. Here every descriptor is the declaration's (type, unit, range, read-only),
//! and every set is refused with a reason: the node reads its parameters once, at start.

use std::sync::Arc;

use ros2_client::parameters::{raw, Parameter, ParameterValue};
use ros2_client::qos::{History, QosProfile, WhenFull};
use ros2_client::rcl_interfaces::{
    DescribeParametersRequest, DescribeParametersResponse, GetParameterTypesRequest,
    GetParameterTypesResponse, GetParametersRequest, GetParametersResponse, ListParametersRequest,
    ListParametersResponse, ListParametersResult, SetParametersAtomicallyResponse,
    SetParametersRequest, SetParametersResponse,
};
use ros2_client::{Name, Node, Server, ServiceMapping, ServiceTypeName};

use crate::ros::params::{vehicles, Executable, NodeParams, PROBMAP_NODE};

/// An executable's parameters as the services report them: names in declaration order.
#[derive(Debug, Clone)]
pub struct ParameterTable {
    values: Vec<Parameter>,
    exe: &'static Executable,
}

impl ParameterTable {
    /// The table of `node`'s parameters.
    pub fn new(node: &NodeParams) -> Self {
        Self::of(&PROBMAP_NODE, node.ros_parameters())
    }

    /// The table of `values`, the parameters `exe` declares, described as it declares them.
    pub fn of(exe: &'static Executable, values: Vec<Parameter>) -> Self {
        ParameterTable { values, exe }
    }

    fn value(&self, name: &str) -> ParameterValue {
        self.values
            .iter()
            .find(|p| p.name == name)
            .map_or(ParameterValue::NotSet, |p| p.value.clone())
    }

    /// `get_parameters`: the values of `names`, NOT_SET for an unknown name (as rclcpp).
    pub fn get(&self, names: &[String]) -> Vec<raw::ParameterValue> {
        names.iter().map(|n| self.value(n).into()).collect()
    }

    /// `get_parameter_types`: the `ParameterType` codes of `names`, 0 (NOT_SET) when unknown.
    pub fn types(&self, names: &[String]) -> Vec<u8> {
        names
            .iter()
            .map(|n| ParameterValue::to_parameter_type_raw(&self.value(n)))
            .collect()
    }

    /// `list_parameters` with rclcpp's semantics: with no prefixes, every name with fewer than
    /// `depth` dots (0 = any); otherwise the names equal to a prefix or under `prefix.` with fewer
    /// than `depth` dots after the prefix. `prefixes` of the result are the distinct namespaces
    /// (up to the last dot) of the names listed.
    pub fn list(&self, prefixes: &[String], depth: u64) -> ListParametersResult {
        let within = |s: &str| depth == 0 || (s.matches('.').count() as u64) < depth;
        let mut result = ListParametersResult {
            names: Vec::new(),
            prefixes: Vec::new(),
        };
        for name in self.values.iter().map(|p| p.name.as_str()) {
            let listed = (prefixes.is_empty() && within(name))
                || prefixes.iter().any(|prefix| {
                    name == prefix
                        || name
                            .strip_prefix(prefix.as_str())
                            .is_some_and(|rest| rest.starts_with('.') && within(rest))
                });
            if listed {
                result.names.push(name.to_string());
                if let Some((namespace, _)) = name.rsplit_once('.') {
                    if !result.prefixes.iter().any(|p| p == namespace) {
                        result.prefixes.push(namespace.to_string());
                    }
                }
            }
        }
        result
    }

    /// `describe_parameters`: the declared descriptors (a per-vehicle parameter's is its
    /// `sensor.*` twin's, renamed); an unknown name gets type NOT_SET.
    pub fn describe(&self, names: &[String]) -> Vec<raw::ParameterDescriptor> {
        let mut all = self.exe.descriptors();
        names
            .iter()
            .map(|name| match all.iter().position(|d| &d.name == name) {
                Some(i) => all.swap_remove(i).into(),
                None => self
                    .values
                    .iter()
                    .any(|p| &p.name == name)
                    .then(|| vehicles::descriptor(self.exe, name))
                    .flatten()
                    .unwrap_or_else(|| ros2_client::parameters::ParameterDescriptor::unknown(name))
                    .into(),
            })
            .collect()
    }

    /// Why setting `name` is refused: every parameter is read-only once the node runs.
    pub fn refuse_set(&self, name: &str) -> raw::SetParametersResult {
        let reason = if self.values.iter().any(|p| p.name == name) {
            format!(
                "Parameter {name} is read-only: the node reads its parameters at start; \
                 restart it with -p {name}:=VALUE"
            )
        } else {
            format!("Parameter {name} is not declared")
        };
        raw::SetParametersResult {
            successful: false,
            reason,
        }
    }
}

/// The six servers.
pub struct ParameterServices {
    get: Server<GetParametersRequest, GetParametersResponse>,
    types: Server<GetParameterTypesRequest, GetParameterTypesResponse>,
    list: Server<ListParametersRequest, ListParametersResponse>,
    describe: Server<DescribeParametersRequest, DescribeParametersResponse>,
    set: Server<SetParametersRequest, SetParametersResponse>,
    set_atomically: Server<SetParametersRequest, SetParametersAtomicallyResponse>,
}

/// ROS's default service QoS: reliable, volatile, keep-last 10.
fn service_qos() -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .history(History::KeepLast { depth: 10 })
}

impl ParameterServices {
    /// Creates the services `<node>/get_parameters`, ... on `node`. Fast DDS (rmw_fastrtps)
    /// uses the "enhanced" request-reply mapping.
    pub fn new(node: &mut Node) -> Result<Self, ros2_client::CreateError> {
        let fqn = node.fully_qualified_name();
        let name = |service: &str| {
            Name::new(&fqn, service).expect("a node name followed by a service name is a name")
        };
        let ty = |t: &str| ServiceTypeName::new("rcl_interfaces", t);
        let q = service_qos;
        let m = ServiceMapping::Enhanced;
        Ok(ParameterServices {
            get: node.create_server(m, &name("get_parameters"), &ty("GetParameters"), q(), q())?,
            types: node.create_server(
                m,
                &name("get_parameter_types"),
                &ty("GetParameterTypes"),
                q(),
                q(),
            )?,
            list: node.create_server(
                m,
                &name("list_parameters"),
                &ty("ListParameters"),
                q(),
                q(),
            )?,
            describe: node.create_server(
                m,
                &name("describe_parameters"),
                &ty("DescribeParameters"),
                q(),
                q(),
            )?,
            set: node.create_server(m, &name("set_parameters"), &ty("SetParameters"), q(), q())?,
            set_atomically: node.create_server(
                m,
                &name("set_parameters_atomically"),
                &ty("SetParametersAtomically"),
                q(),
                q(),
            )?,
        })
    }

    /// Answers requests until the task is dropped. Unreadable requests and failed responses are
    /// skipped: a client times out, the node goes on.
    pub async fn serve(self, table: Arc<ParameterTable>) {
        let t = &table;
        loop {
            tokio::select! {
                Ok((id, req)) = self.get.async_receive_request() => {
                    let _ = self.get.async_send_response(
                        id, GetParametersResponse { values: t.get(&req.names) }).await;
                }
                Ok((id, req)) = self.types.async_receive_request() => {
                    let _ = self.types.async_send_response(
                        id, GetParameterTypesResponse { values: t.types(&req.names) }).await;
                }
                Ok((id, req)) = self.list.async_receive_request() => {
                    let _ = self.list.async_send_response(
                        id, ListParametersResponse { result: t.list(&req.prefixes, req.depth) }).await;
                }
                Ok((id, req)) = self.describe.async_receive_request() => {
                    let _ = self.describe.async_send_response(
                        id, DescribeParametersResponse { values: t.describe(&req.names) }).await;
                }
                Ok((id, req)) = self.set.async_receive_request() => {
                    let results = req.parameter.iter().map(|p| t.refuse_set(&p.name)).collect();
                    let _ = self.set.async_send_response(id, SetParametersResponse { results }).await;
                }
                Ok((id, req)) = self.set_atomically.async_receive_request() => {
                    let first = req.parameter.first().map_or("", |p| p.name.as_str());
                    let result = t.refuse_set(first);
                    let _ = self.set_atomically.async_send_response(
                        id, SetParametersAtomicallyResponse { result }).await;
                }
                // Every branch failed to read this round: try again.
                else => {}
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table() -> ParameterTable {
        ParameterTable::new(&NodeParams::defaults())
    }

    #[test]
    fn lists_like_rclcpp() {
        let t = table();
        let all = t.list(&[], 0);
        assert!(all.names.iter().any(|n| n == "field.length"));
        assert!(all.names.iter().any(|n| n == "use_sim_time"));
        assert!(all.prefixes.iter().any(|p| p == "sensor"));
        // depth 1: names without a dot only.
        let top = t.list(&[], 1);
        assert!(top.names.iter().all(|n| !n.contains('.')));
        assert!(top.names.iter().any(|n| n == "dt"));
        // A prefix lists what is under it; rclcpp counts the dot after the prefix in depth.
        let mut field = t.list(&["field".to_string()], 0).names;
        field.sort();
        assert_eq!(
            field,
            [
                "field.length",
                "field.origin_x",
                "field.origin_y",
                "field.width"
            ]
        );
        assert!(t.list(&["field".to_string()], 1).names.is_empty());
        assert_eq!(t.list(&["field".to_string()], 2).names.len(), 4);
        assert!(t.list(&["fie".to_string()], 0).names.is_empty());
    }

    #[test]
    fn gets_values_and_types_with_not_set_for_unknown_names() {
        let t = table();
        let names = vec!["dt".to_string(), "frame_id".to_string(), "nope".to_string()];
        let v = t.get(&names);
        assert_eq!(v[0].ptype, raw::ParameterType::DOUBLE);
        assert_eq!(v[0].double_value, 0.5);
        assert_eq!(v[1].string_value, "map");
        assert_eq!(v[2].ptype, raw::ParameterType::NOT_SET);
        assert_eq!(
            t.types(&names),
            [raw::ParameterType::DOUBLE, raw::ParameterType::STRING, 0]
        );
    }

    #[test]
    fn describes_declared_parameters_read_only_and_refuses_every_set() {
        let t = table();
        let d = t.describe(&["dt".to_string(), "nope".to_string()]);
        assert_eq!(d[0].name, "dt");
        assert_eq!(d[0].r#type, raw::ParameterType::DOUBLE);
        assert!(d[0].read_only);
        assert_eq!(d[1].r#type, raw::ParameterType::NOT_SET);
        let r = t.refuse_set("dt");
        assert!(!r.successful && r.reason.contains("dt") && r.reason.contains("read-only"));
        let r = t.refuse_set("use_sim_time");
        assert!(!r.successful);
        assert!(t.refuse_set("nope").reason.contains("not declared"));
    }

    /// A vehicle's own parameters are listed, got and described as its `sensor.*` twin; those
    /// of a vehicle the node does not have are unknown.
    #[test]
    fn serves_the_per_vehicle_parameters_of_the_vehicles_it_has() {
        let args = [
            "--ros-args",
            "-p",
            "vehicles:=[a]",
            "-p",
            "vehicles.a.sensor.range:=3.0",
        ];
        let p = match NodeParams::from_args(args).unwrap() {
            crate::ros::params::Invocation::Run(p) => *p,
            other => panic!("{other:?}"),
        };
        let t = ParameterTable::new(&p);
        let names = vec![
            "vehicles.a.sensor.range".to_string(),
            "vehicles.b.sensor.range".into(),
        ];
        let d = t.describe(&names);
        assert_eq!(d[0].r#type, raw::ParameterType::DOUBLE);
        assert!(d[0].read_only && d[0].description.contains("sensor.range"));
        assert_eq!(d[1].r#type, raw::ParameterType::NOT_SET);
        assert_eq!(t.get(&names)[0].double_value, 3.0);
        let listed = t.list(&["vehicles.a".to_string()], 0).names;
        assert_eq!(listed.len(), 5);
        assert!(listed.contains(&"vehicles.a.sensor.angle".to_string()));
    }

    #[test]
    fn serves_list_values_with_their_array_types() {
        let t = ParameterTable {
            values: vec![
                Parameter {
                    name: "h".into(),
                    value: ParameterValue::DoubleArray(vec![0.5, 1.0]),
                },
                Parameter {
                    name: "v".into(),
                    value: ParameterValue::StringArray(vec!["a".into()]),
                },
            ],
            exe: &PROBMAP_NODE,
        };
        let names = vec!["h".to_string(), "v".to_string()];
        let v = t.get(&names);
        assert_eq!(v[0].ptype, raw::ParameterType::DOUBLE_ARRAY);
        assert_eq!(v[0].double_array, [0.5, 1.0]);
        assert_eq!(v[1].ptype, raw::ParameterType::STRING_ARRAY);
        assert_eq!(v[1].string_array, ["a"]);
        assert_eq!(
            t.types(&names),
            [
                raw::ParameterType::DOUBLE_ARRAY,
                raw::ParameterType::STRING_ARRAY
            ]
        );
    }
}
