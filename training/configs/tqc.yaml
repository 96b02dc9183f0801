# TQC (sb3-contrib, optional). rl-baselines3-zoo style: one entry per env id, deep-merged over `default`.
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
  top_quantiles_to_drop_per_net: 2
  policy_kwargs: {net_arch: [256, 256], n_critics: 2}
  eval: {freq: 5000, episodes: 20}
  checkpoint: {freq: 10000}
  ent_coef: auto
  residual:
    # SAC's measured settings (sac.yaml): the expert's successes survive exploration of ~0.01 action
    # units in the collide/roll phases only; the pre-gate settings (scale 0.3, every phase) gave 0/300
    scale: 0.1
    phases: [1, 2]
    include_base_action: true
    burn_in_steps: 3000
    log_std_init: -2.3
    action_penalty: 1.0
    hyperparams:
      learning_starts: 256
      ent_coef: auto_0.01
dyngrasp/CatchLow-v0: {}
dyngrasp/GraspLow-v0: {}
