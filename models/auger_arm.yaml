# Auger arm on the guide vehicle: prismatic–prismatic–revolute, seed ch. 8 and app. E.
# Frame {0}: z0 horizontal along the travel of joint 1, y0 pointing DOWN (8.13 puts gravity on
# joint 2, whose axis z2 = -y0), so the tool tip (8.6) is [l1, l3 + l4 - d2, d1] and its depth
# grows with y. The seed names no motors for this arm: the ones here are assumed (Electro-Craft
# E-0642, table D.3, so that the ratings are real ones) and meant to be overridden.
name: auger_arm
kind: arm
description: >-
  Cartesian sampling arm carried on the guide vehicle: joint 1 moves horizontally across the
  three tool positions, joint 2 vertically down to 140 mm below ground, joint 3 turns the
  screw-type arm end that threads the auger tools on and drills.
gravity_m_per_s2:
  value: [0.0, 9.80665, 0.0]
  source: "8.13: G = [0, (m2+m3) g, 0], gravity along -z2 = +y0"

joints:
  - name: horizontal
    type: prismatic
    dh:   # table 8.1 row 1: (0, 0, d1, 0)
      a_m: {value: 0.0, source: "table 8.1"}
      alpha_rad: {value: 0.0, source: "table 8.1"}
      d_m: {value: 0.0, source: "table 8.1 (d1 is the joint variable)"}
      theta_rad: {value: 0.0, source: "table 8.1"}
    lower: {value: 0.0, source: "8.1; assumed: d1 = 0 at one end"}
    upper: {value: 370.0, unit: mm, source: "8.1: maximum horizontal travel 14.6 in (370 mm)"}
    link:
      mass_kg: {value: 6.0, source: "assumed: carriage with bearings, the vertical axis' rails"}
      com_m: {value: [0.05, 0.0, 0.0], source: "assumed"}
      inertia_kg_m2: {value: [0.05, 0.05, 0.05, 0.0, 0.0, 0.0], source: "assumed"}
    motor: &E0642
      model: Electro-Craft E-0642 (assumed)
      Km_Nm_per_A: {value: 11.84, unit: oz-in/A, source: "assumed: table D.3 E-0642"}
      Kb_V_s_per_rad: {value: 8.7, unit: V/krpm, source: "assumed: table D.3 E-0642"}
      Ra_ohm: {value: 0.34, source: "assumed: table D.3 E-0642"}
      La_H: {value: 0.0, source: "assumed: neglected as in (6.11)"}
      J_rotor_kg_m2: {value: 0.0142, unit: oz-in-s2, source: "assumed: table D.3 E-0642"}
      V_max_V: {value: 60.0, source: "assumed: table D.3 E-0642"}
      I_peak_A: {value: 40.0, source: "assumed: table D.3 E-0642"}
      tau_cont_stall_Nm: {value: 94.0, unit: oz-in, source: "assumed: table D.3 E-0642"}
      tau_peak_Nm: {value: 480.0, unit: oz-in, source: "assumed: table D.3 E-0642"}
      no_load_speed_rad_per_s: {value: 4800.0, unit: rpm, source: "assumed: table D.3 E-0642"}
      damping_Nm_s_per_rad: {value: 1.6, unit: oz-in/krpm, source: "assumed: table D.3 E-0642"}
    transmission:
      kind: ball_screw
      lead_m_per_rev: {value: 5.0, unit: mm/rev, source: "table E.1: ball screw 16 mm dia, lead 5 mm"}
      J_extra_kg_m2: {value: 3.6e-5, source: "assumed: steel screw 16 mm x 722 mm (table E.1): rho*pi*r^4*L/2"}
      efficiency: {value: 1.0, source: "assumed: lossless; losses in friction"}
    friction:
      coulomb_pos_Nm: {value: 0.05, source: "assumed: preloaded nut and bellows, not identified"}
      coulomb_neg_Nm: {value: -0.05, source: "assumed: symmetric"}
      viscous_pos_Nm_s_per_rad: {value: 2.0e-4, source: "assumed"}
      viscous_neg_Nm_s_per_rad: {value: 2.0e-4, source: "assumed"}
      stiction_Nm: {value: 0.06, source: "assumed: 20 % above Coulomb"}
    encoder_counts_per_rev: {value: 400, source: "assumed: as the trailer arm (100 ppr, x4)"}

  - name: vertical
    type: prismatic
    dh:   # table 8.1 row 2: (l1, 90 deg, d2, 0)
      a_m: {value: 0.15, source: "table 8.1 (l1); assumed: value not given"}
      alpha_rad: {value: 90.0, unit: deg, source: "table 8.1"}
      d_m: {value: 0.0, source: "table 8.1 (d2 is the joint variable)"}
      theta_rad: {value: 0.0, source: "table 8.1"}
    lower: {value: 0.0, source: "8.1; assumed: d2 = 0 at the lowest point"}
    upper: {value: 330.0, unit: mm, source: "8.1: maximum vertical travel 13.0 in (330 mm)"}
    link:
      mass_kg: {value: 4.5, source: "assumed: slide with the joint-3 motor and harmonic drive"}
      com_m: {value: [0.0, 0.0, 0.1], source: "assumed"}
      inertia_kg_m2: {value: [0.03, 0.03, 0.01, 0.0, 0.0, 0.0], source: "assumed"}
    motor: *E0642
    transmission:
      kind: ball_screw
      lead_m_per_rev: {value: 5.0, unit: mm/rev, source: "table E.1: ball screw 16 mm dia, lead 5 mm"}
      J_extra_kg_m2: {value: 2.5e-5, source: "assumed: steel screw 16 mm x 494 mm (table E.1)"}
      efficiency: {value: 1.0, source: "assumed: lossless; losses in friction"}
    friction:
      coulomb_pos_Nm: {value: 0.05, source: "assumed: not identified"}
      coulomb_neg_Nm: {value: -0.05, source: "assumed: symmetric"}
      viscous_pos_Nm_s_per_rad: {value: 2.0e-4, source: "assumed"}
      viscous_neg_Nm_s_per_rad: {value: 2.0e-4, source: "assumed"}
      stiction_Nm: {value: 0.06, source: "assumed: 20 % above Coulomb"}
    encoder_counts_per_rev: {value: 400, source: "assumed: as the trailer arm (100 ppr, x4)"}

  - name: spindle
    type: revolute
    continuous: true
    dh:   # table 8.1 row 3: (0, 0, -l3, theta3)
      a_m: {value: 0.0, source: "table 8.1"}
      alpha_rad: {value: 0.0, source: "table 8.1"}
      d_m: {value: -0.10, source: "table 8.1 (-l3); assumed: l3 = 0.10 m"}
      theta_rad: {value: 0.0, source: "table 8.1 (theta3 is the joint variable)"}
    lower: {value: -1.0e4, source: "assumed: continuous rotation for threading and drilling; bound for numerics only"}
    upper: {value: 1.0e4, source: "assumed: continuous rotation for threading and drilling; bound for numerics only"}
    link:
      mass_kg: {value: 0.8, source: "assumed: screw-type arm end and shaft"}
      com_m: {value: [0.0, 0.0, -0.1], source: "assumed: on the spindle axis"}
      inertia_kg_m2: {value: [0.003, 0.003, 2.0e-4, 0.0, 0.0, 0.0], source: "assumed: steel shaft 20 mm x 0.3 m"}
    motor: *E0642
    transmission:
      kind: harmonic_drive
      ratio: {value: 50.0, source: "8.2.1: a harmonic drive on joint 3; assumed: ratio 50:1"}
      J_extra_kg_m2: {value: 1.0e-5, source: "assumed: wave generator"}
      efficiency: {value: 1.0, source: "assumed: lossless; losses in friction"}
    friction:
      coulomb_pos_Nm: {value: 0.12, source: "assumed: harmonic drive no-load torque, not identified"}
      coulomb_neg_Nm: {value: -0.12, source: "assumed: symmetric"}
      viscous_pos_Nm_s_per_rad: {value: 1.0e-4, source: "assumed"}
      viscous_neg_Nm_s_per_rad: {value: 1.0e-4, source: "assumed"}
      stiction_Nm: {value: 0.14, source: "assumed: ~20 % above Coulomb"}
    encoder_counts_per_rev: {value: 400, source: "assumed: as the trailer arm (100 ppr, x4)"}

tool:
  name: auger_sampling_tool
  tip_m: {value: [0.0, 0.0, -0.45], source: "8.6: tip at [0, 0, -l4] in frame 3; assumed: l4 = 0.45 m (arm end + 1 in wood-bit auger)"}
  mass_kg: {value: 0.9, source: "assumed: 1 in wood bit with aluminium tube and nut end (8.2.2)"}
  com_m: {value: [0.0, 0.0, -0.32], source: "assumed"}
  inertia_kg_m2: {value: [0.004, 0.004, 1.0e-4, 0.0, 0.0, 0.0], source: "assumed"}
payload:
  default_kg: {value: 0.3, source: "assumed: soil held in the auger's tube"}
  capacity_kg: {value: 20.0, unit: lb, source: "8.1: load capacity of 20 lbs (9.0 kg)"}
