# Trailer manipulator: prismatic–revolute–revolute (SCARA-like), seed ch. 5–7 and app. B, D.2.
# Every number: {value, source, unit?}. Without `unit` the value is SI (the field name says which).
# "assumed: ..." marks what the seed does not give; override any of it (see README, "Models").
name: trailer_arm
kind: arm
description: >-
  Three-axis manipulator on the towed trailer carrying the laser-ablation soil sampler.
  Joint 1 lifts the arm by a ball screw; joints 2 and 3 turn the upper arm and forearm in the
  horizontal plane through 100:1 harmonic drives (joint 3 then by a timing belt).
gravity_m_per_s2:
  value: [0.0, 0.0, -9.80665]
  source: "B.14: gravity along -z0 (z0 up); trailer level"

joints:
  - name: shoulder
    type: prismatic
    dh:   # table 5.1, row 1: (a0, alpha0, d1, theta1) = (0, 0, d1, 0)
      a_m: {value: 0.0, source: "table 5.1"}
      alpha_rad: {value: 0.0, source: "table 5.1"}
      d_m: {value: 0.0, source: "table 5.1 (d1 is the joint variable)"}
      theta_rad: {value: 0.0, source: "table 5.1"}
    lower: {value: 0.0, source: "5.2: stroke 30 in; assumed: d1 = 0 at the bottom end"}
    upper: {value: 30.0, unit: in, source: "5.2: vertical stroke of 30 inches"}
    link:
      mass_kg:
        value: 57.26
        source: >-
          assumed: chosen so that shoulder + upper arm + forearm + sampler = 121.94 kg, the
          moving mass implied by table 7.1's gravity torque 171.14 oz-in with TR1 = lead/2π
      com_m: {value: [0.10, 0.0, 0.10], source: "assumed: carriage centre near the column"}
      inertia_kg_m2: {value: [2.0, 2.0, 1.5, 0.0, 0.0, 0.0], source: "assumed: steel carriage ~0.5 m"}
    motor: &E0644
      model: Electro-Craft E-0644
      Km_Nm_per_A: {value: 43.84, unit: oz-in/A, source: "table D.3"}
      Kb_V_s_per_rad: {value: 32.4, unit: V/krpm, source: "table D.3"}
      Ra_ohm: {value: 1.5, source: "table D.3 (at 25 C)"}
      La_H: {value: 0.0, source: "assumed: not in table D.3; the seed neglects it (6.11)"}
      J_rotor_kg_m2: {value: 0.0368, unit: oz-in-s2, source: "table D.3"}
      V_max_V: {value: 60.0, source: "table D.3: max. terminal voltage"}
      I_peak_A: {value: 22.0, source: "table D.3: max. pulse current"}
      tau_cont_stall_Nm: {value: 192.0, unit: oz-in, source: "table D.3"}
      tau_peak_Nm: {value: 960.0, unit: oz-in, source: "table D.3"}
      no_load_speed_rad_per_s: {value: 1850.0, unit: rpm, source: "table D.3"}
      damping_Nm_s_per_rad: {value: 2.56, unit: oz-in/krpm, source: "table D.3"}
    transmission:
      kind: ball_screw
      lead_m_per_rev: {value: 0.25, unit: in/rev, source: "5.2, 7.1.1: Thompson ball screw, 1 in dia, lead 0.25 in/rev"}
      J_extra_kg_m2:
        value: 2.93e-4
        source: "assumed: solid steel screw 1 in dia x 36 in (rho 7850): rho*pi*r^4*L/2"
      efficiency: {value: 1.0, source: "assumed: lossless as in (6.18); losses are in the identified friction"}
    friction:   # table 7.1, at the motor shaft
      coulomb_pos_Nm: {value: 119.9266, unit: oz-in, source: "table 7.1"}
      coulomb_neg_Nm: {value: -119.9266, unit: oz-in, source: "table 7.1"}
      viscous_pos_Nm_s_per_rad: {value: 1.39339, unit: oz-in-s/rad, source: "table 7.1"}
      viscous_neg_Nm_s_per_rad: {value: 1.25032, unit: oz-in-s/rad, source: "table 7.1"}
      stiction_Nm: {value: 119.9266, unit: oz-in, source: "table 7.1"}
    encoder_counts_per_rev: {value: 400, source: "5.2: 100 pulses/rev; assumed: x4 quadrature decoding"}

  - name: upper_arm
    type: revolute
    dh:   # table 5.1, row 2: (l1, 180 deg, 0, theta2)
      a_m: {value: 0.20, source: "table 5.1 (l1); assumed: value not given, 0.20 m column to joint-2 axis"}
      alpha_rad: {value: 180.0, unit: deg, source: "table 5.1"}
      d_m: {value: 0.0, source: "table 5.1"}
      theta_rad: {value: 0.0, source: "table 5.1 (theta2 is the joint variable)"}
    lower: {value: -45.0, unit: deg, source: "5.2: upper arm turns 90 deg; assumed: centred on 0"}
    upper: {value: 45.0, unit: deg, source: "5.2: upper arm turns 90 deg; assumed: centred on 0"}
    link:
      mass_kg: {value: 30.0, source: "assumed: 6061-T6 arm 0.6 m with the forearm motor (7.5 lb) and harmonic drive"}
      com_m: {value: [0.28, 0.012, 0.03], source: "assumed: near mid-span of l2, drive offset"}
      inertia_kg_m2: {value: [0.12, 0.95, 0.95, 0.0, 0.01, 0.0], source: "assumed: box 0.6 x 0.15 x 0.12 m"}
    motor: *E0644
    transmission:
      kind: harmonic_drive
      ratio: {value: 100.0, source: "5.2, 6.3.1: 100:1 harmonic drive"}
      J_extra_kg_m2: {value: 2.0e-5, source: "assumed: wave generator of a 100:1 unit this size"}
      efficiency: {value: 1.0, source: "assumed: lossless as in (6.22); losses are in the identified friction"}
    friction:
      coulomb_pos_Nm: {value: 33.5834, unit: oz-in, source: "table 7.1"}
      coulomb_neg_Nm: {value: -39.5694, unit: oz-in, source: "table 7.1"}
      viscous_pos_Nm_s_per_rad: {value: 0.01148, unit: oz-in-s/rad, source: "table 7.1"}
      viscous_neg_Nm_s_per_rad: {value: 0.10179, unit: oz-in-s/rad, source: "table 7.1"}
      stiction_Nm: {value: 36.5764, unit: oz-in, source: "table 7.1"}
    encoder_counts_per_rev: {value: 400, source: "5.2: 100 pulses/rev; assumed: x4 quadrature decoding"}

  - name: forearm
    type: revolute
    dh:   # table 5.1, row 3: (l2, 0, 0, theta3)
      a_m: {value: 0.60, source: "table 5.1 (l2); assumed: value not given"}
      alpha_rad: {value: 0.0, source: "table 5.1"}
      d_m: {value: 0.0, source: "table 5.1"}
      theta_rad: {value: 0.0, source: "table 5.1 (theta3 is the joint variable)"}
    lower: {value: -130.0, unit: deg, source: "5.2: forearm turns 260 deg; assumed: centred on 0"}
    upper: {value: 130.0, unit: deg, source: "5.2: forearm turns 260 deg; assumed: centred on 0"}
    link:
      mass_kg: {value: 12.0, source: "assumed: 6061-T6 forearm 0.45 m with sampler mount"}
      com_m: {value: [0.20, -0.008, 0.02], source: "assumed"}
      inertia_kg_m2: {value: [0.03, 0.22, 0.22, 0.0, 0.004, 0.0], source: "assumed: box 0.45 x 0.1 x 0.1 m"}
    motor:
      model: Electro-Craft E-0642
      Km_Nm_per_A: {value: 11.84, unit: oz-in/A, source: "table D.3"}
      Kb_V_s_per_rad: {value: 8.7, unit: V/krpm, source: "table D.3"}
      Ra_ohm: {value: 0.34, source: "table D.3 (at 25 C)"}
      La_H: {value: 0.0, source: "assumed: not in table D.3; the seed neglects it (6.11)"}
      J_rotor_kg_m2: {value: 0.0142, unit: oz-in-s2, source: "table D.3"}
      V_max_V: {value: 60.0, source: "table D.3: max. terminal voltage"}
      I_peak_A: {value: 40.0, source: "table D.3: max. pulse current"}
      tau_cont_stall_Nm: {value: 94.0, unit: oz-in, source: "table D.3"}
      tau_peak_Nm: {value: 480.0, unit: oz-in, source: "table D.3"}
      no_load_speed_rad_per_s: {value: 4800.0, unit: rpm, source: "table D.3"}
      damping_Nm_s_per_rad: {value: 1.6, unit: oz-in/krpm, source: "table D.3"}
    transmission:
      kind: harmonic_drive
      ratio: {value: 100.0, source: "5.2, 7.1.1: 100:1 harmonic drive"}
      belt_ratio: {value: 1.0, source: "assumed: 7.1.1 gives 100 in all for joint 3, so the belt is 1:1"}
      J_extra_kg_m2: {value: 1.5e-5, source: "assumed: wave generator of a smaller 100:1 unit"}
      efficiency: {value: 1.0, source: "assumed: lossless as in (6.22); losses are in the identified friction"}
    friction:
      coulomb_pos_Nm: {value: 73.8532, unit: oz-in, source: "table 7.1"}
      coulomb_neg_Nm: {value: -73.0379, unit: oz-in, source: "table 7.1"}
      viscous_pos_Nm_s_per_rad: {value: 0.36471, unit: oz-in-s/rad, source: "table 7.1"}
      viscous_neg_Nm_s_per_rad: {value: 0.47155, unit: oz-in-s/rad, source: "table 7.1"}
      stiction_Nm: {value: 73.4455, unit: oz-in, source: "table 7.1"}
    encoder_counts_per_rev: {value: 400, source: "5.2: 100 pulses/rev; assumed: x4 quadrature decoding"}

tool:
  name: laser_ablation_sampler
  tip_m: {value: [0.45, 0.0, 0.35], source: "(5.6): tip at [l3, 0, l4] in frame 3; assumed: l3 = 0.45 m, l4 = 0.35 m (z3 points down)"}
  mass_kg: {value: 50.0, unit: lb, source: "B.2: soil sampler, a total mass of 50 lbs, rigidly mounted to the last link"}
  com_m: {value: [0.45, 0.0, 0.175], source: "assumed: over the tip, half way down"}
  inertia_kg_m2: {value: [0.288, 0.288, 0.113, 0.0, 0.0, 0.0], source: "assumed: cylinder r = 0.1 m, h = 0.35 m"}
payload:
  default_kg: {value: 0.0, source: "assumed: nothing beyond the sampler"}
  capacity_kg:
    value: 50.0
    unit: lb
    source: >-
      5.2: capacity of 50 lb at the end of the forearm; assumed: the rating applies to load
      beyond the mounted sampler, whose own mass the link dynamics already carry (B.2)
