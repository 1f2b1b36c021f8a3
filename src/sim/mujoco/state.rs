//! One running MuJoCo simulation: an `MjData` over a shared [`Scene`], explicit state, checked
//! steps; the [`Physics`] implementation.

use std::sync::Arc;

use mujoco_rs::prelude::*;
use nalgebra::{Point3, UnitQuaternion, Vector3};

use super::contacts::ContactClassifier;
use super::kinematics::MujocoRobot;
use super::scene::Scene;
use super::{tactile, visuals};
use crate::geometry::pose::pose_from_mujoco;
use crate::geometry::{Camera, Pose};
use crate::render::Lighting;
use crate::sim::physics::{Physics, RobotContact, RobotLink, RobotModel, SimError, TableTop, Visual};
use crate::sim::spec::{ARM_HOME, SceneSpec};
use crate::sim::tactile::{PAD_COUNT, Tactile};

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

/// An `MjData` bound to a scene: MuJoCo's [`Physics`].
pub struct Sim {
    scene: Arc<Scene>,
    data: MjData<Arc<MjModel>>,
    /// Mass and inertia of each object as compiled: per-trial scales start from these.
    nominal_mass: Vec<(f64, [f64; 3])>,
    /// Contact classes with respect to each object.
    contacts: Vec<ContactClassifier>,
}

impl Sim {
    /// A simulation at the home pose, objects at their scene poses.
    pub fn new(scene: Arc<Scene>) -> Self {
        let data = MjData::new(scene.model.clone());
        let (mass, inertia) = (scene.model.body_mass(), scene.model.body_inertia());
        let nominal_mass = scene.index.object_body.iter().map(|&b| (mass[b], inertia[b])).collect();
        let contacts = (0..scene.spec.objects.len()).map(|i| ContactClassifier::new(&scene, i)).collect();
        let mut sim = Sim { scene, data, nominal_mass, contacts };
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

    /// Raw MuJoCo data (write). Call [`Physics::forward`] after changing positions.
    pub fn data_mut(&mut self) -> &mut MjData<Arc<MjModel>> {
        &mut self.data
    }

    /// World pose of a site.
    pub fn site_pose(&self, site: usize) -> Pose {
        pose_from_mujoco(&self.data.site_xpos()[site], &self.data.site_xmat()[site])
    }

    /// World pose of a body.
    pub fn body_pose(&self, body: usize) -> Pose {
        pose_from_mujoco(&self.data.xpos()[body], &self.data.xmat()[body])
    }

    /// Rotation of a body relative to the world.
    pub fn body_rotation(&self, body: usize) -> UnitQuaternion<f64> {
        self.body_pose(body).rotation
    }

    /// The contact classes with respect to object `i` (none of the geoms is the object when
    /// `i` is out of range).
    fn classifier(&self, i: usize) -> Option<&ContactClassifier> {
        self.contacts.get(i)
    }
}

impl Physics for Sim {
    fn engine(&self) -> &'static str {
        "mujoco"
    }

    fn spec(&self) -> &SceneSpec {
        &self.scene.spec
    }

    fn robot_model(&self) -> Box<dyn RobotModel> {
        Box::new(MujocoRobot::new(self.scene.clone()))
    }

    fn reset(&mut self) {
        self.data.reset();
        let idx = self.scene.index.clone();
        self.set_arm_q(&ARM_HOME);
        self.set_arm_target(&ARM_HOME);
        for &a in &idx.hand_actuator {
            self.data.ctrl_mut()[a] = 0.0;
        }
        self.forward();
    }

    fn forward(&mut self) {
        self.data.forward();
    }

    /// The scene's model must be this simulation's own ([`Scene::with_own_model`]): other
    /// simulations sharing it would see the change. Pads have contact priority, so the
    /// friction, set on the pads, is the pad–object coefficient (with its torsional share).
    fn set_object_physics(&mut self, i: usize, friction: f64, mass_scale: f64) {
        let body = self.scene.index.object_body[i];
        let m = self.scene.model.ffi();
        let nbody = m.nbody as usize;
        let (base_mass, base_inertia) = self.nominal_mass[i];
        // SAFETY: the arrays are MuJoCo-owned buffers of the stated sizes; this worker owns
        // the model (see above) and nothing reads it concurrently.
        unsafe {
            super::scene::set_pad_friction(&self.scene.model, &self.scene.index, friction);
            std::slice::from_raw_parts_mut(m.body_mass, nbody)[body] = base_mass * mass_scale;
            let inertia = std::slice::from_raw_parts_mut(m.body_inertia, 3 * nbody);
            for k in 0..3 {
                inertia[3 * body + k] = base_inertia[k] * mass_scale;
            }
            mujoco_rs::mujoco_c::mj_setConst(m as *const _ as *mut _, self.data.ffi_mut());
        }
    }

    fn object_mass(&self, i: usize) -> f64 {
        self.scene.model.body_mass()[self.scene.index.object_body[i]]
    }

    fn set_object_force(&mut self, i: usize, force: &Vector3<f64>) {
        // MuJoCo applies xfrc_applied at the body's centre of mass.
        let body = self.scene.index.object_body[i];
        self.data.xfrc_applied_mut()[body] = [force.x, force.y, force.z, 0.0, 0.0, 0.0];
    }

    fn time(&self) -> f64 {
        self.data.time()
    }

    fn timestep(&self) -> f64 {
        self.scene.model.opt().timestep
    }

