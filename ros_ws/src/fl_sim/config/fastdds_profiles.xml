<?xml version="1.0" encoding="UTF-8" ?>
<!--
  The Fast DDS profile the graph runs with (FASTRTPS_DEFAULT_PROFILES_FILE; scripts/env.sh and
  fl_graph set it where it is unset). One change from Fast DDS 2.14's defaults:

  leaseAnnouncement 0.5 s (default 3 s): a participant that misses another's first announcements
  (it started later, or before the other existed) meets it at the other's next periodic one. At
  3 s a node waited up to 3 s for /robot_description (3 of 8 graph starts) and a new probe up to
  3.1 s to see a running plant; at 0.5 s at most 0.67 s (8 probes). The cost is one small
  datagram per peer port every 0.5 s per participant. fl_sim.discovery.ANNOUNCEMENT_PERIOD
  states the same period (a test compares them).
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="fl_participant" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <leaseAnnouncement>
            <sec>0</sec>
            <nanosec>500000000</nanosec>
          </leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
