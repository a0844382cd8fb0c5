<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS profile for the rclpy / rclcpp SUBSCRIBERS of probmap's large messages.

  Why: probmap_node publishes through RustDDS, which sends a large sample (a 400 x 400 map is
  160 kB, beliefs_raw several MB) as many small RTPS DATA_FRAG submessages. They arrive in a
  burst, and with the Linux default socket receive buffer (net.core.rmem_default, 208-212 kB)
  the kernel drops fragments before Fast DDS reads them: the sample never completes and the
  subscriber sees nothing. A 4 MB receive buffer holds the burst.

  Use: export FASTDDS_DEFAULT_PROFILES_FILE=/path/to/fastdds_large_messages.xml before starting
  the ROS 2 processes (./run.sh does). The participant profile is the default one, so every
  participant of the process takes it without code changes.

  The kernel caps SO_RCVBUF at net.core.rmem_max: raise it to at least 4 MB on the subscribing
  machine (sudo sysctl -w net.core.rmem_max=4194304 net.core.wmem_max=4194304), else the
  buffer silently stays at the cap.

  useBuiltinTransports=false replaces Fast DDS's builtin UDPv4 + shared-memory pair with the
  UDPv4 transport below; RustDDS speaks UDP only, so nothing that could reach probmap is lost.
-->
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>probmap_udpv4_large_buffers</transport_id>
        <type>UDPv4</type>
        <!-- bytes: 4 MB each way -->
        <sendBufferSize>4194304</sendBufferSize>
        <receiveBufferSize>4194304</receiveBufferSize>
      </transport_descriptor>
    </transport_descriptors>

    <participant profile_name="probmap_large_messages" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>probmap_udpv4_large_buffers</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
