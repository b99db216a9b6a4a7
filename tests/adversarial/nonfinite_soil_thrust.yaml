name: adversarial
mode: onboard_auger
site:
  map: sites/hanford_200w.geojson
base:
  lon_deg: -119.6271752
  lat_deg: 46.5538615
  heading_deg: 90.0
points:
- id: A1
  lon_deg: -119.626621
  lat_deg: 46.5546352
  depth_m: 0.1
  soil: {torque_Nm: 2.0, thrust_N: .nan}
planning:
  route_max_iterations: 200
  verify: false
