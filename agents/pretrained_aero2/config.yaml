algo: ppo
timesteps: 50000
seed: 0
profile: aero2-randomized
n_envs: 16
dt: 0.02
reference: random_steps
device: cpu
eval_freq: 5000
checkpoint_freq: 40000
threads: 1
wall_s: 29.078418731689453
out: runs
run_dir: ''
hyperparams:
  n_timesteps: 400000
  policy: MlpPolicy
  n_envs: 16
  n_steps: 256
  batch_size: 512
  n_epochs: 10
  learning_rate: 0.0001
  gamma: 0.98
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs:
    net_arch:
    - 64
    - 64
env_id: HalfQuadYaw-v1
select_on: validation
validation_plants: 20
disturbance: null
reward_weights:
  hold: 0.25
  overshoot: 0.1
  late: 1.0
average_steps: 20000
action_history: 8
init: "pretrained-aero2 as shipped before this fine-tune (in the repository's history)"
engine: sb3
version: 10
