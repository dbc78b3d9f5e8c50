<?xml version="1.0"?>
<!--
  balancebot: the MAVLink v2 dialect of the balancebot HIL bench.
  It includes common.xml, so standard tools (MAVProxy, QGroundControl,
  mavlogdump) decode every standard message, and adds the bench's own
  messages in the id range 53100..53199, used by no dialect that ships
  with pymavlink 2.4.50 (common, ardupilotmega, all).
  Raw sensor counts have no unit in the MAVLink schema: their scale is
  given in the field description instead.
-->
<mavlink>
  <include>common.xml</include>
  <version>1</version>
  <dialect>53</dialect>
  <enums>
    <enum name="BALANCE_STATUS_FLAGS" bitmask="true">
      <description>Status of one control step of the balancing firmware.</description>
      <entry value="1" name="BALANCE_STATUS_FAILSAFE_TILT">
        <description>The pitch estimate left the tilt limit: motors off until upright again.</description>
      </entry>
      <entry value="2" name="BALANCE_STATUS_FAILSAFE_LINK">
        <description>HIL mode: no sample arrived within HIL_TIMEOUT: motors off.</description>
      </entry>
      <entry value="4" name="BALANCE_STATUS_SATURATED">
        <description>The PID output was clamped to +-255.</description>
      </entry>
      <entry value="8" name="BALANCE_STATUS_BAD_DT">
        <description>The step's dt was not usable (zero, negative or too long): motors off for this step.</description>
      </entry>
      <entry value="16" name="BALANCE_STATUS_NONFINITE">
        <description>A non-finite value appeared in the step: motors off for this step.</description>
      </entry>
      <entry value="32" name="BALANCE_STATUS_IMU_ABSENT">
        <description>Normal mode: the IMU did not answer on I2C: motors off.</description>
      </entry>
      <entry value="64" name="BALANCE_STATUS_MOTORS_OFF">
        <description>The motors were commanded to zero by a failsafe or a disarmed state.</description>
      </entry>
      <entry value="128" name="BALANCE_STATUS_HIL">
        <description>The step ran in HIL mode (sample from the link, not from I2C).</description>
      </entry>
      <entry value="256" name="BALANCE_STATUS_IMU_RESET">
        <description>Normal mode: the IMU had lost its configuration (a supply dip resets it; the accelerometer then reads 0 in standby): motors off for this step while it is configured again.</description>
      </entry>
    </enum>
    <enum name="BALANCE_FILTER">
      <description>Which estimator produced the pitch estimate (parameter FILTER).</description>
      <entry value="0" name="BALANCE_FILTER_NONE">
        <description>No filter: the accelerometer angle drives the PID.</description>
      </entry>
      <entry value="1" name="BALANCE_FILTER_SEED_KF">
        <description>The paper's kalmanCalculate, as published.</description>
      </entry>
      <entry value="2" name="BALANCE_FILTER_ENKF">
        <description>Ensemble Kalman filter over (angle, gyro bias).</description>
      </entry>
      <entry value="3" name="BALANCE_FILTER_TEXTBOOK_KF">
        <description>Textbook two-state Kalman filter (reference for the seed's quirks).</description>
      </entry>
    </enum>
  </enums>
  <messages>
    <message id="300" name="PROTOCOL_VERSION">
      <description>The MAVLink protocol versions the firmware speaks, sent on MAV_CMD_REQUEST_MESSAGE (300) or MAV_CMD_REQUEST_PROTOCOL_VERSION. The standard message of MAVLink's development set (same id, fields and CRC), which this pymavlink's common.xml lacks.</description>
      <field type="uint16_t" name="version">Currently active MAVLink version number * 100: v2.0 is 200.</field>
      <field type="uint16_t" name="min_version">Minimum MAVLink version supported.</field>
      <field type="uint16_t" name="max_version">Maximum MAVLink version supported.</field>
      <field type="uint8_t[8]" name="spec_version_hash">The first 8 bytes of the dialect's hash (mavgen's XML hash, little endian).</field>
      <field type="uint8_t[8]" name="library_version_hash">The first 8 bytes of the git hash of the firmware build, 0 when unknown.</field>
    </message>
    <message id="53100" name="BALANCE_HIL_IMU">
      <description>HIL mode, bench to firmware: one raw IMU sample; the firmware runs exactly one control step on it and answers with one BALANCE_ACTUATOR.</description>
      <field type="uint64_t" name="time_usec" units="us">Simulated time of the sample. The firmware takes dt from the difference of successive values.</field>
      <field type="int16_t" name="xacc">ADXL345 x, full-resolution counts (3.9 mg/LSB, 256 LSB/g nominal).</field>
      <field type="int16_t" name="yacc">ADXL345 y, full-resolution counts (3.9 mg/LSB).</field>
      <field type="int16_t" name="zacc">ADXL345 z, full-resolution counts (3.9 mg/LSB).</field>
      <field type="int16_t" name="xgyro">ITG3200 x, counts (14.375 LSB per deg/s).</field>
      <field type="int16_t" name="ygyro">ITG3200 y, counts (14.375 LSB per deg/s).</field>
      <field type="int16_t" name="zgyro">ITG3200 z, counts (14.375 LSB per deg/s).</field>
    </message>
    <message id="53101" name="BALANCE_ACTUATOR">
      <description>HIL mode, firmware to bench: the motor command computed from one BALANCE_HIL_IMU, exactly one per sample.</description>
      <field type="uint64_t" name="time_usec" units="us">time_usec of the BALANCE_HIL_IMU this step answers (echoed).</field>
      <field type="uint32_t" name="step">Control steps run since boot (wraps).</field>
      <field type="int16_t" name="pwm_left">Left motor command, -255..255 (positive drives forward).</field>
      <field type="int16_t" name="pwm_right">Right motor command, -255..255 (positive drives forward).</field>
      <field type="uint16_t" name="flags" enum="BALANCE_STATUS_FLAGS" display="bitmask">Status of the step.</field>
    </message>
    <message id="53102" name="BALANCE_STATE">
      <description>Firmware telemetry of one control step: every step in HIL mode (after its BALANCE_ACTUATOR), at TELEM_HZ otherwise.</description>
      <field type="uint64_t" name="time_usec" units="us">Time of the sample the step used (HIL: the sample's time_usec; normal mode: firmware clock).</field>
      <field type="float" name="accel_angle" units="rad">Pitch from the accelerometer alone, atan2 in the pitch plane (positive leaning forward).</field>
      <field type="float" name="estimate" units="rad">Pitch estimate of the active filter (the PID's measurement).</field>
      <field type="float" name="gyro_rate" units="rad/s">Pitch rate from the gyro, before bias correction.</field>
      <field type="float" name="bias" units="rad/s">Gyro bias estimate of the active filter.</field>
      <field type="float" name="uncertainty">Variance of the estimate, rad^2 (no schema unit): P_00 of the Kalman filters, the ensemble variance of the angle for the EnKF, R_ANGLE with no filter.</field>
      <field type="float" name="p_term">PID proportional term, PWM units before the overall gain K.</field>
      <field type="float" name="i_term">PID integral term, PWM units before the overall gain K.</field>
      <field type="float" name="d_term">PID derivative term, PWM units before the overall gain K.</field>
      <field type="float" name="output">PID output after gain, clamp and sign, PWM units (-255..255).</field>
      <field type="uint16_t" name="step_us" units="us">Duration of this step's computation (scaling, filter, failsafes, PID, motor output), measured with the firmware's own timer (4 us resolution).</field>
      <field type="uint16_t" name="stack_free" units="bytes">Smallest unused stack seen since boot (painted-stack high-water mark).</field>
      <field type="uint16_t" name="flags" enum="BALANCE_STATUS_FLAGS" display="bitmask">Status of the step.</field>
      <field type="uint8_t" name="filter" enum="BALANCE_FILTER">Active filter.</field>
      <extensions/>
      <field type="float" name="setpoint" units="rad">The PID's target pitch this step: the speed hold's lean (0 with TRIM_RATE = 0, the paper's controller).</field>
    </message>
    <message id="53103" name="PLANT_TRUTH">
      <description>Bench only, written into recordings and never sent to the firmware: the plant's true state after one control step.</description>
      <field type="uint64_t" name="time_usec" units="us">Simulated time.</field>
      <field type="float" name="pitch" units="rad">True chassis pitch about the axle (positive leaning forward).</field>
      <field type="float" name="pitch_rate" units="rad/s">True pitch rate.</field>
      <field type="float" name="yaw" units="rad">True heading.</field>
      <field type="float" name="wheel_angle_left" units="rad">Left wheel angle relative to the chassis.</field>
      <field type="float" name="wheel_angle_right" units="rad">Right wheel angle relative to the chassis.</field>
      <field type="float" name="wheel_speed_left" units="rad/s">Left wheel speed relative to the chassis.</field>
      <field type="float" name="wheel_speed_right" units="rad/s">Right wheel speed relative to the chassis.</field>
      <field type="float" name="x" units="m">Position forward of the start point.</field>
      <field type="float" name="y" units="m">Position left of the start point.</field>
      <field type="float" name="velocity" units="m/s">Forward speed of the axle centre.</field>
      <field type="float" name="voltage_left" units="V">Voltage applied to the left motor.</field>
      <field type="float" name="voltage_right" units="V">Voltage applied to the right motor.</field>
      <field type="float" name="current_left" units="A">Left motor current.</field>
      <field type="float" name="current_right" units="A">Right motor current.</field>
    </message>
    <message id="53104" name="BENCH_SENSOR_READ">
      <description>Bench only, written into sensor-level recordings: the raw counts the bench gave the emulated chips for one data read of the firmware (the chip read returns its half).</description>
      <field type="uint64_t" name="time_usec" units="us">Emulated AVR time of the read.</field>
      <field type="uint8_t" name="chip">1: the ITG3200 gyro, 2: the ADXL345 accelerometer.</field>
      <field type="int16_t" name="xacc">ADXL345 x, full-resolution counts.</field>
      <field type="int16_t" name="yacc">ADXL345 y, full-resolution counts.</field>
      <field type="int16_t" name="zacc">ADXL345 z, full-resolution counts.</field>
      <field type="int16_t" name="xgyro">ITG3200 x, counts.</field>
      <field type="int16_t" name="ygyro">ITG3200 y, counts.</field>
      <field type="int16_t" name="zgyro">ITG3200 z, counts.</field>
    </message>
    <message id="53105" name="BENCH_MOTOR_OUTPUT">
      <description>Bench only, written into sensor-level recordings: what the H-bridge sees from this instant on, from the firmware's timer compare registers and direction pins.</description>
      <field type="uint64_t" name="time_usec" units="us">Emulated AVR time of the change.</field>
      <field type="int16_t" name="pwm_left">Left duty with the direction pin's sign, -255..255 (positive drives forward).</field>
      <field type="int16_t" name="pwm_right">Right duty with the direction pin's sign, -255..255 (positive drives forward).</field>
    </message>
  </messages>
</mavlink>
