"""MuJoCo as an independent plant for the controller (optional extra ``mujoco``).

:mod:`~coopctl.sim.mujoco.mjcf` writes the scene from plain inputs (any robots' body trees,
planar4 or spatial6 grasps), :mod:`~coopctl.sim.mujoco.robot_dofs` finds a robot in MuJoCo's
arrays, :mod:`~coopctl.sim.mujoco.robot_plant` runs one robot of any model alone,
:mod:`~coopctl.sim.mujoco.plant` steps and measures a team of any robots holding either object,
:mod:`~coopctl.sim.mujoco.from_scenario` maps a set-up scenario onto those inputs,
:mod:`~coopctl.sim.mujoco.chunk_source` closes the step-API controller on it as a chunk source
of the one rollout driver and :mod:`~coopctl.sim.mujoco.simulate` runs it (monitor, metrics,
results as the model plant's). The internal-force law for measured forces is the
controller's (:mod:`coopctl.control.force_law`). Only this subpackage imports ``mujoco`` (the scene
writer does not need it).
"""
