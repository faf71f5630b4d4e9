# rl-zoo3 format (see ppo.yml)
ttb_env/TrainTrackBridge-v0: &td3-default
  n_envs: 1
  n_timesteps: !!float 5e4
  policy: 'MlpPolicy'
  normalize: "dict(norm_obs=True, norm_reward=False)"
  learning_starts: 1000
  buffer_size: 200000
  batch_size: 256
  gamma: 0.98
  train_freq: 4
  gradient_steps: 2
  learning_rate: !!float 1e-3
  noise_type: 'normal'
  noise_std: 0.1
  policy_kwargs: "dict(net_arch=[128, 128])"
ttb_env/FullCarComfort-v0:
  <<: *td3-default
ttb_env/PaperCar-v0:
  <<: *td3-default
ttb_env/Line-v1: &td3-line
  <<: *td3-default
  n_envs: 8
  train_freq: 1             # per vector step: 8 env steps
  gradient_steps: 4
ttb_env/Line-v2:   # v1 + the surveyed track ahead in the observation
  <<: *td3-line
ttb_env/Line-v3:   # v2 with 100 m of the survey ahead (the default id)
  <<: *td3-line
ttb_env/Line-v0:
  <<: *td3-line
ttb_env/Viaduct-v1:
  <<: *td3-line
ttb_env/TrainTrackBridge-v1:
  <<: *td3-default
ttb_env/FullCarComfort-v1:
  <<: *td3-default
