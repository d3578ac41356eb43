"""Reference image trajectories s*(t), ds*/dt and planned depths, from a Plan and a timing law.

An *image trajectory* is anything with the three methods of vsplan's Plan that the servo loop
needs (duck typing, see ImageTrajectory): image_points(a), image_points_rate(a), depths(a) for the
normalized abscissa a in [0, 1]. Besides a Plan this module offers FixedImageGoal (classic IBVS:
the reference is the desired image for all t) and StraightLineTrajectory (the delta = gamma = 1
trajectory of paper eq. 26 between the plan's estimated endpoints, itself a degree-1 Plan).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
from pydrake.math import RigidTransform
from pydrake.systems.framework import BasicVector, Context, LeafSystem

from vsplan.constraints import endpoint_corrections
from vsplan.geometry import aligned_euler_parameters
from vsplan.plans import Plan
from vsplan.polynomials import derivative, evaluate
from vsplan.trajectory import TranslationFamily, linear_rotation_coefficients


class ImageTrajectory(Protocol):
    """What a reference source needs from a plan (a subset of vsplan.Plan's API)."""

    def image_points(self, a: float) -> np.ndarray:
        """(n, 2) image points at abscissa a, pixels."""

    def image_points_rate(self, a: float) -> np.ndarray:
        """(n, 2) d p / d a, pixels per unit abscissa."""

    def depths(self, a: float) -> np.ndarray:
        """(n,) depths at abscissa a, plan units."""


def quintic_timing(t: float, duration_s: float) -> tuple[float, float]:
    """Smooth timing law a(t) = 10 tau^3 - 15 tau^4 + 6 tau^5, tau = t / T clipped to [0, 1].

    a, da/dt and d2a/dt2 vanish at both ends, so the reference starts and stops at rest.

    Args:
        t: time, seconds.
        duration_s: T, the time at which a reaches 1, seconds.

    Returns:
        (a, da/dt) with da/dt in 1/s.
    """
    if duration_s <= 0:
        return 1.0, 0.0
    tau = min(max(t / duration_s, 0.0), 1.0)
    a = tau ** 3 * (10.0 - 15.0 * tau + 6.0 * tau ** 2)
    rate = 30.0 * tau ** 2 * (1.0 - tau) ** 2 / duration_s
    return a, rate


class FixedImageGoal:
    """A constant image trajectory: the goal image and its depths for every a (classic IBVS)."""

    def __init__(self, points_px: np.ndarray, depths: np.ndarray):
        """Args: points_px: (n, 2) goal features, pixels; depths: (n,) goal depths, plan units."""
        self._p = np.asarray(points_px, float).reshape(-1, 2)
        self._z = np.asarray(depths, float).ravel()

    @classmethod
    def from_plan(cls, plan) -> "FixedImageGoal":
        """The plan's end point: p(1) (the taught desired image) and the depths at a = 1."""
        return cls(plan.image_points(1.0), plan.depths(1.0))

    def image_points(self, a: float) -> np.ndarray:
        return self._p.copy()

    def image_points_rate(self, a: float) -> np.ndarray:
        return np.zeros_like(self._p)

    def depths(self, a: float) -> np.ndarray:
        return self._z.copy()


class StraightLineTrajectory(Plan):
    """Straight line between two camera poses (paper eq. 26: gamma = delta = 1) as a degree-1 Plan.

    Rotation r(a) = xi(R0) + a (xi(R1) - xi(R0)), R(a) = E(r)/||r||^2 (eq. 17, 23, 25);
    translation t(a) = t0 + a (t1 - t0) (eq. 16). Being a Plan, its image points p(a) follow
    eq. 28-29 with K_hat, the estimated object points and the endpoint corrections to the given
    images, and its rate dp/da is the exact derivative. Its status is "reference": it was
    neither planned nor verified (so a plan file does not hold it).
    """

    def __init__(self, X_D0: RigidTransform, X_D1: RigidTransform, points_D: np.ndarray,
                 K_hat: np.ndarray, p_initial_px: np.ndarray, p_desired_px: np.ndarray, *,
                 units: str = "normalized", image_size: tuple[int, int] | None = None):
        """Args:
            X_D0, X_D1: initial and final camera poses in F_des (plan units).
            points_D: (n, 3) estimated object points in F_des.
            K_hat: (3, 3) estimated intrinsics, pixels.
            p_initial_px, p_desired_px: (n, 2) images at a = 0 and a = 1, pixels.
            units: the units of the poses and points ("m" or "normalized").
            image_size: (width, height) pixels; default twice the principal point.
        """
        K = np.asarray(K_hat, float)
        xi_ini, xi_des = aligned_euler_parameters(X_D0.rotation().matrix(), X_D1.rotation().matrix())
        translation = TranslationFamily(X_D0.translation(), X_D1.translation(), 1).coefficients()
        size = image_size or (int(round(2 * K[0, 2])), int(round(2 * K[1, 2])))
        super().__init__(status="reference", reason="straight line between two camera poses",
                         translation=translation, rotation=linear_rotation_coefficients(xi_ini, xi_des),
                         points_D=np.asarray(points_D, float), K_hat=K, image_size=size,
                         points_initial=np.asarray(p_initial_px, float),
                         points_desired=np.asarray(p_desired_px, float), units=units)

    @classmethod
    def from_plan(cls, plan: Plan) -> "StraightLineTrajectory":
        """The straight line between the plan's estimated endpoints, with the plan's data."""
        return cls(plan.camera_pose(0.0), plan.camera_pose(1.0), plan.points_D, plan.K_hat,
                   plan.image_points(0.0), plan.image_points(1.0), units=plan.units,
                   image_size=plan.image_size)


class EndpointCorrectedTrajectory:
    """An image trajectory moved to start and end on given images (eq. 28's corrections).

    p(a) = p_traj(a) + (1 - a) (p0 - p_traj(0)) + a (p1 - p_traj(1)) (`endpoint_corrections`).
    The planner is given noisy points; the controller should start from the image it sees and
    end on the image it was taught, so the simulator wraps the plan with the measured taught
    images.
    """

    def __init__(self, trajectory: ImageTrajectory, p0_px: np.ndarray, p1_px: np.ndarray):
        """Args: trajectory: the wrapped trajectory; p0_px, p1_px: (n, 2) images at a = 0 and 1."""
        self._trajectory = trajectory
        self._w = endpoint_corrections(np.asarray(trajectory.image_points(0.0), float),
                                       np.asarray(trajectory.image_points(1.0), float), p0_px, p1_px)

    def image_points(self, a: float | np.ndarray) -> np.ndarray:
        """(n, 2), or (N, n, 2) for an array a when the wrapped trajectory is vectorized."""
        return np.asarray(self._trajectory.image_points(a), float) + evaluate(self._w, a, axis=1)

    def image_points_rate(self, a: float | np.ndarray) -> np.ndarray:
        return (np.asarray(self._trajectory.image_points_rate(a), float)
                + evaluate(derivative(self._w, axis=1), a, axis=1))

    def depths(self, a: float) -> np.ndarray:
        return np.asarray(self._trajectory.depths(a), float)


class PlannedReference(LeafSystem):
    """Reference source: s*(t) = p(a(t)), ds*/dt = dp/da(a(t)) da/dt, Z*(t) = depths(a(t)).

    a(t) is the quintic timing law (quintic_timing) reaching 1 at `duration_s` and staying there.
    Outputs depend on time only. With `sample_period_s` the reference is tabulated once at
    t = k * sample_period_s (vectorised when the trajectory accepts arrays of a, as a Plan does);
    those times are then looked up exactly and other times are evaluated directly.

    .. pydrake_system::

        name: PlannedReference
        output_ports:
        - reference_features
        - reference_rate
        - reference_depths
        - abscissa

    Ports:
        reference_features: (2n,) s*(t), pixels (u1, v1, u2, v2, ...).
        reference_rate: (2n,) ds*/dt, pixels per second.
        reference_depths: (n,) Z*(t), plan units.
        abscissa: (2,) [a(t), da/dt (1/s)].
    """

    def __init__(self, trajectory: ImageTrajectory, duration_s: float,
                 sample_period_s: float | None = None):
        """Args:
            trajectory: a Plan or any ImageTrajectory.
            duration_s: time at which a reaches 1, seconds.
            sample_period_s: period of the exact lookup table (e.g. the control period), or None.
        """
        super().__init__()
        self._trajectory = trajectory
        self._duration = float(duration_s)
        self._memo: tuple[float, tuple[np.ndarray, np.ndarray, np.ndarray]] | None = None
        n = len(np.asarray(trajectory.depths(0.0)))
        self._period = sample_period_s
        self._table = self._tabulate(sample_period_s) if sample_period_s else None
        self._final = self._evaluate(np.array([1.0]), np.array([0.0]))
        time_only = {self.time_ticket()}
        self.DeclareVectorOutputPort("reference_features", 2 * n, self._calc_features,
                                     prerequisites_of_calc=time_only)
        self.DeclareVectorOutputPort("reference_rate", 2 * n, self._calc_rate,
                                     prerequisites_of_calc=time_only)
        self.DeclareVectorOutputPort("reference_depths", n, self._calc_depths,
                                     prerequisites_of_calc=time_only)
        self.DeclareVectorOutputPort("abscissa", 2, self._calc_abscissa,
                                     prerequisites_of_calc=time_only)

    def abscissa(self, t: float) -> tuple[float, float]:
        """(a(t), da/dt) of the timing law."""
        return quintic_timing(t, self._duration)

    def _evaluate(self, a: np.ndarray, rate: np.ndarray) -> tuple[np.ndarray, ...]:
        """(N, 2n) features, (N, 2n) rates, (N, n) depths at abscissae a with da/dt = rate."""
        traj = self._trajectory
        try:
            p, dp, z = traj.image_points(a), traj.image_points_rate(a), traj.depths(a)
            if np.ndim(p) != 3 or np.ndim(z) != 2:
                raise ValueError("not vectorised")
        except (TypeError, ValueError):
            p = np.array([traj.image_points(x) for x in a])
            dp = np.array([traj.image_points_rate(x) for x in a])
            z = np.array([traj.depths(x) for x in a])
        N = len(a)
        p, dp = np.asarray(p, float).reshape(N, -1), np.asarray(dp, float).reshape(N, -1)
        return p, rate[:, None] * dp, np.asarray(z, float).reshape(N, -1)

    def _tabulate(self, period: float) -> tuple[np.ndarray, ...]:
        times = np.arange(int(np.ceil(self._duration / period)) + 1) * period
        a, rate = np.array([self.abscissa(t) for t in times]).T
        return self._evaluate(a, rate)

    def reference(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(s*(t) (2n,), ds*/dt (2n,), Z*(t) (n,)), evaluated once per time (pure in t)."""
        if self._memo is not None and self._memo[0] == t:
            return self._memo[1]
        if t >= self._duration:
            values = tuple(v[0] for v in self._final)
        else:
            k = int(round(t / self._period)) if self._period else -1
            if self._table is not None and abs(k * self._period - t) < 1e-9:
                values = tuple(v[k] for v in self._table)
            else:
                a, rate = self.abscissa(t)
                values = tuple(v[0] for v in self._evaluate(np.array([a]), np.array([rate])))
        self._memo = (t, values)
        return values

    def _calc_features(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self.reference(context.get_time())[0])

    def _calc_rate(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self.reference(context.get_time())[1])

    def _calc_depths(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self.reference(context.get_time())[2])

    def _calc_abscissa(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(list(self.abscissa(context.get_time())))
