# Ingress planned from the goal alone: port_ingress.yaml's start (the U shape 1 m out) and its
# final set-point (the straight line in the tube), no scripted set-points in between. The planner
# (planning/port_passage.py) finds the passage: the front leg in along the port axis, the base
# turned into line once the tube holds that leg, the rear leg folded, then straight in; the
# search (OMPL) only plans the way in the room to the passage's stand-off. Without the
# relaxation (--set enable_port_support=false) the goal is refused (invalid_goal: unbalanced)
# and the robot holds still.
angles: degrees
ports: [{x: 0.0, y: 0.0, yaw: 0.0, width: 0.15, depth: 1.5, wall_half_length: 1.0}]
start: [-1.0000, 0.0000, 0.0, 0.0, 0.0]
setpoints:
  - {q: [0.7500, 0.0000, 0.0, 90.0, -90.0]}
duration: 150.0
planner: {}      # reach it through a plan with the config's planning settings
