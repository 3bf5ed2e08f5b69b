# CADRL (paper IV-B.1): hybrid actor with a shared trunk, critic, GAE; the update rule is agent/loss.
defaults:
  - optim: adam                # agent/optim: its optimiser, epochs, minibatches and clipping (a loss may pick its own: trpo picks trpo; listed first so that it can)
  - loss: trpo                 # agent/loss: the TorchRL LossModule of the update (trpo | ppo | kl_ppo | a2c | reinforce; docs/extending.md)
  - critic: mlp                # agent/critic: V(s) (docs/extending.md)
  - actor/trunk: mlp           # agent/actor/trunk: the actor's shared trunk
  - actor/heads/continuous: gaussian   # agent/actor/heads/continuous: loc and scale of a float leaf
  - actor/heads/categorical: linear    # agent/actor/heads/categorical: logits of a categorical leaf
_target_: uav_torchrl.agents.cadrl.CADRL
_convert_: all
actor:
  continuous: tanh_normal      # tanh_normal (within the bounds) | normal (the env clips)
  discrete_head: factorized    # factorized (one softmax per leaf) | joint (paper: one softmax over 2(N+1))
  schedule_head: auto          # auto (per_sensor on the UAV env with factorized heads, else linear) | per_sensor (one MLP shared by the SNs adds a score each) | linear (the paper's actor)
  scorer_cells: [64, 64]       # hidden widths of the per_sensor scorer (and of the attention encoder's sensor MLP)
  encoder: none                # none | attention (the trunk also gets attention-pooled sensor embeddings and egocentric positions; UAV env)
  attention_heads: 2           # heads of the attention encoder
gamma: 0.99                    # discount
lmbda: 0.95                    # GAE lambda
value_estimator: gae           # advantages and value targets: gae | td_lambda | td0 | td1 (TorchRL's estimators, with gamma and lmbda)
