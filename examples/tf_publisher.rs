//! A TF broadcaster driven line by line: tf2_msgs/TFMessage on `/tf` and `/tf_static` from
//! ros2-client, as tf2_ros's broadcasters publish them, for tests and trials of
//! `pose_source: tf` (the Python wheels the tests install have no tf2_msgs, so rclpy cannot).
//!
//! `cargo run --release --example tf_publisher` (the DDS domain and discovery range from the
//! environment, as the node takes them), then one command per line on stdin:
//! - `tf NS PARENT CHILD X Y YAW [PARENT CHILD X Y YAW ...]`: one `/tf` message, every transform
//!   stamped NS (ns of ROS time), the child's pose in the parent (m, m, rad about z);
//! - `static NS PARENT CHILD X Y YAW`: adds the transform to the static ones and publishes them
//!   all in one `/tf_static` message, as tf2_ros's StaticTransformBroadcaster does (a late
//!   subscriber gets the latest message, which holds every static transform);
//! - `quit` (or the end of stdin).
//!
//! Each command is answered on stdout by `sent TOPIC HEX`, HEX the CDR bytes published
//! (encapsulation header first), or `error WHY`.
//!
//! QoS as tf2_ros: `/tf` reliable, volatile, keep-last 100; `/tf_static` reliable, transient
//! local, keep-last 1.

use std::io::{self, BufRead, Write};

use probmap::ros::msg::{
    to_cdr, Header, Quaternion, RosMessage, TFMessage, Time, Transform, TransformStamped, Vector3,
};
use probmap::ros::node::{context_from_env, create_node};
use ros2_client::qos::{Durability, History, QosProfile, WhenFull};
use ros2_client::{Name, Node, Publisher};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let context = context_from_env()?;
    let mut node = create_node(&context, "/", "tf_publisher", false)?;
    let dynamic = publisher(&mut node, "/tf", Durability::Volatile, 100)?;
    let latched = publisher(&mut node, "/tf_static", Durability::TransientLocal, 1)?;
    let mut statics: Vec<TransformStamped> = Vec::new();
    let mut out = io::stdout().lock();
    for line in io::stdin().lock().lines() {
        let line = line?;
        let words: Vec<&str> = line.split_whitespace().collect();
        let reply = match words.as_slice() {
            [] => continue,
            ["quit"] => break,
            ["tf", ns, rest @ ..] => transforms(ns, rest)
                .and_then(|transforms| send(&dynamic, "/tf", TFMessage { transforms })),
            ["static", ns, rest @ ..] if rest.len() == 5 => {
                transforms(ns, rest).and_then(|added| {
                    statics.extend(added);
                    let transforms = statics.clone();
                    send(&latched, "/tf_static", TFMessage { transforms })
                })
            }
            _ => Err(format!("unknown command {line:?}")),
        };
        writeln!(out, "{}", reply.unwrap_or_else(|e| format!("error {e}")))?;
        out.flush()?;
    }
    Ok(())
}

/// A publisher of TFMessage on `topic`, reliable, with `durability` and keep-last `depth`.
fn publisher(
    node: &mut Node,
    topic: &str,
    durability: Durability,
    depth: usize,
) -> Result<Publisher<TFMessage>, Box<dyn std::error::Error>> {
    let qos = QosProfile::publisher_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .durability(durability)
        .history(History::KeepLast { depth });
    let name = Name::parse(topic).map_err(|e| format!("{topic}: {e}"))?;
    let topic = node.create_topic(&name, TFMessage::type_name(), &qos)?;
    Ok(node.create_publisher(&topic, Some(qos))?)
}

/// `PARENT CHILD X Y YAW` groups, each stamped `ns`.
fn transforms(ns: &str, groups: &[&str]) -> Result<Vec<TransformStamped>, String> {
    let stamp = ns
        .parse::<i64>()
        .map_err(|e| format!("stamp {ns:?}: {e}"))?;
    if groups.is_empty() || !groups.len().is_multiple_of(5) {
        return Err("want PARENT CHILD X Y YAW groups".into());
    }
    groups
        .chunks(5)
        .map(|g| {
            let number = |s: &str| s.parse::<f64>().map_err(|e| format!("{s:?}: {e}"));
            let (x, y, yaw) = (number(g[2])?, number(g[3])?, number(g[4])?);
            Ok(TransformStamped {
                header: Header {
                    stamp: Time::from_nanos(stamp),
                    frame_id: g[0].to_string(),
                },
                child_frame_id: g[1].to_string(),
                transform: Transform {
                    translation: Vector3 { x, y, z: 0.0 },
                    rotation: Quaternion {
                        x: 0.0,
                        y: 0.0,
                        z: (yaw / 2.0).sin(),
                        w: (yaw / 2.0).cos(),
                    },
                },
            })
        })
        .collect()
}

/// Publishes `msg`; the reply line with its CDR bytes.
fn send(publisher: &Publisher<TFMessage>, topic: &str, msg: TFMessage) -> Result<String, String> {
    let bytes = to_cdr(&msg).map_err(|e| e.to_string())?;
    publisher
        .publish(msg)
        .map_err(|e| format!("publishing on {topic}: {e:?}"))?;
    let hex: String = bytes.iter().map(|b| format!("{b:02x}")).collect();
    Ok(format!("sent {topic} {hex}"))
}
