# TD3 on HalfQuadYaw-v1, in rl-zoo3's layout (plain values only).
# Seeds 0 to 4 each give a best model that meets every spec on lab (halfquad sweep, README).
HalfQuadYaw-v1:
  n_timesteps: 200000
  policy: MlpPolicy
  n_envs: 4
  learning_rate: 0.001
  buffer_size: 100000
  learning_starts: 2000
  batch_size: 256
  tau: 0.02
  gamma: 0.98
  train_freq: 4
  gradient_steps: 2
  noise_type: normal
  noise_std: 0.1
  policy_kwargs:
    net_arch: [256, 256]
