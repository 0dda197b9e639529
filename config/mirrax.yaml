# MIRRAX robot model and set-point controller parameters.
# One file for the ROS-free core (mirrax_control.config.load_config) and for the nodes
# (`--ros-args --params-file config/mirrax.yaml`): ROS 2 parameter-file form, flat arrays only.
# SI units (REP 103): metres, radians, seconds, kilograms.
/**:
  ros__parameters:
    robot:
      # Base frame b: origin at the centre of the base link, x_b from leg joint 1 to leg joint 2.
      joint_x: [-0.216, 0.216]            # leg joints 1 (back, phi1) and 2 (front, phi2) on x_b
      # Wheels W1..W4: the leg each is on (1 or 2) and its distance from that leg's joint.
      wheel_leg: [1, 1, 2, 2]
      wheel_distance: [0.4005, 0.1215, 0.1215, 0.4005]
      wheel_radius: 0.0615
      roller_angle: [-0.785398163, 0.785398163, -0.785398163, 0.785398163]  # gamma_i (rad)
      # Masses (approximate, from the public MIRRAX description).
      base_mass: 2.87                      # at the base centre
      leg_mass: 0.3                        # each leg link
      leg_com_distance: 0.23               # leg link CoM along the leg
      wheel_mass: 1.15                     # each wheel assembly, at the wheel centre
      # Collision circles: on the base link along x_b, and along each leg from its joint.
      base_circle_x: [-0.2, -0.1, 0.0, 0.1, 0.2]
      base_circle_radius: [0.07, 0.07, 0.07, 0.07, 0.07]
      leg_circle_distance: [0.1215, 0.26, 0.4005]
      leg_circle_radius: [0.07, 0.07, 0.07]
      # Leg joint limits (paper Sec. III: phi1 in [0, pi), phi2 in (-pi, 0]).
      joint_lower: [0.0, -3.12]
      joint_upper: [3.12, 0.0]
      # Motor turns per output turn for wheel1..wheel4, phi1, phi2 (used by the drivers).
      gear_ratio: [3.0, 3.0, 3.0, 3.0, 3.0, 3.0]
    controller:
      dt: 0.05                             # control period (s), 20 Hz as in the paper
      eta: 10.0                            # error gain of Eq. (3)
      damping: 0.0                         # lambda of Eq. (4)
      # u_lim of Eq. (9): wheel1..wheel4 (rad/s at the wheel), phi1, phi2 (rad/s). XM430-W350 at
      # 12 V: ~4.8 rad/s at the motor, ~1.6 rad/s after 3:1; kept below that.
      u_lim: [1.5, 1.5, 1.5, 1.5, 0.8, 0.8]
      eta_joint: 1.0                       # eta_phi of Eq. (13)
      eta_collision: 0.5                   # eta_o (eta_c) of Eq. (17)
      collision_margin: 0.0                # added to r_robot + r_obs in Eq. (14) (m)
      eta_balance: 1.0                     # eta_b of Eq. (20)
      balance_margin: 0.035                # d_b of Eq. (19) (m)
      balance_model: support_line          # support_line (paper, Eq. 19) | support_polygon
      enable_rate_limits: true
      enable_joint_limits: true
      enable_collision: true
      enable_balance: true
      cull_obstacles: true                 # drop obstacle rows that provably cannot bind
      backend: osqp                        # QP solver: osqp | daqp
