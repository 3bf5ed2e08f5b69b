# @package trainer
# MLCADRL's smoke budget (agent=mlcadrl trainer=smoke): 2 meta-iterations (seconds).
num_envs: ${uav_mul:${agent.tasks_per_iteration},${agent.trajectories}}   # I x K envs: every task's K episodes in one batched env
frames_per_batch: ${uav_mul:${trainer.num_envs},${env.horizon}}            # one phase: one whole episode of every env
total_frames: ${uav_mul:${trainer.frames_per_batch},${uav_sum:${agent.inner_steps},1},2}   # 2 meta-iterations of inner_steps + 1 phases
stagger: false
compile_policy: false
eval_interval: 2
eval_episodes: 10              # 1 per held-out task
checkpoint_interval: 1
