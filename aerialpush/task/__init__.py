"""The push task over the simulator: its observation, reward terms, goals and endings (push.py,
logic.py launching kernels/task_logic.py), the batched `PushEnv` with Dreamer-style flags and
NEXT_STEP autoreset (env.py), a Gymnasium adapter (gym_vector.py) and the privileged scripted
pushing controller (scripted.py)."""
