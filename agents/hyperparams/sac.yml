# rl-zoo3 format (see ppo.yml)
ttb_env/TrainTrackBridge-v0: &sac-default
  n_envs: 1
  n_timesteps: !!float 5e4
  policy: 'MlpPolicy'
  normalize: "dict(norm_obs=True, norm_reward=False)"
  learning_starts: 1000
  buffer_size: 200000
  batch_size: 256
  gamma: 0.98
  tau: 0.02
  train_freq: 4
  gradient_steps: 2
  learning_rate: !!float 7.3e-4
  ent_coef: 'auto'
  policy_kwargs: "dict(net_arch=[128, 128], log_std_init=-2.0)"
ttb_env/FullCarComfort-v0:
  <<: *sac-default
ttb_env/PaperCar-v0:
  <<: *sac-default
ttb_env/Line-v1: &sac-line
  <<: *sac-default
  n_envs: 8
  n_timesteps: !!float 5e4
  # tune.py --algo sac --residual skyhook --timesteps 20000 (validation seeds only; docs/training.md): the best
  # of the 3 trials that finished (trial 2; -0.2 % against skyhook on validation), with --residual-scale 0.2;
  # TQC takes SAC's tuned values (not tuned on its own)
  learning_starts: 1000
  batch_size: 256
  gamma: 0.98
  tau: 0.005
  train_freq: 1             # per vector step: 8 env steps
  gradient_steps: 1
  learning_rate: !!float 5.52e-4
  policy_kwargs: "dict(net_arch=[128, 128], log_std_init=-1.49)"
ttb_env/Line-v2:   # v1 + the surveyed track ahead in the observation
  <<: *sac-line
ttb_env/Line-v3:   # v2 with 100 m of the survey ahead (the default id)
  <<: *sac-line
ttb_env/Line-v0:
  <<: *sac-line
# from scratch with force actions and the passive twin (train.py's defaults without --residual): a linear actor, as
# PPO's :force entry, and gamma 0.99 (docs/training.md, "Force actions"; SAC moved around passive's level there)
"ttb_env/Line-v1:force": &sac-line-force
  <<: *sac-line
  gamma: 0.99
  policy_kwargs: "dict(net_arch=dict(pi=[], qf=[256, 256]), log_std_init=-1.0)"
"ttb_env/Line-v2:force":
  <<: *sac-line-force
"ttb_env/Line-v3:force":
  <<: *sac-line-force
ttb_env/Viaduct-v1:
  <<: *sac-line
ttb_env/TrainTrackBridge-v1:
  <<: *sac-default
ttb_env/FullCarComfort-v1:
  <<: *sac-default
