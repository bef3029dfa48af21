<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile of pistontribo_ros (used by default by `pistontribo run`, which sets
  FASTRTPS_DEFAULT_PROFILES_FILE / FASTDDS_DEFAULT_PROFILES_FILE and
  RMW_IMPLEMENTATION=rmw_fastrtps_cpp for its child processes unless the user set them).

  Why: with the default transports Fast DDS drops large back-to-back messages between
  processes (measured: 146-162 of 200 reliable 1.3 MB Image messages delivered).  A
  shared-memory transport whose segment holds many paper-mesh (1800 x 180) arrays delivers
  all of them (test/test_nodes_shm.py sends 200 1.3 MB images back to back, in bursts of
  half the fields' KEEP_LAST depth, and expects 200; a single burst longer than that depth
  can lose samples with any transport: on 2026-12-16 one burst of 200 gave 178-200 with this
  profile and 200 with the default transports).

  Sizing: one 1800 x 180 32FC1 image is 1.30 MB, a full-precision float64 field 2.59 MB;
  each lubrication node publishes 3 fields per crank step.  The 64 MiB segment holds ~50
  images in flight (>> 3 x 1.3 MB); the port queue holds 512 descriptors.
  UDPv4 stays for discovery and for peers on other hosts; it is bound to loopback here
  (the suite never sends traffic off the machine with this profile; remove the whitelist
  to run the two sides on two machines).  The participant lease is short (4 s) so a node
  that dies (kill -9) leaves the ROS graph within seconds and the dynamics node reports it.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>pistontribo_shm</transport_id>
        <type>SHM</type>
        <segment_size>67108864</segment_size>
        <port_queue_capacity>512</port_queue_capacity>
        <maxMessageSize>67108864</maxMessageSize>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>pistontribo_udp_loopback</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList>
          <address>127.0.0.1</address>
        </interfaceWhiteList>
      </transport_descriptor>
    </transport_descriptors>

    <participant profile_name="pistontribo_participant" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>pistontribo_shm</transport_id>
          <transport_id>pistontribo_udp_loopback</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
        <builtin>
          <discovery_config>
            <leaseDuration>
              <sec>4</sec>
            </leaseDuration>
            <leaseAnnouncement>
              <sec>1</sec>
            </leaseAnnouncement>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>
  </profiles>
</dds>
