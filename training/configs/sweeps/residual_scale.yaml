# dyngrasp sweep training/configs/sweeps/residual_scale.yaml --out runs/sweep_scale
# Residual SAC on CatchLow `hard`: the residual's authority (sac.yaml ships 0.01) against 3 seeds.
# 3 x 3 = 9 trials of 50k env steps (~25 min each on one core) and 100 test episodes each.
env: dyngrasp/CatchLow-v0
algo: sac
residual: true
base: expert
randomization: hard
steps: 50000
grid:
  seed: [0, 1, 2]
  residual.scale: [0.01, 0.03, 0.1]
test_episodes: 100
cpus_per_trial: 1
max_failures: 2
