# Where each arm's base frame {0} sits on its carrier. Used when a mission file has no `mount`.
# Carrier frame: origin at the rear-axle midpoint on the ground (the guide vehicle's for the
# auger arm, the trailer's for the trailer arm), x forward, y left, z up. All values assumed: the
# seed has no drawings of the mounting (figures 8.1/8.2 are missing from the text copy).
auger_arm:
  origin_m:
    value: [-0.05, -0.15, 0.41]
    source: >-
      assumed: at the rear of the vehicle, 0.15 m right of the centre line so that the tool tip
      (offset l1 = 0.15 m along x0, table 8.1) is on the centre line; 0.41 m above the ground so
      that the lowest tip (d2 = 0: 0.55 m below frame {0}) is 140 mm below level ground (8.1)
  axis_yaw_deg:
    value: 180.0
    source: >-
      assumed: the horizontal axis z0 points to the rear, so the 370 mm stroke spans the three
      tools inside the body and reaches beyond the rear bumper (0.33 m behind the axle) to drill
  drill_reach_m:
    value: 0.36
    source: "assumed: joint-1 position for drilling, 0.08 m beyond the rear bumper"
trailer_arm:
  origin_m:
    value: [-0.40, 0.0, 0.20]
    source: >-
      assumed: the column 0.40 m behind the trailer axle on the centre line, frame {0} 0.20 m
      above the ground so that the ablation cell (l4 = 0.35 m below frame 3) meets level ground
      at d1 = 0.15 m
  axis_yaw_deg:
    value: 180.0
    source: "assumed: x0 points to the rear, so the arm works behind the trailer"
  nominal_reach_m:
    value: 0.90
    source: "assumed: the vehicle stops so that a spot is 0.90 m from the column along x0 (mid reach)"
