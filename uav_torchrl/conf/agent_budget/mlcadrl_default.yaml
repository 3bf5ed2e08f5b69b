# @package trainer
# MLCADRL's default budget (agent=mlcadrl with trainer=default): 300 meta-iterations, about 25 minutes here.
num_envs: ${uav_mul:${agent.tasks_per_iteration},${agent.trajectories}}   # I x K envs: every task's K episodes in one batched env
frames_per_batch: ${uav_mul:${trainer.num_envs},${env.horizon}}            # one phase: one whole episode of every env
total_frames: ${uav_mul:${trainer.frames_per_batch},${uav_sum:${agent.inner_steps},1},300}   # 300 meta-iterations of inner_steps + 1 phases
stagger: false
compile_policy: true           # torch.compile the tasks' vmapped forward without gradients (sampling, evaluation, the line search): about 1 min of compilation, 2x faster calls
eval_interval: 10              # meta-iterations between evaluations (adaptation on the held-out tasks)
eval_episodes: 50              # 5 per held-out task
checkpoint_interval: 10
