backend: mjx
spec: specs/a1_flat_walk.yaml
phase: teacher
teacher: ''
num_envs: 8192
iterations: 100000
seed: 1
device: cuda
run_dir: runs/a1_flat_walk-teacher
save_interval: 50
save_minutes: 2.0
keep_checkpoints: true
max_minutes: 4.2
torch_threads: 0
env:
  ang_vel_scale: 0.25
  commands_scale: 1.0
  dof_pos_scale: 1.0
  dof_vel_scale: 0.05
  clip_obs: 100.0
  add_noise: false
  noise_level: 1.0
  noise_gravity: 0.05
  noise_ang_vel: 0.2
  noise_dof_pos: 0.01
  noise_dof_vel: 1.5
  history_len: 50
  forward_axis: x
  speed_command: ''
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
  init_noise_std: 1.0
  adaptation_channels: 32
ppo:
  num_steps_per_env: 24
  num_learning_epochs: 5
  num_mini_batches: 4
  clip_param: 0.2
  gamma: 0.99
  lam: 0.95
  value_loss_coef: 1.0
  entropy_coef: 0.01
  learning_rate: 0.001
  max_grad_norm: 1.0
  schedule: adaptive
  desired_kl: 0.01
  use_clipped_value_loss: true
student:
  learning_rate: 0.001
  num_steps_per_env: 24
  max_grad_norm: 1.0
