"""Every numerical tolerance of wscli, in one frozen object."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Tolerances:
    #: Newton stops when every |P_i - P_j|^2 - s^2 is below this times s^2 (relative).
    residual_m2: float = 1e-14
    newton_iterations: int = 12
    #: After a Newton step smaller than this [rad] (and not the first), the solution counts as
    #: converged without another evaluation: quadratic convergence leaves ~1e-14 rad, and the
    #: pose is verified against every joint constraint afterwards anyway.
    newton_step_rad: float = 1e-7
    #: Newton iterations of the forward-kinematics fast path (one step from an atlas node);
    #: samples that need more go to the careful fallback.
    fast_iterations: int = 4
    #: Newton iterations per substep of the fallback (from other corners, finer steps).
    hard_iterations: int = 6
    #: A Newton step larger than this is damped to it [rad].
    max_newton_step_rad: float = 0.5
    #: A continuation substep is a jump when the corrector lands farther from the tangent
    #: prediction than jump_ratio * |prediction step| + jump_floor_rad.
    jump_ratio: float = 0.5
    jump_floor_rad: float = 1e-6
    #: ... or, where that is larger, this times the square of the substep's largest actuator
    #: change [rad per (rad or m)^2]: Newton's correction of a tangent prediction is second
    #: order in the step, which matters where the prediction itself is near zero (SPR legs
    #: near vertical, E2 close to e2, where every step was refused). A jump to another mode is
    #: far larger, and one to the partner root at a fold is caught by the sign of det F_psi.
    jump_curvature: float = 4.0
    #: Largest joint-constraint residual of a pose we return [m] (issue: 1e-10 m).
    constraint_m: float = 1e-10
    #: Two assembly modes closer than this in every psi are the same mode [rad].
    same_mode_rad: float = 1e-6
    #: Actuator values this far outside a limit still count as within it (rounding) [rad, m].
    limit_slack: float = 1e-12
    #: Grid samples over psi_1 (or the line parameter) when enumerating all modes.
    mode_samples: int = 4096
    #: Nodes per actuator axis of the branch atlas.
    atlas_nodes: int = 33
    #: Two poses are the same when positions agree to this [m] and rotations to this.
    same_pose_m: float = 1e-7
    same_pose_rot: float = 1e-7


TOL = Tolerances()
