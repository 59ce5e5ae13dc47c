# The paper design's RRS link lengths d1 and d2 on a 4 x 4 grid, at a coarse voxel (16
# variants, a few minutes on 2 cores): how much workspace each pair gives, how much of its
# actuator box assembles, how far the paper's procedure misses, and the conditioning.
name: links
base: ../paper.yaml
sampler: grid
parameters:
  geometry.d1: {min: 0.5, max: 0.8, points: 4}
  geometry.d2: {min: 0.9, max: 1.3, points: 4}
fidelity: {voxel: 0.06}
metrics: [volume, assembled_fraction, paper_missed_fraction, gci, heave_range]
pareto: [volume, gci]