    fn step(&mut self, n: usize) -> Result<(), SimError> {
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

    fn arm_q(&self) -> [f64; 7] {
        let q = self.data.qpos();
        self.scene.index.arm_qpos.map(|a| q[a])
    }

    fn arm_qd(&self) -> [f64; 7] {
        let v = self.data.qvel();
        self.scene.index.arm_dof.map(|a| v[a])
    }

    fn set_arm_q(&mut self, q: &[f64; 7]) {
        let idx = self.scene.index.clone();
        for i in 0..7 {
            self.data.qpos_mut()[idx.arm_qpos[i]] = q[i];
            self.data.qvel_mut()[idx.arm_dof[i]] = 0.0;
        }
    }

    fn set_arm_target(&mut self, q: &[f64; 7]) {
        let idx = &self.scene.index.arm_actuator;
        for i in 0..7 {
            self.data.ctrl_mut()[idx[i]] = q[i];
        }
    }

    fn hand_q(&self) -> [f64; 8] {
        let q = self.data.qpos();
        self.scene.index.hand_qpos.map(|a| q[a])
    }

    fn set_hand_velocity(&mut self, v: &[f64; 7]) {
        let idx = &self.scene.index.hand_actuator;
        for i in 0..7 {
            self.data.ctrl_mut()[idx[i]] = v[i];
        }
    }

    fn set_hand_q(&mut self, q: &[f64; 7]) {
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

    fn hand_upper_limits(&self) -> [f64; 7] {
        let m = &self.scene.model;
        let range = m.jnt_range();
        let jnt = m.actuator_trnid();
        std::array::from_fn(|i| range[jnt[self.scene.index.hand_actuator[i]][0] as usize][1])
    }

    fn tcp_pose(&self) -> Pose {
        self.site_pose(self.scene.index.tcp_site)
    }

    fn flange_pose(&self) -> Pose {
        self.site_pose(self.scene.index.flange_site)
    }

    fn object_pose(&self, i: usize) -> Pose {
        self.body_pose(self.scene.index.object_body[i])
    }

    fn object_speed(&self, i: usize) -> (f64, f64) {
        let d = self.scene.index.object_dof[i];
        let v = self.data.qvel();
        (Vector3::new(v[d], v[d + 1], v[d + 2]).norm(), Vector3::new(v[d + 3], v[d + 4], v[d + 5]).norm())
    }

    fn set_object_pose(&mut self, i: usize, pose: &Pose) {
        let a = self.scene.index.object_qpos[i];
        let d = self.scene.index.object_dof[i];
        let t = pose.translation.vector;
        let q = pose.rotation;
        let qpos = self.data.qpos_mut();
        qpos[a..a + 7].copy_from_slice(&[t.x, t.y, t.z, q.w, q.i, q.j, q.k]);
        self.data.qvel_mut()[d..d + 6].fill(0.0);
    }

    fn table_top_z(&self) -> f64 {
        let g = self.scene.index.table_geom;
        self.data.geom_xpos()[g][2] + self.scene.model.geom_size()[g][2]
    }

    fn table_top(&self) -> TableTop {
        let g = self.scene.index.table_geom;
        let (p, h) = (self.data.geom_xpos()[g], self.scene.model.geom_size()[g]);
        TableTop { centre: Point3::new(p[0], p[1], p[2] + h[2]), half_extent: [h[0], h[1]] }
    }

    fn tactile(&self) -> Tactile {
        tactile::read(&self.data, &self.scene.model, &self.scene.index)
    }

    fn pad_touch(&self) -> [f64; PAD_COUNT] {
        tactile::touch_sensors(&self.data, &self.scene.index)
    }

    fn robot_collision(&self, object: usize, min_force_n: f64) -> Option<RobotContact> {
        match self.classifier(object) {
            Some(c) => c.robot_collision(&self.data, min_force_n),
            None => ContactClassifier::new(&self.scene, object).robot_collision(&self.data, min_force_n),
        }
    }

    fn pad_object_forces(&self, object: usize) -> [f64; PAD_COUNT] {
        self.classifier(object).map_or([0.0; PAD_COUNT], |c| c.pad_object_forces(&self.data))
    }

    fn robot_object_force(&self, object: usize) -> f64 {
        self.classifier(object).map_or(0.0, |c| c.robot_object_force(&self.data))
    }

    fn pad_object_contacts(&self, object: usize) -> [Option<Point3<f64>>; PAD_COUNT] {
        self.classifier(object)
            .map_or([None; PAD_COUNT], |c| c.pad_object_contacts(&self.data).map(|p| p.map(|(x, _)| Point3::from(x))))
    }

    fn camera(&self, i: usize) -> Camera {
        let spec = &self.scene.spec.cameras[i];
        let c = self.scene.index.camera[i];
        let world_from_mj = pose_from_mujoco(&self.data.cam_xpos()[c], &self.data.cam_xmat()[c]);
        Camera::from_mujoco(&spec.name, spec.width, spec.height, spec.fovy, &world_from_mj)
    }

    fn visuals(&self) -> Vec<Visual> {
        self.scene.visuals.items.iter().map(|(v, _)| v.clone()).collect()
    }

    fn labels(&self) -> Vec<(u16, String)> {
        self.scene.visuals.labels.clone()
    }

    fn visual_poses(&self) -> Vec<Pose> {
        visuals::poses(&self.scene.visuals, &self.data)
    }

    fn lighting(&self) -> Lighting {
        visuals::lighting(&self.scene.model, &self.data)
    }

    fn robot_links(&self) -> Vec<RobotLink> {
        visuals::robot_links(&self.scene)
    }

    fn robot_link_poses(&self) -> Vec<Pose> {
        self.scene.index.robot_bodies.iter().map(|&b| self.body_pose(b)).collect()
    }
}
