# rl_zoo3 hyper-parameters for ROVTrack-v0 (PPO). See docs/learned.md, "Training with rl_zoo3":
#   python -m rl_zoo3.train --algo ppo --env ROVTrack-v0 --gym-packages rov_gym --conf-file "$(python -m train.zoo ppo)" \
#       --env-kwargs scenario:"'field'" --seed 0 --num-threads 1 -f logs
# The scenario goes on the command line (--env-kwargs), not here: rl_zoo3 2.x builds its evaluation env
# from the command line's kwargs only, so env_kwargs written in this file would reach the training envs
# but not the evaluation env (which would run the default scenario, paper-example-2: 70 s at 1 ms).
# Shorten episodes with the duration kwarg, never with a TimeLimit env_wrapper (docs/learned.md).
ROVTrack-v0:
  # the env's reward is never positive: without a bonus for staying in the episode, PPO learns to end 40 s
  # episodes early by diverging (docs/learned.md); the bonus changes only the reward (Monitor, outside it, logs
  # the plain one). 50 keeps a step's reward positive up to about 7 m of error: with 5, a policy 3 m off learns
  # to end the episode. TrackingFeatures gives the policy body-frame errors instead of absolute poses and time,
  # the same on a 40 s episode as on a 4 s one; an evaluation replays it (agents.sb3_policy).
  env_wrapper:
    - rov_gym.wrappers.SurvivalBonus:
        bonus: 50.0
    - rov_gym.wrappers.TrackingFeatures
  normalize: true
  n_envs: 8
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  n_steps: 512
  batch_size: 256
  gae_lambda: 0.95
  gamma: 0.99
  n_epochs: 10
  ent_coef: 0.0
  learning_rate: !!float 3e-4
  clip_range: 0.2
  policy_kwargs: "dict(log_std_init=-1.0, net_arch=dict(pi=[64, 64], vf=[64, 64]))"
