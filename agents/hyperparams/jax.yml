# The JAX engine's recipes (halfquad train --engine jax): rejax's fields, one section per algorithm.
# n_timesteps and eval_freq count environment steps; eval_freq is also the length of one compiled chunk.
# PPO keeps SB3's recipe (agents/hyperparams/ppo.yml: rollouts of 256 steps, minibatches of 512, 10 epochs,
# SB3's tanh MLP and gradient clip) with 32 envs instead of 16 and 983 040 steps instead of 400 000 (40
# chunks of 3 iterations of 8 192): chosen on the validation suite over seeds 100 to 104
# (benchmarks/tune_jax_recipe.py; docs/results/training-studies.md), where SB3's own recipe left seeds below spec.
# Its actor is averaged over 100 000 steps (average_steps), chosen on the same seeds for the fewest steps to
# the stop at spec (python benchmarks/tune_jax_recipe.py --rank steps): a median of 417 792 steps, against
# 811 008 without the average and 835 584, 466 944 and 516 096 over 20 000, 50 000 and 200 000 steps.
# A rate decaying to 0 (learning_rate: lin_0.001 or lin_0.0015, on seeds 100 to 119) and a narrower first spread
# (log_std_init, on 100 to 109) were tried and not kept: the decay left late-starting seeds below spec, the
# narrower spread started later (the same study).
ppo:
  n_timesteps: 983040
  eval_freq: 24576
  num_envs: 32
  num_steps: 256
  num_minibatches: 16
  num_epochs: 10
  learning_rate: 0.0003
  gamma: 0.98
  gae_lambda: 0.95
  clip_eps: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  agent_kwargs: {hidden_layer_sizes: [64, 64], activation: tanh}
  average_steps: 100000
# SAC and TD3 mirror sac.yml and td3.yml where rejax has the same knob.  A rejax iteration steps num_envs
# envs once and then takes num_epochs gradient steps: 16 envs and 2 epochs is SB3's 4 envs, train_freq 4 and
# gradient_steps 2 (2 updates per 16 environment steps; TD3's iteration is policy_delay = 2 such steps).
# The engine samples the replay buffer as SB3 does,
# uniformly with replacement (agents.training.jax_engine.uniform_replay), at a cost that does not grow with the buffer
# (rejax's own sampler draws without replacement over the whole buffer: 370 steps/s for SAC at 100 000
# transitions against 8 100; python benchmarks/bench_replay.py).  SAC keeps sac.yml's buffer and steps,
# stores the time limit as SB3 does (bootstrap_timeouts: the critic's target bootstraps through it) and
# averages its actor over 20 000 steps (average_steps), chosen on the validation suite over seeds 100 to 104
# (python benchmarks/tune_jax_recipe.py --algo sac; docs/results/training-studies.md): its final models passed 49, 42, 40,
# 48 and 47 of 52, against 48, 48, 48, 39 and 48 without the average, and 45, 32, 47, 44 and 47 with
# rejax's terminal time limit.  rejax's TD3 networks are 64 x 64 (its create_agent fixes them).
sac:
  n_timesteps: 300000
  eval_freq: 20000
  num_envs: 16
  num_epochs: 2
  learning_rate: 0.001
  buffer_size: 100000
  fill_buffer: 2000
  batch_size: 256
  polyak: 0.98
  gamma: 0.98
  hidden_layer_sizes: [64, 64]
  agent_kwargs: {activation: relu}
  bootstrap_timeouts: true
  average_steps: 20000
# TD3: td3.yml's knobs, with exploration noise 0.2 (not 0.1), 300 000 steps and 20 000 transitions, and its
# actor averaged over 20 000 steps (average_steps), chosen on the validation suite over seeds 100 to 104
# (python benchmarks/tune_jax_recipe.py --algo td3; docs/results/training-studies.md): its final models passed 44, 52, 48, 51
# and 44 of 52, against 47, 46, 41, 48 and 45 without the average; bootstrapping through the time limit
# (bootstrap_timeouts, which SAC's recipe turns on) did not help TD3 (36, 45, 41, 48, 42; averaged 35, 44,
# 46, 51, 41), so it is off.
td3:
  n_timesteps: 300000
  eval_freq: 20000
  num_envs: 16
  num_epochs: 2
  learning_rate: 0.001
  buffer_size: 20000
  fill_buffer: 2000
  batch_size: 256
  polyak: 0.98
  gamma: 0.98
  exploration_noise: 0.2
  average_steps: 20000
  actor_kwargs: {activation: relu}
  critic_kwargs: {activation: relu}
