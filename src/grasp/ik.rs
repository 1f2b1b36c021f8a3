//! Inverse kinematics of the 7-DoF arm on the engine's frame Jacobians ([`RobotModel`]).
//!
//! Levenberg–Marquardt with adaptive damping on the pose error of one site, joint limits as
//! box constraints (iterates clamped, joints pinned at a limit drop out of the step), a
//! null-space term pulling towards a rest posture, and deterministic restarts when an attempt
//! stalls. The solver owns a [`RobotModel`] with scratch state, so it never disturbs a running
//! simulation.

use nalgebra::{Matrix3, Point3, SMatrix, SVector, Unit, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::geometry::Pose;
use crate::sim::physics::{ArmLimits, RobotFrame, RobotModel};
use crate::sim::spec::ARM_HOME;

type Jacobian = SMatrix<f64, 6, 7>;
type Joints = SVector<f64, 7>;

/// Why an IK query failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IkError {
    /// No attempt got within tolerance; the best attempt's residuals and configuration.
    #[error(
        "IK target unreachable: the best of {attempts} attempts stopped {position_error_m:.3e} m and \
         {rotation_error_rad:.3e} rad from it"
    )]
    Unreachable {
        /// Remaining position error of the best attempt, metres.
        position_error_m: f64,
        /// Remaining rotation (or approach-axis) error of the best attempt, radians.
        rotation_error_rad: f64,
        /// The best attempt's joint configuration (within the joint limits).
        best_q: [f64; 7],
        /// Attempts made (first try plus restarts).
        attempts: usize,
    },
    /// The target or the seed holds NaN or infinity.
    #[error("IK {what} is not finite")]
    NonFinite {
        /// Which input: "target" or "seed".
        what: &'static str,
    },
}

/// What the site should reach, in the world frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum IkTarget {
    /// Full 6D pose of the site.
    Pose(Pose),
    /// Position plus one site axis pointing along a world direction; rotation about that axis
    /// is free (a 5D task: the spare freedom goes to the posture term).
    Approach {
        /// Site origin, world frame.
        position: Point3<f64>,
        /// Direction the site axis must point along, world frame.
        axis: Unit<Vector3<f64>>,
        /// The constrained axis in the site frame (the TCP's z points along the fingers).
        site_axis: Unit<Vector3<f64>>,
    },
}

impl IkTarget {
    /// A position with the site's z axis along `axis` (world frame).
    pub fn approach(position: Point3<f64>, axis: Unit<Vector3<f64>>) -> Self {
        IkTarget::Approach { position, axis, site_axis: Vector3::z_axis() }
    }

    fn is_finite(&self) -> bool {
        match self {
            IkTarget::Pose(p) => {
                p.translation.vector.iter().all(|v| v.is_finite()) && p.rotation.coords.iter().all(|v| v.is_finite())
            }
            IkTarget::Approach { position, axis, site_axis } => {
                position.iter().chain(axis.iter()).chain(site_axis.iter()).all(|v| v.is_finite())
            }
        }
    }
}

/// Solver settings. The defaults suit the LWR 4+ at table scale.
#[derive(Clone, Debug, PartialEq)]
pub struct IkConfig {
    /// Position tolerance, metres.
    pub position_tolerance_m: f64,
    /// Rotation (or approach-axis) tolerance, radians.
    pub rotation_tolerance_rad: f64,
    /// Iterations per attempt.
    pub max_iterations: usize,
    /// Extra attempts from perturbed seeds after the first one fails.
    pub restarts: usize,
    /// Posture the null-space term pulls towards, radians.
    pub rest_posture: [f64; 7],
    /// Fraction of the remaining posture offset removed per iteration (in the null space).
    pub posture_gain: f64,
    /// Distance kept from each joint limit, radians.
    pub limit_margin_rad: f64,
    /// Largest change of any joint per iteration, radians (keeps steps in the linear regime).
    pub max_step_rad: f64,
    /// Metres per radian when position and rotation errors are weighed in one cost
    /// (about the hand's length: 1° of wrist error then counts like ~3.5 mm).
    pub rotation_weight_m: f64,
    /// Hand configuration of the scratch model, actuator order as [`crate::sim::Physics::set_hand_q`]
    /// (matters only for sites on the fingers).
    pub hand_q: [f64; 7],
}

impl Default for IkConfig {
    fn default() -> Self {
        IkConfig {
            position_tolerance_m: 1e-4,
            rotation_tolerance_rad: 1e-3,
            max_iterations: 100,
            restarts: 12,
            rest_posture: ARM_HOME,
            posture_gain: 0.1,
            limit_margin_rad: 1e-3,
            max_step_rad: 0.4,
            rotation_weight_m: 0.2,
            hand_q: [0.0; 7],
        }
    }
}

