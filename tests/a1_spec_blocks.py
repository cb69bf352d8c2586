"""Spec blocks the trainer tests share: legged_gym's A1 PD control and a four-legged standing start."""

# legged_gym's A1 PD control (policy step 0.02 s).
CONTROL = {"sim_dt": 0.005, "decimation": 4, "kp": 20.0, "kd": 0.5, "action_scale": 0.25}

# Trunk level, feet under the hips (rad); z auto: the lowest foot on the ground.
QUADRUPED_JOINTS = {"FR_hip": -0.1, "FL_hip": 0.1, "RR_hip": -0.1, "RL_hip": 0.1, "FR_thigh": 0.8, "FL_thigh": 0.8,
                    "RR_thigh": 1.0, "RL_thigh": 1.0, "FR_calf": -1.5, "FL_calf": -1.5, "RR_calf": -1.5,
                    "RL_calf": -1.5}


def quadruped_init(**noise) -> dict:
    """The ``init`` section of a level four-legged start, with the given noise keys (e.g. ``dof_pos_noise=0.1``)."""
    return {"base_quat": {"wxyz": [1.0, 0.0, 0.0, 0.0]}, "base_pos": [0.0, 0.0, "auto"],
            "joints": dict(QUADRUPED_JOINTS), **noise}
