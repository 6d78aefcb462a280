"""What a controller knows, as plain data: each robot's generated model, grasp and nominal
inertials, the object's nominal inertia, the gains, the force law, the desired motion and
the control period (MODEL §5). Nothing of the plant: no true inertials, no disturbances,
no initial state.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from coopctl.control.desired_motion import DesiredMotion
from coopctl.dynamics.task import TASK_SPACES, TaskSpace


@dataclass(frozen=True)
class Gains:
    """K_p, K_o (n_o × n_o), K_f (n_λ × n_λ), Γ (a number or one gain per parameter of the
    coupled base set) and the desired internal force λ_Id (MODEL §5)."""

    K_p: np.ndarray
    K_o: np.ndarray
    K_f: np.ndarray
    Gamma: float | np.ndarray
    lambda_Id: np.ndarray


@dataclass(frozen=True)
class ForceLaw:
    """The internal-force law and its settings. ``paper``: U_b = λ_Id − K_f e_I + F (17).
    ``integral`` (for measured internal forces): U_b = λ_Id + F(π̂) − K_fp e_I − K_fi z,
    ż = e_I, with the κ ``model`` feed-forward F evaluated with the robots' base parameters
    π̂ estimated online from the internal force (``estimator``; the nominal ones without),
    see :mod:`coopctl.control.force_law`."""

    law: str = "paper"
    K_fi: np.ndarray | None = None         # n_λ × n_λ [1/s], integral gain
    K_fp: np.ndarray | None = None         # n_λ × n_λ [–], proportional gain
    estimator: bool = True
    estimator_weight: float = 1000.0       # w [1/s]: the information a second of data brings
    estimator_prior: float = 10.0          # p0: P(0) = p0 I
    estimator_filter: float = 0.01         # T_e [s]: first-order filter of regressor and force
    estimator_time: float = 0.001          # τ_e [s]: no step removes more than dt/τ_e of the error


@dataclass(frozen=True)
class Redundancy:
    """The null-space law of redundant robots (MODEL §11): u_n = Pᵀ (Y ϑ̂ + H̄ᵀϑ̂_d − K_n M̂¹ P s)
    with the secondary motion ζ̇_0 = −k_0 V H̄ᵀ ∇H (:mod:`coopctl.control.null_space`)."""

    null_gain: float = 10.0                 # K_n [1/s]: the rate at which null-space motion is damped
    posture_gain: float = 1.0               # k_0 [1/s]: rate of the descent toward the posture
    limit_weight: float = 0.01              # w: the joint-limit barrier beside the posture


@dataclass(frozen=True)
class ControlledRobot:
    """One robot as its controller knows it: its generated model (folder, and the robot file
    it was generated from), where it grasps the object, its nominal standard parameters and,
    for a redundant robot, its preferred joint posture (None: its configuration at the first
    step)."""

    model: Path
    grasp: np.ndarray                       # [a_x, a_y, a_z, β_0], or [a; roll, pitch, yaw] (spatial6)
    nominal_parameters: np.ndarray          # standard parameters π̂_i of the model
    robot_file: Path | None = None          # checked against the model's manifest when given
    posture: np.ndarray | None = None       # q̄_i over the joints q[3:]


@dataclass(frozen=True)
class ControllerDescription:
    """A controller, as data (module docstring). ``source`` names the file it came from, for
    the messages of refusals that only the compiled structure can find (a Γ list that does not
    match the coupled base set)."""

    robots: tuple[ControlledRobot, ...]
    object_nominal: np.ndarray              # [m_o, I_o]
    gains: Gains
    desired: DesiredMotion
    dt: float                               # control period [s]
    adaptive: bool = True
    kappa: str = "paper"
    force_law: ForceLaw = field(default_factory=ForceLaw)
    task: str = "planar4"
    redundancy: Redundancy = field(default_factory=Redundancy)
    source: Path | None = None

    @property
    def m(self) -> int:
        return len(self.robots)

    @property
    def task_space(self) -> TaskSpace:
        return TASK_SPACES[self.task]

    @property
    def n_lambda(self) -> int:
        """Internal-force components: n_o per robot beyond the first (MODEL §2)."""
        return self.task_space.size * (self.m - 1)

    def force_gains(self) -> tuple[dict[str, np.ndarray], np.ndarray]:
        """The force law's gain matrices by their names in the parameter vector — K_f of the
        paper law (17), K_fi and K_fp of the integral law — and the gain K of the loop
        (I + K)⁻¹ that the law closes (K_f, K_fp)."""
        if self.force_law.law == "paper":
            return {"K_f": self.gains.K_f}, self.gains.K_f
        return {"K_fi": self.force_law.K_fi, "K_fp": self.force_law.K_fp}, self.force_law.K_fp

    def with_changes(self, **changes) -> ControllerDescription:
        return replace(self, **changes)
