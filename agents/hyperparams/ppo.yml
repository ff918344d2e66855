# PPO on HalfQuadYaw-v1, in rl-zoo3's layout (plain values only).
# Seeds 0 to 4 each give a best model that meets every spec on lab (halfquad sweep, README).
HalfQuadYaw-v1:
  n_timesteps: 400000
  policy: MlpPolicy
  n_envs: 16
  n_steps: 256
  batch_size: 512
  n_epochs: 10
  learning_rate: 0.0003
  gamma: 0.98
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs:
    net_arch: [64, 64]
