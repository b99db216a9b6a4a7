# Up to what payload and ground slope is the trailer-ablation mission still feasible?
# The terrain of ../trailer_ablation.yaml is replaced per case by a plane rising towards the
# north-east at the slope axis' angle; the payload is the load carried on the vehicle (the
# trailer's own mass is added by the planner when towing).
name: trailer_payload_slope
description: >-
  Vehicle payload (0–300 kg; capacity 700 lb = 318 kg) × terrain slope (0–24°) on the
  bundled trailer-ablation mission: where the engine power, the grade and side-slope limits and
  the jackknife limit bind.
mission: ../trailer_ablation.yaml
sampling: {method: grid}
axes:
  - path: mission.machines.vehicle_payload_kg
    name: payload_kg
    range: {low: 0.0, high: 300.0, steps: 5}
  - path: terrain.slope_deg
    name: slope_deg
    range: {low: 0.0, high: 24.0, steps: 5}
  - path: terrain.aspect_deg
    name: uphill_heading_deg
    values: [45.0]
summary: {x: slope_deg, y: payload_kg}
