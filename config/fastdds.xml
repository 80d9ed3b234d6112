<?xml version="1.0" encoding="UTF-8"?>
<!--
  The Fast DDS profile of the nodes that scripts/run_loop.sh starts to respawn (it
  exports FASTRTPS_DEFAULT_PROFILES_FILE with this file unless that variable is set
  already: a profile of your own is kept, and then these settings are not applied).

  What it changes from Fast DDS's defaults, and why: a node that comes back after a
  crash (run_loop.sh respawn, or a hardware driver restarted by hand) is found by the
  other nodes, and its inputs reach it, within about a second instead of several.

  - leaseAnnouncement 0.2 s (default 3 s): how often each process announces itself.
    A restarted node was found only at the others' next announcement: 2.8 s after its
    configure in every measured restart, 0.1-0.5 s with this.
  - heartbeatPeriod 0.1 s (default 3 s) of every reliable writer: once matched, a new
    reader got its first message only at the writer's next heartbeat, 1.2-3.5 s later.
  - leaseDuration 10 s (default 20 s): a killed process is dropped by the others after
    at most 10 s.

  The loop's messages, QoS and topics are not affected; the extra traffic is a few
  small discovery and heartbeat packets a second per process and writer. At 1 kHz
  that costs deadline misses, so run_loop gives this file only with respawn.
  Measured in docs/notes/respawn-discovery-2026-12.md; docs/nodes.md, "Respawn".
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="ndsmc_participant" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <leaseDuration><sec>10</sec><nanosec>0</nanosec></leaseDuration>
          <leaseAnnouncement><sec>0</sec><nanosec>200000000</nanosec></leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
  <data_writer profile_name="ndsmc_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>100000000</nanosec></heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
