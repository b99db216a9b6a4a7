# Remote-controlled guide vehicle: seed ch. 3, 4 and app. D.1.
name: guide_vehicle
kind: vehicle
description: >-
  Car-like, rear-drive vehicle with a single-cylinder engine and a hydrostatic transmission
  (forward/neutral/reverse); steering, throttle, brake and shift worked by 12 V linear actuators.
geometry:
  length_m: {value: 104.0, unit: in, source: "3.3: 104 in"}
  width_m: {value: 39.0, unit: in, source: "3.3: 39 in"}
  wheelbase_m: {value: 78.0, unit: in, source: "3.3: wheelbase 78 in"}
  rear_overhang_m: {value: 0.33, source: "assumed: half of the 0.66 m not in the wheelbase"}
  front_wheel_diameter_m: {value: 20.0, unit: in, source: "3.3: front 20 in x 7 in"}
  rear_wheel_diameter_m: {value: 22.0, unit: in, source: "3.3: rear 22 in x 11 in"}
  cg_height_m: {value: 0.50, source: "assumed: loaded utility vehicle of this size"}
  track_m: {value: 0.85, source: "assumed: 39 in overall width less the tyre widths"}
mass:
  curb_kg: {value: 300.0, unit: lb, source: "3.3: about 300 lb"}
  payload_capacity_kg: {value: 700.0, unit: lb, source: "4.3: carried > 700 lb in the field test"}
engine:
  displacement_m3: {value: 341.0, unit: cm3, source: "3.3: 341 cc single cylinder"}
  power_W: {value: 8.4, unit: hp, source: "3.3: 8.4 hp"}
  drivetrain_efficiency:
    value: 0.6556
    source: >-
      calibrated to the field test (4.3): eta = m g (sin 22 deg + C_rr cos 22 deg) v / P with
      m = 300 + 500 lb, v = 6 mph, P = 8.4 hp, C_rr below, so the 22 deg climb is reproduced
      exactly (planner.routing.speed.calibrate_drivetrain); the 15 mph level run with 700 lb is
      the transmission's top speed (limits.max_speed), the power-limited speed there being
      ~15 m/s; 500 lb up 20 % then gives 10.1 mph >= the 5 mph required (3.2). Fitting eta and
      C_rr both to the two runs as power-limited gives C_rr 0.17 and eta 0.81, not plausible
      for tyres on unpaved ground and a belt + hydrostatic drive, so not used
  rolling_resistance:
    value: 0.06
    source: "assumed: pneumatic tyres on firm unpaved ground (0.04-0.08); eta is calibrated with it"
steering:
  max_steer_rad:
    value: 0.20045
    source: "derived: atan(wheelbase / 9.75 m); the 45 deg of 3.3 is the steering mechanism's travel, not the wheels'"
  min_turn_radius_m: {value: 32.0, unit: ft, source: "4.3: 90 deg turn at 32 ft radius"}
actuators:   # table D.1
  steering: {model: "Motion Systems 85199", stroke_m: {value: 14.0, unit: in, source: "table D.1"}, speed_m_per_s: {value: 0.58, unit: in/s, source: "table D.1"}, load_N: {value: 1000.0, unit: lbf, source: "table D.1"}}
  transmission: {model: "Motion Systems 85151", stroke_m: {value: 6.0, unit: in, source: "table D.1"}, speed_m_per_s: {value: 0.35, unit: in/s, source: "table D.1"}, load_N: {value: 500.0, unit: lbf, source: "table D.1"}}
  throttle: {model: "Motion Systems 85151", stroke_m: {value: 2.0, unit: in, source: "table D.1"}, speed_m_per_s: {value: 0.35, unit: in/s, source: "table D.1"}, load_N: {value: 500.0, unit: lbf, source: "table D.1"}}
  brake: {model: "Motion Systems 85257", stroke_m: {value: 2.0, unit: in, source: "table D.1"}, speed_m_per_s: {value: 7.0, unit: in/s, source: "table D.1"}, load_N: {value: 50.0, unit: lbf, source: "table D.1"}}
shift_time_s:
  value: 8.571
  source: "derived from table D.1: half the 6 in shift stroke (F to N, or N to R) at 0.35 in/s; assumed: N mid-stroke"
limits:
  max_speed_m_per_s: {value: 15.0, unit: mph, source: "4.3: 15 mph on level ground (the transmission's top speed: power would allow more)"}
  max_reverse_speed_m_per_s: {value: 2.0, source: "assumed: remote-controlled reversing by camera, walking pace x 1.5"}
  max_grade_rad: {value: 22.0, unit: deg, source: "4.3: climbed a 22 deg slope with > 500 lb"}
  max_side_slope_rad: {value: 15.0, unit: deg, source: "assumed: static roll-over at ~40 deg (track/2 over cg height), with margin"}
  max_lateral_accel_m_per_s2: {value: 2.0, source: "assumed: about a quarter of the static roll-over threshold"}
  max_decel_m_per_s2: {value: 2.0, source: "assumed: brake actuator, loose ground"}
trailer:
  hitch_offset_m: {value: 0.50, source: "assumed: hitch 0.5 m behind the rear axle"}
  length_m: {value: 2.0, source: "assumed: hitch to trailer axle"}
  body_length_m: {value: 2.6, source: "assumed: carries the 0.76 m-stroke manipulator and its base"}
  body_width_m: {value: 1.2, source: "assumed"}
  body_rear_overhang_m: {value: 0.6, source: "assumed: axle to rear of body"}
  mass_kg: {value: 400.0, source: "assumed: trailer, manipulator (~122 kg moving) and base"}
  jackknife_limit_rad: {value: 60.0, unit: deg, source: "assumed: drawbar against the vehicle's rear corner"}
comms:
  radio_range_m: {value: 1.0, unit: mi, source: "ch. 1, 4.2: radio control up to 1 mile"}
  tether_length_m: {value: 100.0, unit: ft, source: "ch. 1, 4.1: 100 ft umbilical cable"}
field_test:   # 4.3 and 3.2
  - {speed_m_per_s: {value: 15.0, unit: mph, source: "4.3"}, grade_rad: {value: 0.0, source: "4.3: level"}, payload_kg: {value: 700.0, unit: lb, source: "4.3"}, kind: observed}
  - {speed_m_per_s: {value: 6.0, unit: mph, source: "4.3"}, grade_rad: {value: 22.0, unit: deg, source: "4.3"}, payload_kg: {value: 500.0, unit: lb, source: "4.3"}, kind: observed}
  - {speed_m_per_s: {value: 5.0, unit: mph, source: "3.2"}, grade_rad: {value: 11.3099, unit: deg, source: "3.2: 20 % grade = atan(0.2)"}, payload_kg: {value: 500.0, unit: lb, source: "3.2"}, kind: requirement}
