# SAC (default algorithm). rl-baselines3-zoo style: one entry per env id, deep-merged over `default`.
default:
  n_timesteps: 50000
  policy: MlpPolicy
  n_envs: 1
  normalize: {norm_obs: true, norm_reward: false}
  learning_rate: 3.0e-4
  buffer_size: 200000
  learning_starts: 1000
  batch_size: 256
  gamma: 0.99
  tau: 0.005
  train_freq: 1
  gradient_steps: 1
  ent_coef: auto
  policy_kwargs: {net_arch: [256, 256]}
  eval: {freq: 5000, episodes: 20}         # validation seeds (training.envs), every `freq` env steps
  checkpoint: {freq: 10000}
  residual:
    scale: 0.3                 # a = clip(a_base + scale * a_residual)
    include_base_action: true  # obs' = [obs, a_base]
    burn_in_steps: 3000        # actor frozen, critic learns the base policy's value
    log_std_init: -1.5         # exploration std of the untrained residual, e^-1.5 ~ 0.22 before tanh
    hyperparams:
      learning_starts: 256     # warm-up with the (zero-mean) residual policy, not uniform noise
dyngrasp/CatchLow-v0: {}
dyngrasp/CatchHigh-v0: {}
dyngrasp/GraspLow-v0: {}
dyngrasp/GraspHigh-v0: {}
