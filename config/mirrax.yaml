# MIRRAX robot model and set-point controller parameters.
# One file for the ROS-free core (mirrax_control.config.read_parameters) and for the nodes
# (`--ros-args --params-file config/mirrax.yaml`): ROS 2 parameter-file form, flat arrays only.
# Everything is in the one `/**` block and each node declares only its own parameters (the others
# are ignored by it). Why one block: rcl applies a node's matching file sections in the order
# they first appear, and `-p name:=value` is filed under `/**`; a `/**/setpoint_node` section
# after `/**` would beat every -p override of the keys it sets. With one block, what comes
# later on the command line wins (`--params-file config/mirrax.yaml -p rate_hz:=10.0 ...`), and a
# second file's `/**/setpoint_node:` or `setpoint_node:` section beats this file.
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
      backend: daqp                        # QP solver: daqp (active set, exact) | osqp (ADMM, bounded, daqp fallback)
      # Ports (constraints/port_support.py): where a wheel is inside a port's tube, balance rows
      # become h_b - R(q) <= 0, R rising smoothly from 0 to port_relaxation with the insertion.
      enable_port_support: true
      port_relaxation: 0.06                # R_max (m); must exceed d_b for the straight line
      port_support_depth: 0.0615           # s0: a wheel is held from this centre depth (m), r_w
      port_support_ramp: 0.123             # ell: fully held this much deeper (m), a wheel diameter
    # The planner (mirrax_control/planning/, OMPL): used by setpoint_node with planner: ompl and by
    # mirrax-sim --planner. Margins are on top of the controller's hard constraints.
    planning:
      clearance: 0.02                      # m added to every robot circle against the obstacles
      port_clearance: 0.002                # m instead, where the robot comes within clearance of a port's tube (5 mm play at 150 mm)
      balance_margin: 0.005                # m: planned states have h_b <= -balance_margin
      margin_ramp: 0.3                     # m of robot motion over which both margins grow from 0 at start and goal
      resolution: 0.02                     # m: largest robot-point motion between two checked states
      leg_weight: 1.0                      # weight of the legs (R^2) against SE2 in OMPL's distance (measured: README)
      algorithm: rrtconnect                # rrtconnect | rrt | prm (chosen by measurement: README)
      time_limit: 5.0                      # s of search before no_plan (the direct set-point)
      simplify_time: 0.3                   # s of path simplification (OMPL's of each path; then as long for the shortcuts)
      improve_time: 2.0                    # s after the first path: more searches, the fastest path kept (README)
      checks_per_second: 0.0               # 0: the three limits above are wall time (a robot); > 0: validity checks / this (mirrax-bench: the same search at any load)
      shortcuts: 400                       # tries to make the path faster to drive with a straight motion, within simplify_time (README)
      bounds_margin: 1.5                   # m: the x-y search box is start and goal widened by this
      waypoint_spacing: 0.25               # m: longest robot-point motion between two waypoints
      handover_xy: 0.1                     # m: a waypoint hands over within this (the paper's q_I), after no_plan
      handover_angle: 0.2                  # rad: ... and within this in yaw and each leg
      port_handover: 0.01                  # m in x, y and rad in yaw and each leg: the same for a port passage's waypoints
      stall_time: 8.0                      # s without progress towards a waypoint: replan
      max_replans: 3                       # then the direct set-point
      seed: 1                              # OMPL's random seed (once per process)
    uncertainty:
      # Margins from uncertainty (README, "Margins from uncertainty"): added to the collision
      # distance (controller.collision_margin) and to d_b so that the true robot keeps clear of
      # what its estimate keeps clear of. Off in the paper's scenarios (mirrax-demo, mirrax-sim).
      enable: true
      confidence: 4.0                      # k: sigmas of the estimate's error covered (README: why 4)
      sigma_xy: 0.0                        # m: std of x, y when the pose has no covariance
      sigma_theta: 0.0                     # rad: std of yaw when the pose has no covariance
      sigma_legs: 0.0                      # rad: std of the measured leg angles
      correlation_time: 1000.0             # s: of the pose error (0: white; large: a bias)
      slip: 0.0                            # fraction of the wheel rates lost to slip (floor)
    # -- setpoint_node (msg_docs/setpoint_node.md) --
    rate_hz: 20.0                          # control rate (Hz); controller.dt must be 1 / rate_hz
    trigger: input                         # input (a pose runs the cycle; the timer is a watchdog) | timer
    input_timeout: 0.25                    # pose or joint_states older than this (s): safe command
    latency_compensation: true             # solve at q predicted to now from the commands since the stamps
    hold_safe: true                        # safety rows also for a command held past its period
    pose_source: odom                      # odom (nav_msgs/Odometry) | pose (geometry_msgs/PoseStamped) | pose_cov (PoseWithCovarianceStamped)
    joint_names: [phi1, phi2]              # joint_states names of leg joints 1 and 2
    world_frame: odom                      # frame of the pose, goals and obstacles
    obstacles_file: ""                     # scenario YAML with static `obstacles: [{x, y, r}]`
    initial_goal_legs: [0.0, 0.0]          # leg set-point (rad) until goal_legs
    goal_tolerance_xy: 0.05                # reached: position error (m)
    goal_tolerance_theta: 0.05             # reached: |yaw error| (rad)
    goal_tolerance_legs: 0.05              # reached: each |leg error| (rad)
    stall_time: 10.0                       # stalled: no progress for this long (s)
    still_speed: 0.005                     # balance_limited: every |q_dot| below this
    u_lim_max: [1.6, 1.6, 1.6, 1.6, 1.6, 1.6]  # hardware bound on controller.u_lim (rad/s)
    diagnostics_period: 0.5                # s between /diagnostics (0: every cycle)
    markers_period: 0.2                    # s between ~/markers (0: every cycle)
    stats_window: 200                      # cycles of the latency and lateness percentiles
    map_occupied_threshold: 65             # map cells at or above this are obstacles
    scan_enabled: true                     # take obstacles from the scan topic
    scan_point_radius: 0.02                # radius of each scan point obstacle (m)
    scan_voxel: 0.05                       # one scan point per square of this side (m); 0: all
    scan_offset: [0.0, 0.0, 0.0]           # lidar mount [x, y, yaw] in base_link (no TF; the mock's too)
    scan_join: 0.1                         # scan points this close (beam order) are chained into walls (m)
    scan_tolerance: 0.01                   # the chains' polylines are within this of every point (m)
    scan_timeout: 0.5                      # scan points vanish this long after their scan (s)
    planner: none                          # none (the goal is the set-point) | ompl (reached through a plan, planning.*)
    # -- mock_driver_node (msg_docs/mock_driver_node.md) --
    sim_rate_hz: 50.0                      # integration and publishing rate (Hz)
    initial_q: [0.0, 0.0, 0.0, 0.0, 0.0]   # start [x, y, theta, phi1, phi2]
    command_timeout: 0.2                   # older commands (s): wheels stop, legs hold (setpoint_node predicts so)
    servo_time_constant: 0.01              # leg position servo tau (s)
    rate_limit: [1.6, 1.6, 1.6, 1.6, 1.6, 1.6]  # actuator rate limits (rad/s)
    wheel_slip: 0.0                        # fraction of the wheel rates lost to slip
    noise_std: 0.0                         # pose noise std, x, y (m) and yaw (rad)
    joint_noise_std: 0.0                   # joint_states noise std (rad, rad/s)
    seed: 0                                # of the noise
    latency: 0.0                           # delay of joint_states, odom, pose (s)
    publish_pose: false                    # also publish the true pose on pose
    odom_frame: odom
    base_frame: base_link
    world_file: ""                         # scenario YAML (obstacles, walls) the simulated lidar sees
    scan_rate_hz: 10.0                     # scan publishing rate (Hz)
    scan_beams: 360                        # beams over 360 deg
    scan_range_max: 10.0                   # farthest return (m)
    scan_noise_std: 0.0                    # range noise std (m)
