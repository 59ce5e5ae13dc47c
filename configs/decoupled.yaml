# The paper design with its inner base raised 0.3 m above the outer platform (on a column
# fixed to {n11}). With the inner base in the plane of the outer platform (the paper's) both
# modules' constraint forces lie in that plane, and the level home is a rank-3 singularity:
# the chair cannot surge or sway without tilting. Raised, the constraint forces of the two
# modules no longer share a plane: at home the chair surges, sways, heaves, rolls and pitches
# (rank 5; yaw still missing), and the level chair moves sideways within the limits.
# SI units: metres; angles in degrees only in fields whose names end in _deg.
name: decoupled

geometry:
  E1: 0.6928203230275509   # outer base {n10}            (paper)
  e1: 0.4618802153517006   # outer platform {n11}        (paper)
  E2: 0.4618802153517006   # inner base {n20}            (paper size)
  e2: 0.3464101615137754   # inner platform {n21}        (paper)
  d1: 0.6                  # lower link A_1j -> C_1j     (as configs/paper.yaml)
  d2: 1.1                  # upper link C_1j -> B_1j     (as configs/paper.yaml)
  inner_base:
    offset_z: 0.3          # {n20} 0.3 m above {n11}     (this design)
    twist_deg: 0.0

limits:
  theta_deg: [95.0, 125.0]  # actuated revolute angle theta_j1, Eq. (14)   (paper Section 7)
  r: [1.0, 1.5]             # actuated SPR leg length r_2j, Eq. (15)       (paper Section 7)

home:
  theta_deg: [110.0, 110.0, 110.0]
  r: [1.25, 1.25, 1.25]

mounting: below

sweep:
  theta_step_deg: 5.0   # paper Section 7
  r_step: 0.05          # paper Section 7
  voxel: 0.02

maps:
  # The level chair has area to map on this design; the tilted default is kept so that the
  # maps compare with the paper design's.
  euler_xyx_deg: [0.0, 10.0, 0.0]
