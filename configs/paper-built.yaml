# The paper's design (configs/paper.yaml) built with plausible hardware: joint stops, solid
# links, a chair and a floor (DESIGN.md s.8). Every value in `constraints` is ours.
# SI units: metres; angles in degrees only in fields whose names end in _deg.
name: paper-built

geometry:
  # Circumradii of the platform triangles. Paper Section 8: E1 = 1.2/sqrt3, E2 = e1 = 0.8/sqrt3,
  # e2 = 0.6/sqrt3 (Section 7 gives the same as side lengths 1.20, 0.80, 0.60 m).
  E1: 0.6928203230275509   # outer base {n10}            (paper)
  e1: 0.4618802153517006   # outer platform {n11}        (paper)
  E2: 0.4618802153517006   # inner base {n20} = e1       (paper)
  e2: 0.3464101615137754   # inner platform {n21}        (paper)
  # Link lengths of the RRS legs. The paper gives none: ours, chosen so that the whole
  # actuator box assembles with margin from the fold and the Section 8 pose is reachable.
  d1: 0.6                  # lower link A_1j -> C_1j     (assumption)
  d2: 1.1                  # upper link C_1j -> B_1j     (assumption)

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

dynamics:
  # Paper Section 8 (as printed; the subscripts are garbled, DESIGN.md s.9 pairs each mass
  # with its inertia). Inertia diagonals about the mass centre, in each body's frame.
  outer_platform: {mass: 112.47, inertia: [1.14, 1.14, 2.16]}    # with the inner base (paper)
  chair: {mass: 48.54, inertia: [0.83, 0.83, 1.64]}              # chair platform      (paper)
  rrs_lower: {mass: 47.62, inertia: [6.052, 6.052, 0.037]}       # each lower link     (paper)
  rrs_upper: {mass: 12.54, inertia: [6.052, 6.052, 0.037]}       # each upper link     (paper)
  spr_cylinder: {mass: 12.54, inertia: [2.886, 2.886, 0.004]}    # each cylinder       (paper)
  spr_piston: {mass: 9.75, inertia: [6.052, 6.052, 0.037]}       # each piston         (paper)
  spr_cylinder_com: 0.3   # r_l2, A_2j to the cylinder's mass centre [m]   (assumption)
  spr_piston_com: 0.3     # r_u2, the piston's mass centre to B_2j [m]     (assumption)
  gravity: 9.81
  # The paper's Section 8 workload on the chair at o2, in {n10}: used for actuator sizing.
  workload: {force: [-20.0, -30.0, -60.0], torque: [-30.0, -30.0, 100.0]}
  # Sizing: worst case over directions of 0.5 g and 100 deg/s^2 together (ours).
  peak_acceleration: {linear: 4.905, angular_deg: 100.0}

constraints:
  rrs_spherical_max_deg: 35.0   # spherical joints B_1j tilt at most 35 deg from home
  spr_spherical_max_deg: 35.0   # spherical joints A_2j likewise
  link_radius:
    rrs_lower: 0.04             # RRS lower and upper links: tubes of radius 4 cm
    rrs_upper: 0.04
    spr_cylinder: 0.05          # SPR cylinders 5 cm, pistons 3.5 cm
    spr_piston: 0.035
  cylinder_length: 0.6          # each SPR cylinder, from A_2j (the piston: 0.9 m, r max less it)
  chair:                        # a seat 0.6 x 0.6 m, 0.8 m tall, standing on {n21}
    size: [0.6, 0.6, 0.8]
    offset: [0.0, 0.0, 0.4]
  floor_z: 0.0                  # nothing that moves goes below the base plane
