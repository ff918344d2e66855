algo: sac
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
wall_s: 187.37715816497803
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
  ent_coef: auto
  policy_kwargs:
    net_arch:
    - 64
    - 64
env_id: HalfQuadYaw-v1
version: 3
