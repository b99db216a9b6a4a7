# Trailer-ablation mission: the vehicle tows the manipulator trailer (forward only) to each spot;
# the trailer arm puts the laser-ablation cell on the spot, keeps a bounded contact force for
# the dwell, and moves on. One trip through every spot.
name: hanford_200w_ablation
description: Four ablation spots by the debris pile and east of the tank vaults.
mode: trailer_ablation
site:
  map: sites/hanford_200w.geojson
  terrain: sites/hanford_200w_dem.asc
base: {lon_deg: -119.6271752, lat_deg: 46.5538615, heading_deg: 90.0}
machines: {vehicle: guide_vehicle, arm: trailer_arm}
comms: {kind: radio}
points:
  - {id: S1, lon_deg: -119.6238826, lat_deg: 46.5543833}
  - {id: S2, lon_deg: -119.6237522, lat_deg: 46.5544013}
  - {id: S3, lon_deg: -119.626621, lat_deg: 46.5546352}
  - {id: S4, lon_deg: -119.6264906, lat_deg: 46.5546531}
service: {unload_s: 0, ablation_dwell_s: 30, settle_s: 2}
safety: {obstacle_margin_m: 0.5, point_clearance_m: 0.3, contact_force_N: 30, max_contact_force_N: 60}
planning: {route_max_iterations: 2000, seed: 0}
