"""Fast DDS settings of a graph run: quicker participant discovery on loopback.

With Fast DDS's defaults a participant announces itself 5 times at 100 ms, then every 3 s;
node processes that start a second apart then often find each other only at the next 3 s
announcement (start-up of the graph measured 4.2 s). Announcing 20 times at 100 ms and then
every 250 ms brought it to 1.6-1.8 s. The profile changes discovery timing only; the
loopback-only range (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) is still applied by the RMW.
"""

from __future__ import annotations

from pathlib import Path

PROFILE = """<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="traction_graph" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <leaseDuration><sec>20</sec></leaseDuration>
          <leaseAnnouncement><sec>0</sec><nanosec>250000000</nanosec></leaseAnnouncement>
          <initialAnnouncements>
            <count>20</count>
            <period><sec>0</sec><nanosec>100000000</nanosec></period>
          </initialAnnouncements>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
"""
PROFILE_VARIABLES = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")


def write_profile(directory: Path) -> Path:
    """Write the profile into ``directory``; returns its path."""
    path = directory / "fastdds.xml"
    path.write_text(PROFILE, encoding="utf-8")
    return path
