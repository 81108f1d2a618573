<?xml version="1.0"?>
<!--
  Private MAVLink dialect of fisher-guidance (design.md section 4).
  Message ids from 53000 lie outside every range allocated in the MAVLink registry.
  Generated into a per-user cache by companion.mavlink.dialect at first use; never committed.
-->
<mavlink>
  <include>ardupilotmega.xml</include>
  <version>3</version>
  <dialect>53</dialect>
  <messages>
    <message id="53000" name="RADAR_TARGET_MEASUREMENT">
      <description>Range/bearing measurement of a ground target by the onboard radar (paper eqs. 4-6).</description>
      <field type="uint64_t" name="time_usec" units="us">Measurement time on the autopilot's clock (time since boot).</field>
      <field type="uint16_t" name="target_id">Radar track id of the target.</field>
      <field type="float" name="range" units="m">Range from the UAV to the target: the slant range as a radar measures it, or the horizontal range when flags bit 1 is set.</field>
      <field type="float" name="bearing" units="rad">Bearing of the target from the UAV, clockwise from true north, in (-pi, pi].</field>
      <field type="float" name="range_std" units="m">Range standard deviation; 0 = unknown (use the configured radar model).</field>
      <field type="float" name="bearing_std" units="rad">Bearing standard deviation; 0 = unknown (use the configured radar model).</field>
      <field type="uint8_t" name="flags">Bit 0: measurement valid. Bit 1: range is horizontal (planar, the paper's model); clear: slant range.</field>
    </message>
    <message id="53001" name="NO_FLY_ZONE">
      <description>A no-fly zone and the danger zone around it, as seen by the obstacle sensor; circle or ellipse, static or moving.</description>
      <field type="uint64_t" name="time_usec" units="us">Observation time on the autopilot's clock (time since boot).</field>
      <field type="uint16_t" name="zone_id">Zone id, stable across reports.</field>
      <field type="int32_t" name="lat" units="degE7">Latitude of the zone centre (WGS84).</field>
      <field type="int32_t" name="lon" units="degE7">Longitude of the zone centre (WGS84).</field>
      <field type="float" name="radius_nofly" units="m">No-fly radius (semi-major axis for an ellipse).</field>
      <field type="float" name="radius_danger" units="m">Danger radius (semi-major axis for an ellipse).</field>
      <field type="float" name="vel_north" units="m/s">Centre velocity north; 0 for a static zone.</field>
      <field type="float" name="vel_east" units="m/s">Centre velocity east; 0 for a static zone.</field>
      <field type="uint8_t" name="flags">Bit 0: zone active.</field>
      <extensions/>
      <field type="float" name="minor_ratio">Semi-minor / semi-major axis ratio; 0 or 1 = circle.</field>
      <field type="float" name="orientation" units="rad">Major axis direction, clockwise from north (ellipses only).</field>
    </message>
  </messages>
</mavlink>
