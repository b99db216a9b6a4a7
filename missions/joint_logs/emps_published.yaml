# The EMPS benchmark's published IDIM-LS model (symmetric friction with an offset), load side, SI.
# Source: Janot, Gautier & Brunot, "Data Set and Reference Models of EMPS" (2019), section 3.4
# (Script IDIM LS output: M1 95.1089, FV1 203.5034, FC1 20.3935, OF1 -3.1648); the README of
# shared/datasets/real/emps. Used with `planner discrepancy missions/joint_logs/emps.yaml
# --score-model missions/joint_logs/emps_published.yaml`.
load_side:
  mass_kg: 95.1089
  viscous_pos_N_s_per_m: 203.5034
  viscous_neg_N_s_per_m: 203.5034
  coulomb_pos_N: 20.3935
  coulomb_neg_N: 20.3935
  offset_N: -3.1648