/// A converged IK answer.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IkSolution {
    /// Arm joint positions, radians, within the joint limits.
    pub q: [f64; 7],
    /// Remaining position error, metres.
    pub position_error_m: f64,
    /// Remaining rotation (or approach-axis) error, radians.
    pub rotation_error_rad: f64,
    /// Iterations over all attempts.
    pub iterations: usize,
    /// Restarts needed (0: the seed itself converged).
    pub restarts: usize,
}

/// Per-call overrides used by the trajectory code (continuation wants no restarts and no
/// posture drift).
#[derive(Clone, Copy, Debug)]
pub(crate) struct SolveOptions {
    pub restarts: usize,
    pub posture_gain: f64,
    pub min_iterations: usize,
}

/// Damping bounds of the Levenberg–Marquardt loop (JᵀJ is O(0.01–1) here).
const LAMBDA_START: f64 = 1e-3;
const LAMBDA_MIN: f64 = 1e-9;
const LAMBDA_MAX: f64 = 1e4;

/// Inverse kinematics for the arm joints, moving one site.
pub struct IkSolver {
    robot: Box<dyn RobotModel>,
    /// The arm configuration the robot's kinematics was last computed at, while it stands:
    /// a Cartesian line's every sample starts where the last one ended, and the kinematics of
    /// the whole scene is the solver's largest cost.
    kinematics_at: Option<[u64; 7]>,
    frame: RobotFrame,
    limits: ArmLimits,
    /// Settings; may be changed between calls.
    pub config: IkConfig,
}

impl std::fmt::Debug for IkSolver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("IkSolver").field("frame", &self.frame).field("config", &self.config).finish()
    }
}

/// Residuals of one configuration.
struct Residual {
    /// Weighted 6-vector (position; rotation · weight).
    error: SVector<f64, 6>,
    position_m: f64,
    rotation_rad: f64,
}

impl Residual {
    fn cost(&self) -> f64 {
        self.error.norm_squared()
    }
}

impl IkSolver {
    /// A solver moving `frame` of `robot` (its scratch state becomes the solver's), with
    /// default settings.
    pub fn new(robot: Box<dyn RobotModel>, frame: RobotFrame) -> Self {
        let limits = robot.arm_limits();
        let mut solver = IkSolver { robot, kinematics_at: None, frame, limits, config: IkConfig::default() };
        solver.apply_hand();
        solver
    }

    /// A solver for the tool centre point between the fingers.
    pub fn tcp(robot: Box<dyn RobotModel>) -> Self {
        Self::new(robot, RobotFrame::Tcp)
    }

    /// A solver for the arm's flange.
    pub fn flange(robot: Box<dyn RobotModel>) -> Self {
        Self::new(robot, RobotFrame::Flange)
    }

    /// A solver with the given settings.
    pub fn with_config(mut self, config: IkConfig) -> Self {
        self.config = config;
        self.apply_hand();
        self
    }

    /// The arm's joint limits.
    pub fn limits(&self) -> &ArmLimits {
        &self.limits
    }

    /// The frame being moved.
    pub fn frame(&self) -> RobotFrame {
        self.frame
    }

    /// Sets the hand configuration of the scratch model (actuator order, knuckle coupled).
    pub fn set_hand_q(&mut self, hand_q: &[f64; 7]) {
        self.config.hand_q = *hand_q;
        self.apply_hand();
    }

    fn apply_hand(&mut self) {
        let q = self.config.hand_q;
        self.robot.set_hand_q(&q);
        self.kinematics_at = None;
    }

    /// World pose of the site at arm configuration `q` (forward kinematics).
    pub fn forward_kinematics(&mut self, q: &[f64; 7]) -> Pose {
        self.set_q(q);
        self.site_pose()
    }

    /// Solves for a world-frame pose of the site, starting from `seed`.
    pub fn solve(&mut self, target: &Pose, seed: &[f64; 7]) -> Result<IkSolution, IkError> {
        self.solve_target(&IkTarget::Pose(*target), seed)
    }

    /// Solves for a position with the site's z axis along `axis` (world frame); rotation about
    /// the axis is left to the posture term.
    pub fn solve_approach(
        &mut self,
        position: &Point3<f64>,
        axis: &Unit<Vector3<f64>>,
        seed: &[f64; 7],
    ) -> Result<IkSolution, IkError> {
        self.solve_target(&IkTarget::approach(*position, *axis), seed)
    }

    /// Solves for any [`IkTarget`], starting from `seed`.
    pub fn solve_target(&mut self, target: &IkTarget, seed: &[f64; 7]) -> Result<IkSolution, IkError> {
        let opts =
            SolveOptions { restarts: self.config.restarts, posture_gain: self.config.posture_gain, min_iterations: 0 };
        self.solve_with(target, seed, opts)
    }

