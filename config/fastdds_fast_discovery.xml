<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast initial announcements so that fresh processes find each other in well under a second
     (the default can take about 3.5 s). Point FASTRTPS_DEFAULT_PROFILES_FILE at this file. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="fast_discovery" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <initialAnnouncements>
            <count>30</count>
            <period><nanosec>100000000</nanosec></period>
          </initialAnnouncements>
          <leaseAnnouncement><sec>1</sec></leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
