"""Identification of a robot's base parameters from its logs (MODEL §4, §9), one module per job:

- :mod:`.logs`: the logs (``trajectory.npz`` of coopctl's own drives, a documented CSV layout
  for a real robot's), validated with named errors;
- :mod:`.filtering`: zero-phase low-pass filtering and differentiation;
- :mod:`.regression`: the reduced equations stacked into Y_s π_b = B¹τ (+ J_gᵀ w);
- :mod:`.least_squares`: ordinary and weighted least squares, condition number, relative
  standard deviations, the directions a log does not excite;
- :mod:`.consistent`: the physically consistent fit (an LMI, optional extra ``identify``);
- :mod:`.validation`: the torque residual on held-out logs against the nominal model's;
- :mod:`.robot_file`: the robot file the identified inertials are written into;
- :mod:`.identification`: all of it in one call;
- :mod:`.excitation` and :mod:`.drive`: an excitation trajectory optimised for the condition
  number, and driving it on the model or the MuJoCo plant into a log.
"""
