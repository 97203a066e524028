<?xml version="1.0" encoding="UTF-8" ?>
<!--
  deap-bench's Fast DDS profile: every participant on this machine only, over
  UDP on the loopback interface, with Fast DDS's shared-memory transport off.

  Why: with shared memory on, a 1 kHz publisher's publish() blocks for about
  0.33 s one participant-announcement period after another process joins
  (Fast DDS 2.14: the metatraffic thread holds the writer's lock while
  SharedMemGlobal::open_port_internal waits on a named mutex). Over UDP on
  loopback the stall is gone at the same CPU cost (docs/dds.md).

  Used with ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT, so that
  rmw_fastrtps applies this profile as it is (LOCALHOST makes rmw_fastrtps
  add its own shared-memory transport, whatever this file says).
  scripts/env.sh and every process the project starts set both, unless the
  user has set FASTRTPS_DEFAULT_PROFILES_FILE already.

  Discovery: unicast only (no multicast is sent or listened to), to the
  well-known ports of up to 32 participants per domain on 127.0.0.1; every
  participant announces itself every 1 s (docs/dds.md: a ros2 command
  started after the nodes sees them within about 1.2 s instead of 3.3 s).
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>deap_udp_loopback</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList>
        <address>127.0.0.1</address>
      </interfaceWhiteList>
      <maxInitialPeersRange>32</maxInitialPeersRange>
      <!-- 4 MiB socket buffers (the kernel caps them at net.core.rmem_max/wmem_max):
           with the OS's 208 KiB a receive thread that waits some 100 ms for a CPU
           overflows its socket and a datagram is dropped (docs/dds.md) -->
      <sendBufferSize>4194304</sendBufferSize>
      <receiveBufferSize>4194304</receiveBufferSize>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="deap_bench_localhost" is_default_profile="true">
    <rtps>
      <useBuiltinTransports>false</useBuiltinTransports>
      <userTransports>
        <transport_id>deap_udp_loopback</transport_id>
      </userTransports>
      <builtin>
        <discovery_config>
          <!-- a participant that joins late (a ros2 command, the daemon) learns of the
               running ones at their next announcement: every 1 s, not Fast DDS's 3 s -->
          <leaseAnnouncement><sec>1</sec></leaseAnnouncement>
        </discovery_config>
        <metatrafficUnicastLocatorList>
          <locator>
            <udpv4>
              <address>127.0.0.1</address>
            </udpv4>
          </locator>
        </metatrafficUnicastLocatorList>
        <initialPeersList>
          <locator>
            <udpv4>
              <address>127.0.0.1</address>
            </udpv4>
          </locator>
        </initialPeersList>
      </builtin>
    </rtps>
  </participant>
</profiles>
