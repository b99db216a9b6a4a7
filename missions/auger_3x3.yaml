# Onboard-auger mission on the bundled Hanford-style site: three sites, three samples each.
# The vehicle carries the auger arm with three tools, so each trip takes at most three samples;
# the planner assigns points to trips and orders them. Every field: missions/README.md and
# missions/mission.schema.json.
name: hanford_200w_auger_3x3
description: >-
  Nine soil samples at three open-ground sites of the 200 West fenced area: north-west of the
  tank vaults (A), by the debris pile (B) and west of crib 216-Z (C).
mode: onboard_auger
site:
  map: sites/hanford_200w.geojson
  terrain: sites/hanford_200w_dem.asc
base: {lon_deg: -119.6271752, lat_deg: 46.5538615, heading_deg: 90.0}
machines:
  vehicle: guide_vehicle
  arm: auger_arm
comms: {kind: radio}
points:
  - {id: A1, lon_deg: -119.626621, lat_deg: 46.5546352, depth_m: 0.10, soil: dry_normal}
  - {id: A2, lon_deg: -119.6265558, lat_deg: 46.5545992, depth_m: 0.10, soil: dry_normal}
  - {id: A3, lon_deg: -119.6264906, lat_deg: 46.5546531, depth_m: 0.14, soil: rocky}
  - {id: B1, lon_deg: -119.6238826, lat_deg: 46.5543833, depth_m: 0.10, soil: rocky}
  - {id: B2, lon_deg: -119.6238174, lat_deg: 46.5543383, depth_m: 0.12, soil: rocky}
  - {id: B3, lon_deg: -119.6237522, lat_deg: 46.5544013, depth_m: 0.10, soil: {torque_Nm: 3.0, thrust_N: 44.5}}
  - {id: C1, lon_deg: -119.6258517, lat_deg: 46.5555527, depth_m: 0.10, soil: dry_normal}
  - {id: C2, lon_deg: -119.6257995, lat_deg: 46.5555078, depth_m: 0.10, soil: dry_normal}
  - {id: C3, lon_deg: -119.6259038, lat_deg: 46.5554988, depth_m: 0.08, soil: dry_normal}
service: {unload_s: 120, tool_liner_change_s: 180, settle_s: 2}
safety: {obstacle_margin_m: 0.5, point_clearance_m: 0.3, ground_clearance_m: 0.02}
planning: {seed: 0}
