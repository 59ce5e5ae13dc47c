# Long lower links: the paper design with d1 = d2 = 1.0 m. A fold of the outer 3-RRS cuts
# its actuator box, so part of the box does not assemble on the home branch (DESIGN.md s. 6).
# Otherwise the values of Hu, Zhang & Yu (J. Mech. Sci. Tech. 2016), Sections 7 and 8.
# SI units: metres; angles in degrees only in fields whose names end in _deg.
name: long-links

geometry:
  # Circumradii of the platform triangles. Paper Section 8: E1 = 1.2/sqrt3, E2 = e1 = 0.8/sqrt3,
  # e2 = 0.6/sqrt3 (Section 7 gives the same as side lengths 1.20, 0.80, 0.60 m).
  E1: 0.6928203230275509   # outer base {n10}            (paper)
  e1: 0.4618802153517006   # outer platform {n11}        (paper)
  E2: 0.4618802153517006   # inner base {n20} = e1       (paper)
  e2: 0.3464101615137754   # inner platform {n21}        (paper)
  # Link lengths of the RRS legs (the paper gives none). Long links: a fold cuts the box.
  d1: 1.0                  # lower link A_1j -> C_1j     (assumption: long links)
  d2: 1.0                  # upper link C_1j -> B_1j     (assumption: long links)

limits:
  theta_deg: [95.0, 125.0]  # actuated revolute angle theta_j1, Eq. (14)   (paper Section 7)
  r: [1.0, 1.5]             # actuated SPR leg length r_2j, Eq. (15)       (paper Section 7)

home:
  # Mid-range actuators: the level, centred home pose (assumption; the paper names none).
  theta_deg: [110.0, 110.0, 110.0]
  r: [1.25, 1.25, 1.25]

# The inner 3-SPR hangs below the outer platform, so the chair sits inside the outer mechanism
# (needed for the paper's Section 8 pose, terminal z = 0.45 m).
mounting: below

sweep:
  theta_step_deg: 5.0   # paper Section 7
  r_step: 0.05          # paper Section 7
  voxel: 0.02           # dense workspace voxel edge [m] (ours; --voxel overrides)

maps:
  # Terminal orientation of the task-space singularity maps, XYX angles (Eq. 3c). Not the
  # level chair: with E2 = e1 it can only sit on the z axis, which has no area to map.
  euler_xyx_deg: [0.0, 10.0, 0.0]
