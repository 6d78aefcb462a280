"""MuJoCo as an independent plant for the controller (optional extra ``mujoco``).

:mod:`~coopctl.mujoco.mjcf` writes the scene from plain inputs, :mod:`~coopctl.mujoco.plant`
steps and measures it, :mod:`~coopctl.mujoco.from_scenario` maps a scenario onto those
inputs. Only this subpackage imports ``mujoco``.
"""
