# rl_zoo3 hyper-parameters for ROVTrack-v0 (SAC). See docs/learned.md, "Training with rl_zoo3":
#   python -m rl_zoo3.train --algo sac --env ROVTrack-v0 --gym-packages rov_gym --conf-file "$(python -m train.zoo sac)" \
#       --env-kwargs scenario:"'field'" duration:4.0 --seed 0 --num-threads 1 -f logs
# The scenario goes on the command line (--env-kwargs), not here: rl_zoo3 2.x builds its evaluation env
# from the command line's kwargs only (see ppo.yml). Shorten episodes with the duration kwarg, never with
# a TimeLimit env_wrapper (docs/learned.md). Observations are normalised, rewards are not (an off-policy replay
# buffer would hold rewards scaled by a running statistic that keeps changing).
ROVTrack-v0:
  # reward-only: staying in the episode must be worth more than diverging (docs/learned.md, ppo.yml)
  env_wrapper:
    - rov_gym.wrappers.SurvivalBonus:
        bonus: 5.0
  normalize: "{'norm_obs': True, 'norm_reward': False}"
  n_envs: 4
  n_timesteps: !!float 3e5
  policy: 'MlpPolicy'
  learning_rate: !!float 3e-4
  buffer_size: 300000
  batch_size: 256
  learning_starts: 10000
  train_freq: 1
  gradient_steps: 1
  gamma: 0.99
  tau: 0.005
  ent_coef: 'auto'
  policy_kwargs: "dict(log_std_init=-1.0, net_arch=[64, 64])"
