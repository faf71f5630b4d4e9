# rl-zoo3 format (see ppo.yml): sb3-contrib's RecurrentPPO, an LSTM policy (memory of the ride so far)
ttb_env/TrainTrackBridge-v0: &lstm-default
  n_envs: 8
  n_timesteps: !!float 2e5
  policy: 'MlpLstmPolicy'
  normalize: "dict(norm_obs=True, norm_reward=True, gamma=0.9)"
  n_steps: 128
  batch_size: 256
  n_epochs: 10
  gamma: 0.9
  gae_lambda: 0.8
  learning_rate: lin_3e-4
  clip_range: 0.2
  ent_coef: 0.0
  use_sde: True
  sde_sample_freq: 4
  policy_kwargs: "dict(net_arch=dict(pi=[64], vf=[64]), lstm_hidden_size=64, log_std_init=-2.0)"
ttb_env/TrainTrackBridge-v1:
  <<: *lstm-default
ttb_env/Line-v1: &lstm-line
  <<: *lstm-default
  n_envs: 16
  n_steps: 256
  batch_size: 512
ttb_env/Line-v2:   # v1 + the surveyed track ahead in the observation
  <<: *lstm-line
ttb_env/Line-v3:   # v2 with 100 m of the survey ahead (the default id)
  <<: *lstm-line
ttb_env/Line-v0:
  <<: *lstm-line
ttb_env/Viaduct-v1:
  <<: *lstm-line
