# A standard gymnasium task, batched (trainer.num_envs copies), e.g. env.id=Pendulum-v1.
_target_: uav_torchrl.envs.gym_task.make_gym_env
id: CartPole-v1              # gymnasium id
vectorize: serial           # serial (TorchRL SerialEnv of GymEnvs) | sync (gymnasium SyncVectorEnv in one GymWrapper: faster steps, other episodes)
