algo: sac
timesteps: 300000
seed: 1
profile: lab
n_envs: 4
dt: 0.02
reference: random_steps
device: cpu
eval_freq: 5000
checkpoint_freq: 0
threads: 1
wall_s: 353.088721036911
out: runs
run_dir: ""
hyperparams:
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
    net_arch:
    - 64
    - 64
env_id: HalfQuadYaw-v1
validation: suite
disturbance: null
reward_weights:
  hold: 0.25
average_steps: 20000
version: 5
