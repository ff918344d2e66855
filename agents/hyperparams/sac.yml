# SAC on HalfQuadYaw-v1, in rl-zoo3's layout (plain values only).
# Use with: python -m rl_zoo3.train --algo sac --env HalfQuadYaw-v1 --gym-packages halfquad_gym \
#           --conf-file agents/hyperparams/sac.yml
HalfQuadYaw-v1:
  n_timesteps: 300000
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
  ent_coef: auto
  policy_kwargs:
    net_arch: [64, 64]
