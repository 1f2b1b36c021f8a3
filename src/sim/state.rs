//! One running simulation: an `MjData` over a shared [`Scene`], explicit state, checked steps.

use std::sync::Arc;

use mujoco_rs::prelude::*;
use nalgebra::{Point3, UnitQuaternion, Vector3};

use super::scene::{ARM_HOME, Scene};
use super::tactile::{self, Tactile};
use crate::geometry::pose::pose_from_mujoco;
use crate::geometry::{Camera, Pose};

/// A failure of the simulation itself (the trial that hit it fails; the run goes on).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    /// MuJoCo raised a warning (instability, contact buffer full, bad inertia, ...).
    #[error("MuJoCo warning at t = {time:.3} s: {warning} (info {info})")]
    Warning {
        /// Simulation time.
        time: f64,
        /// Warning kind.
        warning: String,
        /// MuJoCo's info field (usually the offending index).
        info: i32,
    },
    /// The state became non-finite.
    #[error("non-finite simulation state at t = {time:.3} s")]
    NonFinite {
        /// Simulation time.
        time: f64,
    },
}

const WARNING_NAMES: [&str; 9] = [
    "inertia",
    "contact buffer full",
    "constraint buffer full",
    "vertex buffer full",
    "bad qpos",
    "bad qvel",
    "bad qacc",
    "bad ctrl",
    "timer",
];

/// Where object `i` waits while another object is on the table: on the floor, behind both
/// cameras (they look towards +x+y and down), far enough apart not to touch.
pub fn parking_pose(i: usize) -> Pose {
    Pose::translation(-3.0 - 0.5 * i as f64, -3.0, -0.5)
}

/// An `MjData` bound to a scene.
pub struct Sim {
    scene: Arc<Scene>,
    data: MjData<Arc<MjModel>>,
}

impl Sim {
    /// A simulation at the home pose, objects at their scene poses.
    pub fn new(scene: Arc<Scene>) -> Self {
        let data = MjData::new(scene.model.clone());
        let mut sim = Sim { scene, data };
        sim.reset();
        sim
    }

    /// The scene.
    pub fn scene(&self) -> &Arc<Scene> {
        &self.scene
    }

    /// Raw MuJoCo data (read).
    pub fn data(&self) -> &MjData<Arc<MjModel>> {
        &self.data
    }

    /// Raw MuJoCo data (write). Call [`Sim::forward`] after changing positions.
    pub fn data_mut(&mut self) -> &mut MjData<Arc<MjModel>> {
        &mut self.data
    }

    /// Resets to the model's defaults, then puts the arm at home with matching servo targets.
    pub fn reset(&mut self) {
        self.data.reset();
        let idx = self.scene.index.clone();
        self.set_arm_q(&ARM_HOME);
        self.set_arm_target(&ARM_HOME);
        for &a in &idx.hand_actuator {
            self.data.ctrl_mut()[a] = 0.0;
        }
        self.forward();
    }

    /// Runs `mj_forward` (positions to kinematics, contacts, sensors).
    pub fn forward(&mut self) {
        self.data.forward();
    }

    /// Sets object `i`'s sliding friction on all its geoms (they have contact priority, so this
    /// is the coefficient of every contact the object makes) and its mass and inertia to
    /// `mass_scale` times those of `base` (the scene as compiled). The scene's model must be
    /// this simulation's own ([`Scene::with_own_model`]): other simulations sharing it would
    /// see the change.
    pub fn set_object_physics(&mut self, base: &Scene, i: usize, friction: f64, mass_scale: f64) {
        let body = self.scene.index.object_body[i];
        let m = self.scene.model.ffi();
        let (ngeom, nbody) = (m.ngeom as usize, m.nbody as usize);
        let geom_body = self.scene.model.geom_bodyid();
        let base_mass = base.model.body_mass()[body];
        let base_inertia = base.model.body_inertia()[body];
        // SAFETY: the arrays are MuJoCo-owned buffers of the stated sizes; this worker owns
        // the model (see above) and nothing reads it concurrently.
        unsafe {
            let friction_buf = std::slice::from_raw_parts_mut(m.geom_friction, 3 * ngeom);
            for g in (0..ngeom).filter(|&g| geom_body[g] as usize == body) {
                friction_buf[3 * g] = friction;
            }
            std::slice::from_raw_parts_mut(m.body_mass, nbody)[body] = base_mass * mass_scale;
            let inertia = std::slice::from_raw_parts_mut(m.body_inertia, 3 * nbody);
            for k in 0..3 {
                inertia[3 * body + k] = base_inertia[k] * mass_scale;
            }
            mujoco_rs::mujoco_c::mj_setConst(m as *const _ as *mut _, self.data.ffi_mut());
        }
    }

