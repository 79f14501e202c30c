<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile of the demo and the tests: the sockets Fast DDS listens on are bound to the
  loopback interface only.  Selected with FASTRTPS_DEFAULT_PROFILES_FILE (the variable Fast DDS
  2.14, ROS 2 Jazzy, reads) or FASTDDS_DEFAULT_PROFILES_FILE (Fast DDS 3); the Makefile, the
  tests and modal_jump.cli.demo_system set both.  Meant for ROS_AUTOMATIC_DISCOVERY_RANGE=
  LOCALHOST, which every process here runs with.

  The LOCALHOST range only limits whom discovery talks to (initial peer 127.0.0.1, no
  multicast); Fast DDS still binds its UDP sockets to 0.0.0.0 and to every interface address.
  For that range rmw_fastrtps appends its own shared-memory and UDPv4 transports to the ones
  named here.  The UDPv4 transport below comes first, so it takes the participant's ports on
  127.0.0.1; rmw's UDPv4 transport cannot bind them any more and keeps only its send sockets
  (README, "DDS on this machine").  Shared memory, the data path between processes on this
  machine, is rmw's transport: a second one here would carry every message twice.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>modal_jump_udp_loopback</transport_id>
      <type>UDPv4</type>
      <!-- participants on this machine discovered through 127.0.0.1 (rmw's LOCALHOST value) -->
      <maxInitialPeersRange>32</maxInitialPeersRange>
      <interfaceWhiteList>
        <address>127.0.0.1</address>
      </interfaceWhiteList>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="modal_jump_localhost" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>modal_jump_udp_loopback</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
  <!-- With RMW_FASTRTPS_USE_QOS_FROM_XML=1 (set next to this file's variable) rmw_fastrtps takes
       the history memory policy and the publication mode from here; every other QoS still
       comes from the code.  Readers allocate each sample's payload when it arrives and free it
       when taken (DYNAMIC): a flood of large messages leaves no queue slots grown to its size.
       Writers keep rmw's own choices (preallocated with realloc, synchronous), and data
       sharing stays off as rmw sets it: with it a KEEP_LAST writer overwrites samples in the
       shared pool that a slow reliable reader has not taken yet. -->
  <data_reader profile_name="modal_jump_reader" is_default_profile="true">
    <qos>
      <data_sharing>
        <kind>OFF</kind>
      </data_sharing>
    </qos>
    <historyMemoryPolicy>DYNAMIC</historyMemoryPolicy>
  </data_reader>
  <data_writer profile_name="modal_jump_writer" is_default_profile="true">
    <qos>
      <publishMode>
        <kind>SYNCHRONOUS</kind>
      </publishMode>
      <data_sharing>
        <kind>OFF</kind>
      </data_sharing>
    </qos>
    <!-- A reliable writer asks its readers for acknowledgements every heartbeatPeriod (3 s by
         default); a stopping node waits for them before it destroys its writers
         (modal_jump.nodes.startup.flush_publishers, 0.25 s budget), so the last samples reach
         a recorder that is still catching up. -->
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>50000000</nanosec>
      </heartbeatPeriod>
    </times>
    <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
  </data_writer>
</profiles>
