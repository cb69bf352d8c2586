"""The Unitree A1 robot shared by every backend, one module per role.

:mod:`~rewardspec.robot.urdf`: the URDF's file, names and a reader; :mod:`~rewardspec.robot.a1`: the
MuJoCo model builder and the model's names and indices; :mod:`~rewardspec.robot.kinematics`: closed-form
kinematics for any array module; :mod:`~rewardspec.robot.spawn`: where an env starts on its terrain.
Import the module you need (``from rewardspec.robot import a1``); the package itself loads none of them,
so reading the URDF (as :mod:`rewardspec.limits` does) does not load the model builder.
"""
