seed: 0
morphology:
  max_limbs: 10
  init_limbs:
  - 2
  - 8
  torso_radius: 0.1
  limb_radius: 0.05
  limb_lengths:
  - 0.2
  - 0.3
  - 0.4
  densities:
  - 500.0
  - 600.0
  - 700.0
  - 800.0
  - 900.0
  - 1000.0
  gears:
  - 150.0
  - 200.0
  - 250.0
  - 300.0
  joint_ranges:
  - - -30
    - 0
  - - 0
    - 30
  - - -30
    - 30
  - - -45
    - 45
  - - -45
    - 0
  - - 0
    - 45
  - - -60
    - 0
  - - 0
    - 60
  - - -60
    - 60
  - - -90
    - 0
  - - 0
    - 90
  - - -60
    - 30
  - - -30
    - 60
  floor_clearance: 0.05
  grow_attempts: 50
  mutation_attempts: 20
  candidate_factor: 10
  settle_time: 1.0
  settle_max_velocity: 100.0
task:
  backend: cpu
  num_envs: 32
  nthread: 0
  timestep: 0.004166666666666667
  substeps: 4
  episode_length: 200
  random_episode_start: true
  env_radius: 5.0
  collisions: false
  target_distance: 1000.0
  termination_fraction: 0.5
  fall_reference: auto
  filter_parent: model
  floor_friction: 0.0
  full_foot_wrench: false
  reset_joint_noise: 0.2
  reset_velocity_noise: 0.1
  dof_velocity_scale: 0.2
  contact_force_scale: 0.1
  progress_weight: 1.0
  alive_reward: 0.5
  up_reward: 0.1
  up_threshold: 0.93
  heading_weight: 0.5
  heading_threshold: 0.8
  action_cost: 0.005
  energy_cost: 0.05
  joint_limit_cost: 0.1
  joint_limit_threshold: 0.99
  death_cost: -2.0
  max_velocity: 100.0
  friction_cone: model
  max_unstable_fraction: 0.05
  world: variable
  terrain_instances: 2
  terrain_seed: -1
  terrain_length: 30.0
  terrain_width: 12.0
  terrain_start_flat: 3.0
  terrain_types:
  - hills
  - steps
  - rubble
  edge_margin: 1.0
  height_map_extent:
  - 1.0
  - 4.0
  - 4.0
  - 4.0
  height_map_resolution: 0.25
ppo:
  hidden_sizes:
  - 256
  - 128
  - 64
  activation: elu
  init_log_std: 0.0
  normalize_input: true
  normalize_value: true
  obs_clip: 5.0
  reward_scale: 0.01
  gamma: 0.99
  gae_lambda: 0.95
  clip_ratio: 0.2
  clip_value: true
  critic_coef: 2.0
  entropy_coef: 0.0
  bounds_loss_coef: 0.0001
  bounds_soft: 1.1
  learning_rate: 0.0003
  lr_schedule: adaptive
  kl_threshold: 0.008
  lr_min: 1.0e-06
  lr_max: 0.01
  mini_epochs: 4
  minibatch_size: 512
  horizon: 16
  grad_norm: 1.0
  truncate_grads: false
  mixed_precision: true
  cpu_bfloat16: auto
  value_bootstrap: true
  normalize_advantage: true
train:
  total_steps: 2048
  fitness_window: 1024
  device: auto
  torch_threads: 0
  fitness: mean_reward
  eval_episodes: 0
  inherited_steps: 0
evolution:
  population: 3
  tournaments_per_generation: 1
  generations: 1
  participants: 4
  workers: 1
  gpus: []
  workers_per_gpu: 1
  max_retries: 2
  job_timeout_s: 0.0
  selection: fitness_sharing
  sharing_radius: 2.5
  species_threshold: 3.0
  min_species_size: 2
  novelty_weight: 0.5
  novelty_k: 5
  finalist_seeds: 1
  finalist_margin: 0.25
  inherit: none
