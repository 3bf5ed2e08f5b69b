# @package trainer
# MLCADRL's paper budget (agent=mlcadrl trainer=paper): L_meta = 10000 meta-iterations (Table II; about 11 hours here).
num_envs: ${uav_mul:${agent.tasks_per_iteration},${agent.trajectories}}   # I x K envs: every task's K episodes in one batched env
frames_per_batch: ${uav_mul:${trainer.num_envs},${env.horizon}}            # one phase: one whole episode of every env
total_frames: ${uav_mul:${trainer.frames_per_batch},${uav_sum:${agent.inner_steps},1},10000}   # L_meta = 10000 meta-iterations of inner_steps + 1 phases
stagger: false
compile_policy: true           # torch.compile the tasks' vmapped forward without gradients (sampling, evaluation, the line search): about 1 min of compilation, 2x faster calls
eval_interval: 100
eval_episodes: 100             # 10 per held-out task
checkpoint_interval: 50
