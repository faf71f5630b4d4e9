# rl-zoo3 format: `python -m rl_zoo3.train --gym-packages ttb_env --env <id> --algo ppo --conf-file agents/hyperparams/ppo.yml`
# n_timesteps is the budget of `python train.py` (default preset, about 10 min on 2 cores); `--preset long` x5.
ttb_env/TrainTrackBridge-v0: &ppo-default
  n_envs: 1
  n_timesteps: !!float 2e5
  policy: 'MlpPolicy'
  normalize: "dict(norm_obs=True, norm_reward=True, gamma=0.9)"
  n_steps: 512
  batch_size: 64
  n_epochs: 10
  # softer settings pay off at once (the damper force drops with c): short horizons give
  # advantages with far less irregularity-driven noise than gamma 0.98 / lambda 0.95
  gamma: 0.9
  gae_lambda: 0.8
  learning_rate: lin_1e-3   # rl-zoo3 linear schedule: 1e-3 decaying to 0 (a constant 1e-3 drifted late in a 1M run)
  clip_range: 0.2
  ent_coef: 0.0
  # generalized state-dependent exploration: noise held for 4 control steps (40 ms) instead of
  # white noise every 10 ms, which shakes the car body by itself (held-out a_w after 60k steps:
  # 0.026 m/s^2 with gSDE, 0.037 with white noise)
  use_sde: True
  sde_sample_freq: 4
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), log_std_init=-0.5)"
ttb_env/FullCarComfort-v0:
  <<: *ppo-default
ttb_env/PaperCar-v0:
  <<: *ppo-default
# the line ids: whole-line episodes of 3 700-8 200 control steps, trained on the natively batched env
# (train.py: one process, n_envs sub-envs stepped by one compiled call; ~6x the env steps/s of n_envs 1).
# From scratch (`train.py --algo ppo`, and rl-zoo3, which reads only these keys; docs/training.md, "From scratch"):
# plain Gaussian exploration (gSDE with log_std_init -0.76 over 128 features gave an action noise of std ~3 in
# [-1, 1]: the commands saturated), a learning rate and minibatch count at which the policy moves (the
# residual's entry below: approx_kl ~1e-6, clip fraction 0), gamma 0.99 (a softer damping command gains in
# the next 0.1 s and loses over the next 1-4 s: its advantage changes sign between gamma 0.9 and 0.99)
ttb_env/Line-v1: &ppo-line
  <<: *ppo-default
  n_envs: 16
  n_timesteps: !!float 1e5   # the default preset's budget (~2 min of training); issue 32's target is at 1e6
  normalize: "dict(norm_obs=True, norm_reward=True, gamma=0.99)"
  use_sde: False
  n_steps: 256
  batch_size: 512
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  learning_rate: !!float 3e-4
  policy_kwargs: "dict(net_arch=dict(pi=[128, 128], vf=[128, 128]), log_std_init=-1.0)"
ttb_env/Line-v0:
  <<: *ppo-line
ttb_env/Line-v2:   # v1 + the surveyed track ahead in the observation
  <<: *ppo-line
ttb_env/Line-v3:   # v2 with 100 m of the survey ahead (the default id)
  <<: *ppo-line
# from scratch on the reward relative to a passive twin (`train.py --algo ppo --reward-baseline passive-fit`,
# agents.twin; docs/training.md): the twin cuts the noise of the returns near passive ~10x, so that 4x more
# (smaller) updates per env step pay; without the twin these rollouts drift away from passive faster
"ttb_env/Line-v1:twin": &ppo-line-twin
  <<: *ppo-line
  n_steps: 64
  batch_size: 256
"ttb_env/Line-v2:twin":
  <<: *ppo-line-twin
"ttb_env/Line-v3:twin":
  <<: *ppo-line-twin
# from scratch with force actions (`train.py --action force`, agents.force: skyhook is then a linear law) and the
# passive twin: a linear actor (no hidden layer; the force laws of skyhook and of the passive damper are in its
# class), the twin's rollouts, and updates stopped at an approx_kl of 0.03 (without it the policy jumped back
# to worse than passive after reaching 0.047 m/s^2; docs/training.md, "Force actions")
"ttb_env/Line-v1:force": &ppo-line-force
  <<: *ppo-line-twin
  # the README's main job (`python3 train.py`): 300 rollouts of 64 x 16 steps, ~4 min of training on 2 cores;
  # at 1 M steps (--timesteps 1003520) the three seeds of docs/training.md reach 62 % of skyhook's gain
  n_timesteps: !!float 3.072e5
  target_kl: 0.03
  policy_kwargs: "dict(net_arch=dict(pi=[], vf=[256, 256]), log_std_init=-1.0)"
"ttb_env/Line-v2:force":
  <<: *ppo-line-force
"ttb_env/Line-v3:force":   # the README's main job
  <<: *ppo-line-force
ttb_env/Viaduct-v1:
  <<: *ppo-line
# a residual on a baseline (`train.py --residual BASE`; agents.sb3.RESIDUAL_KEY): the README's main job
"ttb_env/Line-v1:residual": &ppo-line-residual
  <<: *ppo-default
  n_envs: 16
  n_timesteps: !!float 1e5
  # tune.py --algo ppo --residual skyhook --trials 10 --timesteps 60000 (validation seeds only; docs/training.md):
  # the best trial (5) of 10 for a residual on skyhook, the README's main job; rollouts of 64 x 16 env steps,
  # one minibatch of 1024, 5 epochs, a slow linear learning rate
  n_steps: 64
  batch_size: 1024
  n_epochs: 5
  gamma: 0.98
  gae_lambda: 0.95
  clip_range: 0.3
  learning_rate: lin_8.36e-5
  policy_kwargs: "dict(net_arch=dict(pi=[128, 128], vf=[128, 128]), log_std_init=-0.76)"
"ttb_env/Line-v0:residual":
  <<: *ppo-line-residual
"ttb_env/Line-v2:residual":   # the same on v2: the residual also reads the surveyed track ahead
  <<: *ppo-line-residual
"ttb_env/Line-v3:residual":
  <<: *ppo-line-residual
"ttb_env/Viaduct-v1:residual":
  <<: *ppo-line-residual
ttb_env/TrainTrackBridge-v1:
  <<: *ppo-default
ttb_env/FullCarComfort-v1:
  <<: *ppo-default
