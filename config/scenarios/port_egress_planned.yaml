# Egress planned from the goal alone: port_egress.yaml's start (the straight line in the tube) and
# its final set-point (the U shape 1 m out): the passage of port_ingress_planned.yaml reversed,
# then the search in the room.
angles: degrees
ports: [{x: 0.0, y: 0.0, yaw: 0.0, width: 0.15, depth: 1.5, wall_half_length: 1.0}]
start: [0.7500, 0.0000, 0.0, 90.0, -90.0]
setpoints:
  - {q: [-1.0000, 0.0000, 0.0, 0.0, 0.0]}
duration: 150.0
planner: {}      # reach it through a plan with the config's planning settings
