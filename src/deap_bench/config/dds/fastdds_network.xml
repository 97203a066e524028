<?xml version="1.0" encoding="UTF-8" ?>
<!--
  deap-bench's Fast DDS profile for a bench spread over two or more hosts
  (for example the drivers on the bench PC, the controller and the recorder
  on another): UDP on every interface, shared memory off as in
  fastdds_localhost.xml (the same 0.33 s stall would hit processes on one
  host), discovery by multicast on the subnet and, when ROS_STATIC_PEERS
  names the other hosts, by unicast to them too.

  Selected with DEAP_DDS=network (scripts/env.sh, deap_bench.processes),
  which also sets ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET. Every host of the
  bench must use the same ROS_DOMAIN_ID and this profile.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>deap_udp_network</transport_id>
      <type>UDPv4</type>
      <maxInitialPeersRange>32</maxInitialPeersRange>
      <!-- 4 MiB socket buffers (the kernel caps them at net.core.rmem_max/wmem_max):
           with the OS's 208 KiB a receive thread that waits some 100 ms for a CPU
           overflows its socket and a datagram is dropped (docs/dds.md) -->
      <sendBufferSize>4194304</sendBufferSize>
      <receiveBufferSize>4194304</receiveBufferSize>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="deap_bench_network" is_default_profile="true">
    <rtps>
      <useBuiltinTransports>false</useBuiltinTransports>
      <userTransports>
        <transport_id>deap_udp_network</transport_id>
      </userTransports>
      <builtin>
        <discovery_config>
          <!-- a participant that joins late (a ros2 command, the daemon) learns of the
               running ones at their next announcement: every 1 s, not Fast DDS's 3 s -->
          <leaseAnnouncement><sec>1</sec></leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
