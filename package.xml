<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<!--
  probmap as a ROS 2 package. build_type ament_cargo: colcon with the colcon-cargo and
  colcon-ros-cargo plugins (and cargo-ament-build) builds it with cargo and installs the same
  ament prefix `./run.sh install PREFIX` lays out without colcon:
    lib/probmap/probmap_node, share/probmap/package.xml, share/probmap/config/,
    share/ament_index/resource_index/packages/probmap
  which is all `ros2 run probmap probmap_node` needs. The node speaks DDS itself (ros2-client on
  RustDDS) and carries its own message structs, so it has no build or run dependency on a ROS
  package: the message packages are needed only by the tools that talk to it.
-->
<package format="3">
  <name>probmap</name>
  <version>0.1.0</version>
  <description>
    Probability map of an environment with moving, indistinguishable obstacles (Jun and
    D'Andrea): a Bayesian grid filter with data association, as a ROS 2 node publishing
    nav_msgs/OccupancyGrid maps, per-obstacle beliefs, association diagnostics and markers.
  </description>
  <maintainer email="maintainers@users.noreply.probmap.example">probmap maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- Only for the tools a user points at the node; probmap_node itself needs none of them. -->
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_cargo</build_type>
  </export>
</package>
