# driver_node parameters (ros2 run mirrax_control driver_node --ros-args --params-file config/driver.yaml)
# Arrays are in the order wheel1, wheel2, wheel3, wheel4, phi1, phi2. Write doubles with a
# decimal point: ROS 2 does not convert an integer array into a double array.
driver_node:
  ros__parameters:
    autostart: true                  # configure and activate at start (false: ros2 lifecycle set)
    port: /dev/ttyUSB0               # U2D2; prefer /dev/serial/by-id/usb-FTDI_..., stable across reboots
    baudrate: 1000000                # servos ship at 57600: set them to 1M (register 8 = 3) first
    ids: [1, 2, 3, 4, 5, 6]
    direction_sign: [1, 1, 1, 1, 1, 1]       # +1/-1: joint positive = servo CCW (+1) or CW (-1)
    position_offset: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]  # joint angle (rad) at servo position 0
    rate_hz: 50.0
    command_timeout: 0.2             # s: older commands stop the wheels, legs hold
    on_hardware_error: torque_off    # reboot | torque_off | report
    torque_enabled: true             # ros2 param set /driver_node torque_enabled false
    keep_leg_torque_on_shutdown: false
    publish_odom: true
    odom_frame: odom
    base_frame: base_link
    robot_config: ""                 # "" = packaged config/mirrax.yaml: robot.gear_ratio, odom kinematics
    wheel_velocity_limit: 1.6        # rad/s at the wheel (46 rpm at the motor / 3)
    leg_velocity: 0.5                # rad/s, the legs' Profile Velocity
    leg_position_min: [-0.1, -3.2]   # rad, phi1 and phi2
    leg_position_max: [3.2, 0.1]
    leg_range_margin: 0.1            # rad a limp leg may be beyond the limits at power-up (README: leg angles)
    leg_operating_mode: 4            # 4 extended position; 3 only if the leg range fits one motor turn
    bus_watchdog_ms: 100             # multiple of 20
    health_rate_hz: 5.0
    diagnostics_rate_hz: 1.0
    max_missed_reads: 3
    timeout_margin_ms: 4.0
    init_timeout_margin_ms: 250.0    # the same while connecting (the larger of the two)
    reconnect_backoff_max: 2.0