    pub(crate) fn solve_with(
        &mut self,
        target: &IkTarget,
        seed: &[f64; 7],
        opts: SolveOptions,
    ) -> Result<IkSolution, IkError> {
        if !target.is_finite() {
            return Err(IkError::NonFinite { what: "target" });
        }
        if !seed.iter().all(|v| v.is_finite()) {
            return Err(IkError::NonFinite { what: "seed" });
        }
        let mut total_iterations = 0;
        let mut best: Option<([f64; 7], f64, f64, f64)> = None;
        for attempt in 0..=opts.restarts {
            let start = self.restart_seed(seed, attempt, opts.restarts);
            let (q, res, iterations, converged) = self.attempt(target, &start, opts);
            total_iterations += iterations;
            if converged {
                return Ok(IkSolution {
                    q,
                    position_error_m: res.position_m,
                    rotation_error_rad: res.rotation_rad,
                    iterations: total_iterations,
                    restarts: attempt,
                });
            }
            if best.is_none_or(|b| res.cost() < b.3) {
                best = Some((q, res.position_m, res.rotation_rad, res.cost()));
            }
        }
        let (best_q, position_error_m, rotation_error_rad, _) = best.expect("at least one attempt ran");
        Err(IkError::Unreachable { position_error_m, rotation_error_rad, best_q, attempts: opts.restarts + 1 })
    }

    /// Seed of attempt `k`: the caller's seed first, then growing perturbations of it, then
    /// (second half) uniform samples of the joint box. Seeded by `k` alone, so every call with
    /// the same inputs gives the same answer.
    fn restart_seed(&self, seed: &[f64; 7], k: usize, restarts: usize) -> [f64; 7] {
        let range = self.margin_limits();
        if k == 0 {
            return std::array::from_fn(|i| seed[i].clamp(range[i][0], range[i][1]));
        }
        let mut rng = ChaCha8Rng::seed_from_u64(0x1c5e_ed00 + k as u64);
        if k <= restarts / 2 {
            let spread = 0.3 * k as f64;
            std::array::from_fn(|i| (seed[i] + rng.random_range(-spread..=spread)).clamp(range[i][0], range[i][1]))
        } else {
            std::array::from_fn(|i| rng.random_range(range[i][0]..=range[i][1]))
        }
    }

    /// Joint limits shrunk by the margin.
    fn margin_limits(&self) -> [[f64; 2]; 7] {
        let m = self.config.limit_margin_rad;
        self.limits.range.map(|[lo, hi]| {
            let m = m.min(0.25 * (hi - lo));
            [lo + m, hi - m]
        })
    }

    /// One Levenberg–Marquardt run from `start`: (q, residual, iterations, converged).
    fn attempt(
        &mut self,
        target: &IkTarget,
        start: &[f64; 7],
        opts: SolveOptions,
    ) -> ([f64; 7], Residual, usize, bool) {
        let range = self.margin_limits();
        let rest = Joints::from(self.config.rest_posture);
        let mut q = Joints::from(*start);
        let mut lambda = LAMBDA_START;
        self.set_q(&q.into());
        let mut res = self.residual(target);
        let mut iterations = 0;
        while iterations < self.config.max_iterations {
            if iterations >= opts.min_iterations && self.within_tolerance(&res) {
                return (q.into(), res, iterations, true);
            }
            iterations += 1;
            let jac = self.task_jacobian(target);
            let mut accepted = false;
            // Posture only on the first trial: after a rejection, plain LM steps guarantee descent.
            let mut posture = opts.posture_gain;
            while lambda <= LAMBDA_MAX {
                let dq = self.step(&jac, &res.error, &q, &rest, lambda, posture, &range);
                let q_new = clamp(&(q + dq), &range);
                self.set_q(&q_new.into());
                let res_new = self.residual(target);
                if res_new.cost() < res.cost() || self.within_tolerance(&res_new) {
                    q = q_new;
                    res = res_new;
                    lambda = (lambda * 0.3).max(LAMBDA_MIN);
                    accepted = true;
                    break;
                }
                lambda *= 8.0;
                posture = 0.0;
            }
            if !accepted {
                // A local minimum (or a limit) holds it: let the caller restart.
                break;
            }
        }
        let converged = iterations >= opts.min_iterations && self.within_tolerance(&res);
        (q.into(), res, iterations, converged)
    }

    fn within_tolerance(&self, res: &Residual) -> bool {
        res.position_m <= self.config.position_tolerance_m && res.rotation_rad <= self.config.rotation_tolerance_rad
    }

