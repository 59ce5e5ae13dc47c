# The paper design with leg 2's inner stroke shortened by 20 % (r_22 in [1.0, 1.4] m instead of
# [1.0, 1.5] m): the machine keeps its mirror symmetry x -> -x (leg 2 lies on that plane) but
# loses its three-fold symmetry, and so does its workspace.
# SI units: metres; angles in degrees only in fields whose names end in _deg.
name: short-leg

geometry:
  E1: 0.6928203230275509   # outer base {n10}            (paper)
  e1: 0.4618802153517006   # outer platform {n11}        (paper)
  E2: 0.4618802153517006   # inner base {n20} = e1       (paper)
  e2: 0.3464101615137754   # inner platform {n21}        (paper)
  d1: 0.6                  # lower link A_1j -> C_1j     (as configs/paper.yaml)
  d2: 1.1                  # upper link C_1j -> B_1j     (as configs/paper.yaml)

limits:
  theta_deg: [95.0, 125.0]              # (paper Section 7)
  r: [[1.0, 1.5], [1.0, 1.4], [1.0, 1.5]]  # legs 1, 2, 3: leg 2 shortened by 20 %

home:
  theta_deg: [110.0, 110.0, 110.0]
  r: [1.25, 1.25, 1.25]

mounting: below

sweep:
  theta_step_deg: 5.0   # paper Section 7
  r_step: 0.05          # paper Section 7
  voxel: 0.02

maps:
  euler_xyx_deg: [0.0, 10.0, 0.0]
