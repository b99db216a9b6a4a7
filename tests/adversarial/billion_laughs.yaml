a: &a [x, x, x, x, x, x, x, x, x]
b: &b [*a, *a, *a, *a, *a, *a, *a, *a, *a]
c: &c [*b, *b, *b, *b, *b, *b, *b, *b, *b]
d: &d [*c, *c, *c, *c, *c, *c, *c, *c, *c]
e: &e [*d, *d, *d, *d, *d, *d, *d, *d, *d]
f: &f [*e, *e, *e, *e, *e, *e, *e, *e, *e]
g: &g [*f, *f, *f, *f, *f, *f, *f, *f, *f]
h: &h [*g, *g, *g, *g, *g, *g, *g, *g, *g]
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
planning:
  route_max_iterations: 200
  verify: false
