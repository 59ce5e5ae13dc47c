# Paper Section 8: from rest at the start pose, X, Y, Z of o2 at constant accelerations and the
# XYX angles held, under the paper's workload; 4 s at 0.01 s. On the bundled paper design the
# path leaves the actuator limits within the first second (wscli motion says where and why).
duration: 4.0
step: 0.01
constant_acceleration:
  start: {position: [-0.19, 0.16, 0.45], euler_xyx_deg: [5.8, 10.2, 2.6]}
  velocity: {linear: [0.0, 0.0, 0.0], euler_xyx_deg: [0.0, 0.0, 0.0]}      # [m/s], [deg/s]
  acceleration: {linear: [-0.015, 0.015, -0.02], euler_xyx_deg: [0.0, 0.0, 0.0]}  # [m/s^2], [deg/s^2]
workload: {force: [-20.0, -30.0, -60.0], torque: [-30.0, -30.0, 100.0]}   # on the chair at o2, {n10}
