algo: td3
timesteps: 200000
seed: 4
profile: lab
n_envs: 4
dt: 0.02
reference: random_steps
device: cpu
eval_freq: 5000
checkpoint_freq: 0
threads: 1
wall_s: 280.76167011260986
out: runs
run_dir: ""
hyperparams:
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
    net_arch:
    - 256
    - 256
env_id: HalfQuadYaw-v1
version: 3