    /// The damped step: task part plus posture in the (damped) null space. Joints pinned at a
    /// limit and pushed outwards are removed and the step recomputed, so the others take over.
    #[allow(clippy::too_many_arguments)]
    fn step(
        &self,
        jac: &Jacobian,
        error: &SVector<f64, 6>,
        q: &Joints,
        rest: &Joints,
        lambda: f64,
        posture_gain: f64,
        range: &[[f64; 2]; 7],
    ) -> Joints {
        let mut free = [true; 7];
        let mut dq = Joints::zeros();
        for _ in 0..3 {
            let mut j = *jac;
            for (c, &f) in free.iter().enumerate() {
                if !f {
                    j.column_mut(c).fill(0.0);
                }
            }
            let jtj = j.transpose() * j;
            let h = jtj + SMatrix::<f64, 7, 7>::identity() * lambda;
            let Some(chol) = h.cholesky() else { return Joints::zeros() };
            let mut task = chol.solve(&(j.transpose() * error));
            let mut pull = (rest - q) * posture_gain;
            for c in 0..7 {
                if !free[c] {
                    pull[c] = 0.0;
                }
            }
            // N = I − H⁻¹JᵀJ: the posture pull minus what the task would feel of it.
            let null = pull - chol.solve(&(jtj * pull));
            task += null;
            dq = task;
            let mut changed = false;
            for c in 0..7 {
                let at_lo = q[c] <= range[c][0] + 1e-12 && dq[c] < 0.0;
                let at_hi = q[c] >= range[c][1] - 1e-12 && dq[c] > 0.0;
                if free[c] && (at_lo || at_hi) {
                    free[c] = false;
                    changed = true;
                }
            }
            if !changed {
                break;
            }
        }
        for c in 0..7 {
            if !free[c] {
                dq[c] = 0.0;
            }
        }
        // Keep steps in the linear regime.
        let largest = dq.amax();
        if largest > self.config.max_step_rad {
            dq *= self.config.max_step_rad / largest;
        }
        dq
    }

    fn set_q(&mut self, q: &[f64; 7]) {
        // Bit for bit: -0.0 and 0.0 compare equal but need not give the same kinematics.
        let bits = q.map(f64::to_bits);
        if self.kinematics_at == Some(bits) {
            return;
        }
        self.robot.set_arm_q(q);
        self.robot.kinematics();
        self.kinematics_at = Some(bits);
    }

    fn site_pose(&self) -> Pose {
        self.robot.frame_pose(self.frame)
    }

    /// Residual at the configuration last set.
    fn residual(&self, target: &IkTarget) -> Residual {
        let pose = self.site_pose();
        let w = self.config.rotation_weight_m;
        let (dp, dr, angle) = match target {
            IkTarget::Pose(t) => {
                let dp = t.translation.vector - pose.translation.vector;
                // World-frame rotation vector taking the site's orientation to the target's.
                let dr = (t.rotation * pose.rotation.inverse()).scaled_axis();
                (dp, dr, pose.rotation.angle_to(&t.rotation))
            }
            IkTarget::Approach { position, axis, site_axis } => {
                let dp = position.coords - pose.translation.vector;
                let a = Unit::new_normalize(pose.rotation * site_axis.into_inner());
                let dr = UnitQuaternion::rotation_between_axis(&a, axis)
                    // Antiparallel axes: any perpendicular turn works; take one deterministically.
                    .unwrap_or_else(|| {
                        let perp =
                            Unit::new_normalize(a.cross(&Vector3::x()).try_normalize(1e-6).unwrap_or(Vector3::y()));
                        UnitQuaternion::from_axis_angle(&perp, std::f64::consts::PI)
                    })
                    .scaled_axis();
                (dp, dr, a.angle(axis))
            }
        };
        let mut error = SVector::<f64, 6>::zeros();
        error.fixed_rows_mut::<3>(0).copy_from(&dp);
        error.fixed_rows_mut::<3>(3).copy_from(&(dr * w));
        Residual { error, position_m: dp.norm(), rotation_rad: angle }
    }

    /// The weighted task Jacobian over the arm joints at the configuration last set.
    fn task_jacobian(&mut self, target: &IkTarget) -> Jacobian {
        let w = self.config.rotation_weight_m;
        let mut jac: Jacobian = self.robot.jacobian(self.frame);
        for c in 0..7 {
            for r in 3..6 {
                jac[(r, c)] *= w;
            }
        }
        if let IkTarget::Approach { site_axis, .. } = target {
            // Rotation about the approach axis does not matter: project it out.
            let a = self.site_pose().rotation * site_axis.into_inner();
            let p = Matrix3::identity() - a * a.transpose();
            let rot = p * jac.fixed_rows::<3>(3);
            jac.fixed_rows_mut::<3>(3).copy_from(&rot);
        }
        jac
    }
}

fn clamp(q: &Joints, range: &[[f64; 2]; 7]) -> Joints {
    Joints::from_fn(|i, _| q[i].clamp(range[i][0], range[i][1]))
}
