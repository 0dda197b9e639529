# Paper Sec. V-B, Figs. 9-10: through a 0.3 m gap (surface to surface) between two circular
# obstacles; the robot's U-shape footprint is 0.51 m wide, so it passes folded
# (phi1 = 30, phi2 = -130 deg, a diagonal "Z"), then unfolds towards the final pose.
#
# Placement: the gap is centred on the straight path (y = 0) at x = 1.2, just before the
# intermediate set-point q_I (x = 1.3). The start is clear of both (its front wheel reaches
# x = 0.59, the obstacles begin at x = 0.95). On the way to q_I the front leg, pointing down and
# forward, must thread the gap: the robot moves up along y and back down again to let it through.
# At q_I the base link sits in the gap with the rear leg behind it, so on the way to q_f the
# front leg unfolds first and the rear leg phi1 is held back until it clears the upper obstacle:
# the delay of phi1 against phi2 that the paper reports. Neighbouring placements (x 1.1-1.3,
# centre y -0.1..+0.05, radii 0.25-0.3) behave the same; a gap much further along (x >= 1.4)
# leaves q_I before the gap and the controller, being local, stalls in front of it.
angles: degrees
start: [0, 0, 0, 30, -130]
setpoints:
  - {q: [1.3, 0, 0, 30, -130], tolerance: 0.1}   # q_I: hand over within 0.1 m
  - {q: [2.3, -0.35, 0, 0, 0]}                   # q_f
obstacles:
  - {x: 1.2, y: 0.40, r: 0.25}
  - {x: 1.2, y: -0.40, r: 0.25}
duration: 60.0   # reached at about 40 s at u_lim (wheels 1.5 rad/s x 0.0615 m = 0.09 m/s)
