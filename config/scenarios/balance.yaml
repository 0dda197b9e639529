# Paper Sec. V-B, Figs. 7-8: the legs folded towards the straight line, which is unbalanced.
# With the balance constraint the legs stop short of 85 deg (non-zero steady-state error) and
# h_b stays <= 0; with --no-balance they reach 85, then 90 deg, where the real robot falls over.
angles: degrees
start: [0, 0, 0, 0, 0]
setpoints:
  - q: [0.5, 0, 0, 85, -85]
  - q: [0.5, 0, 0, 90, -90]
    at: 20.0
duration: 40.0
