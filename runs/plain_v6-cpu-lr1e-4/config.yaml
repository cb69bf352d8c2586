backend: torch_mujoco
spec: specs/plain_v6.yaml
phase: teacher
teacher: ''
init_from: policies/plain_teacher.pt
num_envs: 256
iterations: 100000
seed: 1
device: cpu
run_dir: runs/plain_v6-cpu-lr1e-4
save_interval: 50
save_minutes: 2.0
keep_checkpoints: true
random_first_episode: false
best_metric: episode_reward
best_window: 50
max_minutes: 40.0
torch_threads: 1
spec_sha256: a781543bbc3306bf0c3f5996849b8452cd536a3d63c48727f7d6455687ad6c61
spec_changes: ''
env:
  clip_obs: 100.0
  add_noise: false
  noise_level: 1.0
  history_len: 50
  curriculum: true
  promote_levels: 2
model:
  actor_hidden:
  - 512
  - 256
  - 128
  critic_hidden:
  - 512
  - 256
  - 128
  encoder_hidden:
  - 256
  - 128
  latent_dim: 8
  activation: elu
  init_noise_std: 0.5
  adaptation_channels: 32
ppo:
  num_steps_per_env: 24
  num_learning_epochs: 5
  num_mini_batches: 4
  clip_param: 0.2
  gamma: 0.97
  lam: 0.95
  value_loss_coef: 1.0
  entropy_coef: 0.01
  learning_rate: 0.0001
  max_grad_norm: 1.0
  schedule: fixed
  desired_kl: 0.01
  use_clipped_value_loss: true
student:
  learning_rate: 0.001
  num_steps_per_env: 24
  max_grad_norm: 1.0
