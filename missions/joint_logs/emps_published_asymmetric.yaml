# The EMPS benchmark's asymmetric-friction IDIM-LS model, load side, SI (no offset: with
# asymmetric Coulomb levels it is not separable from them).
# Source: Janot, Gautier & Brunot (2019), section 4.2 (Script IDIM LS Asym Fric output:
# M1 95.1540, FV1p 166.7061, FC1p 20.1440, FV1m 240.4236, FC1m 20.6277).
load_side:
  mass_kg: 95.1540
  viscous_pos_N_s_per_m: 166.7061
  viscous_neg_N_s_per_m: 240.4236
  coulomb_pos_N: 20.1440
  coulomb_neg_N: 20.6277
