# MLCADRL (paper IV-B.2, Algorithm 2): MAML over tasks around CADRL's actor; inner REINFORCE, outer TRPO.
defaults:
  - critic: mlp                # agent/critic: V(s) (docs/extending.md)
  - actor/trunk: mlp           # agent/actor/trunk: the actor's shared trunk
  - actor/heads/continuous: gaussian   # agent/actor/heads/continuous: loc and scale of a float leaf
  - actor/heads/categorical: linear    # agent/actor/heads/categorical: logits of a categorical leaf
  - _self_
_target_: uav_torchrl.agents.mlcadrl.MLCADRL
_convert_: all
actor:                         # CADRL's actor options (the meta-policy has CADRL's architecture)
  continuous: tanh_normal      # tanh_normal | normal
  discrete_head: factorized    # factorized | joint (paper)
  schedule_head: auto          # auto | per_sensor | linear (paper)
  scorer_cells: [64, 64]       # hidden widths of the per_sensor scorer
tasks:                         # meta-training task distribution p(M) (SPEC 1.6), padded to env.max_sensors
  n_min: 10                    # fewest sensors of a task
  n_max: 20                    # most sensors of a task (<= env.max_sensors, or env.n_sensors when that is null)
  sample_rate_range: null      # [low, high] to draw lambda0 per task; null = env.sample_rate
  solar_prob_range: null       # [low, high] to draw lambda1 per task; null = env.solar_prob
  seed: 0                      # the meta-training task stream
test_tasks:                    # held-out tasks for evaluation and meta_test (same ranges as tasks unless given)
  count: 10                    # how many (trainer.eval_episodes must be a multiple)
  seed: 1000                   # their own stream
tasks_per_iteration: 15        # I, tasks per meta-iteration (paper 15)
trajectories: 5                # K, trajectories per task and phase (paper 5)
alpha: 0.1                     # alpha1, inner step size (paper 0.1)
inner_steps: 1                 # inner REINFORCE steps per task (each on fresh trajectories)
first_order: false             # true: drop the inner Hessians (first-order MAML)
vectorize: true                # vmap over the tasks (false: a loop; the same gradients)
baseline: critic               # critic (a shared ValueOperator; the default: docs/model.md) | linear (MAML's feature baseline, per task)
normalize_advantage: true      # standardise advantages over each task's rows
gamma: 0.99                    # discount
lmbda: 0.95                    # GAE lambda
outer:                         # the outer TRPO step on the post-adaptation surrogate
  max_kl: 0.01                 # epsilon, trust region of the adapted policies' mean KL
  damping: 0.1                 # Fisher damping
  cg_iters: 10                 # conjugate-gradient iterations
  backtrack_iters: 10          # line-search tries (each re-adapts, first order)
  backtrack_coeff: 0.5         # step shrink per try
  kl_constraint: joint         # joint | per_head | separate (one problem per actor; twice the cost)
  fisher_fraction: 0.1         # share of each task's rows for the Fisher-vector products
critic_lr: 1.0e-3              # Adam learning rate of the critic (baseline=critic)
critic_epochs: 3               # passes over the iteration's rows
minibatch_size: 64             # critic minibatch
