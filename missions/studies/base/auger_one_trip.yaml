# A small onboard-auger mission for studies: one trip, three samples north-west of the tank
# vaults of the bundled Hanford-style site (the first site of missions/auger_3x3.yaml).
name: hanford_200w_auger_one_trip
description: Three soil samples at site A of the 200 West fenced area, one trip.
mode: onboard_auger
site:
  map: ../../sites/hanford_200w.geojson
  terrain: ../../sites/hanford_200w_dem.asc
base: {lon_deg: -119.6271752, lat_deg: 46.5538615, heading_deg: 90.0}
machines: {vehicle: guide_vehicle, arm: auger_arm}
comms: {kind: radio}
points:
  - {id: A1, lon_deg: -119.626621, lat_deg: 46.5546352, depth_m: 0.10, soil: dry_normal}
  - {id: A2, lon_deg: -119.6265558, lat_deg: 46.5545992, depth_m: 0.10, soil: dry_normal}
  - {id: A3, lon_deg: -119.6264906, lat_deg: 46.5546531, depth_m: 0.14, soil: rocky}
planning: {seed: 0}
