# Small sinusoids in all six DOFs about a pose where the paper design is well conditioned
# (1/kappa about 0.009, near the best of its actuator box): o2 = (-0.494, -0.022, 0.407) m,
# 22.9 deg of pitch. A few millimetres and a fraction of a degree already swing the cranks by
# +-5 deg: the design is far from isotropic. 1,000 steps; feasible throughout.
# Frequencies [Hz]; translations [m] and rotations [deg] from the neutral pose, which is given
# from home (offset [m], roll/pitch/yaw [deg]).
duration: 9.99
step: 0.01
sinusoids:
  neutral: {offset: [-0.494, -0.022, 0.078], rpy_deg: [-0.16, 22.9, 0.79]}
  surge: {amplitude: 0.003, frequency: 0.7}
  sway: {amplitude: 0.003, frequency: 0.5}
  heave: {amplitude: 0.003, frequency: 0.9}
  roll: {amplitude_deg: 0.2, frequency: 0.6}
  pitch: {amplitude_deg: 0.2, frequency: 0.8}
  yaw: {amplitude_deg: 0.2, frequency: 0.4}
