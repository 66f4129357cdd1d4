<?xml version="1.0"?>
<mavlink>
  <!-- uvms dialect: the messages of the uvms gateway (underwater vehicle-manipulator systems).  -->
  <!-- Message ids 61000 - 61002: unused by common.xml and by every dialect shipped with        -->
  <!-- pymavlink 2.4.50 (checked by tests/test_gateway_mavlink.py). Generated at run time by    -->
  <!-- gateway/mavlink.py with pymavlink's mavgen; the generated code is not committed.         -->
  <!-- Units: SI, angles in rad. Arrays hold up to 8 joints / 6 task axes; entries past `count` -->
  <!-- are unused and sent as NaN.                                                              -->
  <include>common.xml</include>
  <enums>
    <enum name="UVMS_JOINT_COMMAND_MODE">
      <description>What JOINT_COMMAND.value means. 0 is not a mode: a zeroed message commands nothing.</description>
      <entry value="1" name="UVMS_JOINT_COMMAND_MODE_POSITION">
        <description>Joint positions (rad for revolute joints, m for prismatic joints).</description>
      </entry>
      <entry value="2" name="UVMS_JOINT_COMMAND_MODE_VELOCITY">
        <description>Joint velocities (rad/s or m/s).</description>
      </entry>
      <entry value="3" name="UVMS_JOINT_COMMAND_MODE_TORQUE">
        <description>Joint torques (N m) or forces (N).</description>
      </entry>
    </enum>
    <enum name="UVMS_CONTROLLER_TYPE">
      <description>The control law running in the controller FMU (uvms_fmu.controllers names in brackets).</description>
      <entry value="0" name="UVMS_CONTROLLER_TYPE_UNKNOWN">
        <description>Not reported.</description>
      </entry>
      <entry value="1" name="UVMS_CONTROLLER_TYPE_DOB">
        <description>Wang et al. 2023 task-space law with disturbance observer [dob].</description>
      </entry>
      <entry value="2" name="UVMS_CONTROLLER_TYPE_NO_OBSERVER">
        <description>The same law with d_hat = 0 [no_observer].</description>
      </entry>
      <entry value="3" name="UVMS_CONTROLLER_TYPE_SMC">
        <description>Sliding-mode control [smc].</description>
      </entry>
      <entry value="4" name="UVMS_CONTROLLER_TYPE_SMC_BL">
        <description>Sliding-mode control with the law's boundary layer [smc_bl].</description>
      </entry>
      <entry value="5" name="UVMS_CONTROLLER_TYPE_PID">
        <description>Task-space PID [pid].</description>
      </entry>
    </enum>
    <enum name="UVMS_FAILSAFE_STATE">
      <description>Failsafe state of the gateway.</description>
      <entry value="0" name="UVMS_FAILSAFE_STATE_NONE">
        <description>Normal operation.</description>
      </entry>
      <entry value="1" name="UVMS_FAILSAFE_STATE_DEGRADED">
        <description>Running with failed thrusters excluded from the allocation (see thruster_failed).</description>
      </entry>
      <entry value="2" name="UVMS_FAILSAFE_STATE_HOLD">
        <description>Failsafe hold: the ground station is lost; the controller holds the pose latched at the failsafe's entry (sensors fresh).</description>
      </entry>
      <entry value="3" name="UVMS_FAILSAFE_STATE_OUTPUTS_ZERO">
        <description>Outputs forced to zero: disarmed, or a failsafe (stale sensor, controller fault, lost ground station without hold).</description>
      </entry>
    </enum>
  </enums>
  <messages>
    <message id="61000" name="JOINT_STATE">
      <description>Measured state of the manipulator joints.</description>
      <field type="uint32_t" name="time_boot_ms" units="ms">Timestamp (time since system boot).</field>
      <field type="uint8_t" name="count">Number of valid joints (0..8).</field>
      <field type="float[8]" name="position">Joint positions (rad for revolute, m for prismatic joints).</field>
      <field type="float[8]" name="velocity">Joint velocities (rad/s or m/s).</field>
      <field type="float[8]" name="effort">Joint torques (N m) or forces (N).</field>
    </message>
    <message id="61001" name="JOINT_COMMAND">
      <description>Setpoints for the manipulator joints.</description>
      <field type="uint32_t" name="time_boot_ms" units="ms">Timestamp (time since system boot).</field>
      <field type="uint8_t" name="target_system">System ID.</field>
      <field type="uint8_t" name="target_component">Component ID.</field>
      <field type="uint8_t" name="count">Number of valid joints (0..8).</field>
      <field type="uint8_t" name="mode" enum="UVMS_JOINT_COMMAND_MODE">Meaning of value.</field>
      <field type="float[8]" name="value">Setpoints, in the unit of mode.</field>
    </message>
    <message id="61002" name="UVMS_CONTROLLER_STATUS">
      <description>State of the task-space controller.</description>
      <field type="uint32_t" name="time_boot_ms" units="ms">Timestamp (time since system boot).</field>
      <field type="uint8_t" name="controller_type" enum="UVMS_CONTROLLER_TYPE">Control law.</field>
      <field type="uint8_t" name="failsafe_state" enum="UVMS_FAILSAFE_STATE">Failsafe state.</field>
      <field type="float[6]" name="d_hat">Disturbance estimate on the six vehicle axes of the task vector xi = [eta; q] (the first six entries of the controller's d_hat: surge, sway, heave in N, roll, pitch, yaw in N m); zero for laws without an observer.</field>
      <field type="float[6]" name="e">Tracking error on the same six axes: eta_d - eta (x, y, z in m, NED; phi, theta, psi in rad, wrapped to +-pi).</field>
      <field type="uint16_t" name="thruster_failed" display="bitmask">Failed thrusters: bit i set = thruster i (0-based, preset numbering) failed.</field>
    </message>
  </messages>
</mavlink>