    /// Simulation time, seconds.
    pub fn time(&self) -> f64 {
        self.data.time()
    }

    /// Timestep, seconds.
    pub fn timestep(&self) -> f64 {
        self.scene.model.opt().timestep
    }

    /// Advances `n` steps; stops at the first MuJoCo warning or non-finite state.
    pub fn step(&mut self, n: usize) -> Result<(), SimError> {
        for _ in 0..n {
            let before: Vec<i32> = self.data.warning().iter().map(|w| w.number).collect();
            self.data.step();
            let after = self.data.warning();
            for (k, (b, w)) in before.iter().zip(after.iter()).enumerate() {
                // The timer "warning" is informational.
                if w.number > *b && k < 8 {
                    return Err(SimError::Warning {
                        time: self.data.time(),
                        warning: WARNING_NAMES[k].into(),
                        info: w.lastinfo,
                    });
                }
            }
            if !self.data.qpos().iter().all(|v| v.is_finite()) || !self.data.qvel().iter().all(|v| v.is_finite()) {
                return Err(SimError::NonFinite { time: self.data.time() });
            }
        }
        Ok(())
    }

    /// Arm joint positions, radians.
    pub fn arm_q(&self) -> [f64; 7] {
        let q = self.data.qpos();
        self.scene.index.arm_qpos.map(|a| q[a])
    }

    /// Arm joint velocities, rad/s.
    pub fn arm_qd(&self) -> [f64; 7] {
        let v = self.data.qvel();
        self.scene.index.arm_dof.map(|a| v[a])
    }

    /// Sets the arm joint positions directly (teleport; zero velocity).
    pub fn set_arm_q(&mut self, q: &[f64; 7]) {
        let idx = self.scene.index.clone();
        for i in 0..7 {
            self.data.qpos_mut()[idx.arm_qpos[i]] = q[i];
            self.data.qvel_mut()[idx.arm_dof[i]] = 0.0;
        }
    }

    /// Commands the joint impedance controller's position targets.
    pub fn set_arm_target(&mut self, q: &[f64; 7]) {
        let idx = &self.scene.index.arm_actuator;
        for i in 0..7 {
            self.data.ctrl_mut()[idx[i]] = q[i];
        }
    }

    /// Hand joint positions in [`super::scene::HAND_JOINTS`] order.
    pub fn hand_q(&self) -> [f64; 8] {
        let q = self.data.qpos();
        self.scene.index.hand_qpos.map(|a| q[a])
    }

    /// Commands hand joint velocities (rad/s) in [`super::scene::HAND_ACTUATORS`] order.
    pub fn set_hand_velocity(&mut self, v: &[f64; 7]) {
        let idx = &self.scene.index.hand_actuator;
        for i in 0..7 {
            self.data.ctrl_mut()[idx[i]] = v[i];
        }
    }

    /// Teleports the hand joints (and their integrated-velocity servo states) to `q`
    /// ([`super::scene::HAND_ACTUATORS`] order; the second knuckle follows the first).
    pub fn set_hand_q(&mut self, q: &[f64; 7]) {
        let idx = self.scene.index.clone();
        let model = self.scene.model.clone();
        let act_adr = model.actuator_actadr();
        for i in 0..7 {
            self.data.qpos_mut()[idx.hand_qpos[i]] = q[i];
            let a = act_adr[idx.hand_actuator[i]];
            if a >= 0 {
                self.data.act_mut()[a as usize] = q[i];
            }
            self.data.ctrl_mut()[idx.hand_actuator[i]] = 0.0;
        }
        self.data.qpos_mut()[idx.hand_qpos[7]] = q[0];
    }

