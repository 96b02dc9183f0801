# PPO. rl-baselines3-zoo style: one entry per env id, deep-merged over `default`.
default:
  n_timesteps: 200000
  policy: MlpPolicy
  n_envs: 1
  normalize: {norm_obs: true, norm_reward: false}
  learning_rate: 3.0e-4
  n_steps: 2048
  batch_size: 64
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: {net_arch: {pi: [256, 256], vf: [256, 256]}}
  eval: {freq: 10000, episodes: 20}
  checkpoint: {freq: 20480}
  residual:
    scale: 0.3
    include_base_action: true
    burn_in_steps: 4096        # value function only for the first two rollouts
    log_std_init: -1.5
dyngrasp/CatchLow-v0: {}
dyngrasp/GraspLow-v0: {}