    /// World pose of object `i` (its model frame).
    pub fn object_pose(&self, i: usize) -> Pose {
        let b = self.scene.index.object_body[i];
        pose_from_mujoco(&self.data.xpos()[b], &self.data.xmat()[b])
    }

    /// Linear and angular speed of object `i`.
    pub fn object_speed(&self, i: usize) -> (f64, f64) {
        let d = self.scene.index.object_dof[i];
        let v = self.data.qvel();
        (Vector3::new(v[d], v[d + 1], v[d + 2]).norm(), Vector3::new(v[d + 3], v[d + 4], v[d + 5]).norm())
    }

    /// Places object `i` at a world pose with zero velocity.
    pub fn set_object_pose(&mut self, i: usize, pose: &Pose) {
        let a = self.scene.index.object_qpos[i];
        let d = self.scene.index.object_dof[i];
        let t = pose.translation.vector;
        let q = pose.rotation;
        let qpos = self.data.qpos_mut();
        qpos[a..a + 7].copy_from_slice(&[t.x, t.y, t.z, q.w, q.i, q.j, q.k]);
        self.data.qvel_mut()[d..d + 6].fill(0.0);
    }

    /// Parks every object but `keep` on the floor behind the cameras, out of every view.
    pub fn park_objects_except(&mut self, keep: Option<usize>) {
        for i in 0..self.scene.index.object_body.len() {
            if Some(i) != keep {
                self.set_object_pose(i, &parking_pose(i));
            }
        }
    }

    /// World pose of a site.
    pub fn site_pose(&self, site: usize) -> Pose {
        pose_from_mujoco(&self.data.site_xpos()[site], &self.data.site_xmat()[site])
    }

    /// World pose of a body.
    pub fn body_pose(&self, body: usize) -> Pose {
        pose_from_mujoco(&self.data.xpos()[body], &self.data.xmat()[body])
    }

    /// The arm flange's world pose.
    pub fn flange_pose(&self) -> Pose {
        self.site_pose(self.scene.index.flange_site)
    }

    /// Camera `i` as the OpenCV model of its current MuJoCo pose.
    pub fn camera(&self, i: usize) -> Camera {
        let spec = &self.scene.spec.cameras[i];
        let c = self.scene.index.camera[i];
        let world_from_mj = pose_from_mujoco(&self.data.cam_xpos()[c], &self.data.cam_xmat()[c]);
        Camera::from_mujoco(&spec.name, spec.width, spec.height, spec.fovy, &world_from_mj)
    }

    /// The taxel grids.
    pub fn tactile(&self) -> Tactile {
        tactile::read(&self.data, &self.scene.model, &self.scene.index)
    }

    /// MuJoCo's `touch` sensor per pad, newton.
    pub fn pad_touch(&self) -> [f64; 6] {
        tactile::touch_sensors(&self.data, &self.scene.index)
    }

    /// Lets the objects settle until they are still (or `max_s` passes); returns the time taken.
    pub fn settle(&mut self, max_s: f64, speed_tol: f64) -> Result<f64, SimError> {
        let start = self.time();
        let chunk = (0.05 / self.timestep()).ceil() as usize;
        loop {
            self.step(chunk)?;
            let still = (0..self.scene.index.object_body.len()).all(|i| {
                let (v, w) = self.object_speed(i);
                v < speed_tol && w < 10.0 * speed_tol
            });
            if still || self.time() - start >= max_s {
                return Ok(self.time() - start);
            }
        }
    }

    /// Lowest point of object `i`'s surface in the world (metres).
    pub fn object_min_z(&self, i: usize) -> f64 {
        let pose = self.object_pose(i);
        let obj = &self.scene.spec.objects[i].0;
        obj.mesh.vertices.iter().map(|v: &Point3<f64>| (pose * v).z).fold(f64::INFINITY, f64::min)
    }

    /// Rotation of a body relative to the world.
    pub fn body_rotation(&self, body: usize) -> UnitQuaternion<f64> {
        self.body_pose(body).rotation
    }
}
