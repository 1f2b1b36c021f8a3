//! A compiled MuJoCo scene: the model plus the indices the MuJoCo engine needs.

use std::sync::Arc;

use mujoco_rs::prelude::*;

use super::compose::{self, ComposeError};
use super::visuals::{self, SceneVisuals};
use crate::models::ObjectModel;
use crate::sim::spec::{
    ARM_JOINTS, ARM_PREFIX, CameraSpec, HAND_ACTUATORS, HAND_JOINTS, HAND_PREFIX, OBJECT_PREFIX, PADS, SceneSpec,
};

/// Model indices, resolved once by name.
#[derive(Clone, Debug)]
pub struct SceneIndex {
    /// qpos address of each arm joint.
    pub arm_qpos: [usize; 7],
    /// dof address of each arm joint.
    pub arm_dof: [usize; 7],
    /// Actuator id of each arm joint servo.
    pub arm_actuator: [usize; 7],
    /// Arm joint ranges, radians.
    pub arm_range: [[f64; 2]; 7],
    /// Arm velocity limits, rad/s (from the model's custom numeric).
    pub arm_velocity_limit: [f64; 7],
    /// Arm torque limits, N·m.
    pub arm_torque_limit: [f64; 7],
    /// qpos address of each hand joint (see [`HAND_JOINTS`]).
    pub hand_qpos: [usize; 8],
    /// Hand actuator ids (see [`HAND_ACTUATORS`]).
    pub hand_actuator: [usize; 7],
    /// Geom id of each tactile pad.
    pub pad_geom: [usize; 6],
    /// Address in sensordata of each pad's touch sensor.
    pub pad_sensor: [usize; 6],
    /// Site at the arm's flange.
    pub flange_site: usize,
    /// Tool centre point between the fingers.
    pub tcp_site: usize,
    /// Body id of the arm base (for URDF and kinematics).
    pub arm_base_body: usize,
    /// Body id of the palm.
    pub palm_body: usize,
    /// Geom id of the table top.
    pub table_geom: usize,
    /// Body ids of the objects, in scene order.
    pub object_body: Vec<usize>,
    /// qpos address of each object's free joint.
    pub object_qpos: Vec<usize>,
    /// dof address of each object's free joint.
    pub object_dof: Vec<usize>,
    /// Camera ids, in scene order.
    pub camera: Vec<usize>,
    /// Body ids of the robot's tree (arm base first, then model order).
    pub robot_bodies: Vec<usize>,
}

pub use crate::sim::spec::{PAD_PATCH_RADIUS_M, PAD_ROLLING_M, pad_torsional_friction};

/// Sets every pad's friction (sliding `mu`, torsional from [`pad_torsional_friction`],
/// rolling [`PAD_ROLLING_M`]); pads have contact priority, so this is the coefficient of
/// every contact a pad makes.
///
/// # Safety
/// Nothing else may read or write `model` meanwhile (a worker's own model, or one being built).
pub unsafe fn set_pad_friction(model: &MjModel, index: &SceneIndex, mu: f64) {
    let ngeom = model.ffi().ngeom as usize;
    // SAFETY: geom_friction is a MuJoCo-owned buffer of 3 × ngeom numbers; exclusive use is
    // the caller's promise.
    let friction = unsafe { std::slice::from_raw_parts_mut(model.ffi().geom_friction, 3 * ngeom) };
    for &g in &index.pad_geom {
        friction[3 * g..3 * g + 3].copy_from_slice(&[mu, pad_torsional_friction(mu), PAD_ROLLING_M]);
    }
}

/// A compiled, immutable scene shared by all simulations of a run.
#[derive(Clone)]
pub struct Scene {
    /// The MuJoCo model.
    pub model: Arc<MjModel>,
    /// The specification it was compiled from (for `--save-xml`).
    pub spec: SceneSpec,
    /// Resolved indices.
    pub index: SceneIndex,
    /// What is drawn, built once.
    pub(crate) visuals: Arc<SceneVisuals>,
}

impl std::fmt::Debug for Scene {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Scene").field("objects", &self.spec.objects.len()).finish()
    }
}

fn id(model: &MjModel, kind: MjtObjBase, name: &str) -> Result<usize, ComposeError> {
    model
        .name_to_id(kind, name)
        .ok_or_else(|| ComposeError::MuJoCo(format!("the model has no {kind:?} named '{name}'")))
}

impl Scene {
    /// Composes and compiles a scene.
    pub fn build(spec: SceneSpec) -> Result<Scene, ComposeError> {
        let (model, _) = compose::compile(&spec)?;
        let index = Self::resolve(&model, &spec)?;
        // SAFETY: the model was just compiled; nothing else holds it.
        unsafe { set_pad_friction(&model, &index, spec.pad_friction) };
        let visuals = Arc::new(visuals::collect(&model, &index, &spec));
        Ok(Scene { model: Arc::new(model), spec, index, visuals })
    }

    /// The same scene with its own copy of the model, so per-trial physics changes
    /// ([`crate::sim::Physics::set_object_physics`]) stay private to one worker.
    pub fn with_own_model(&self) -> Scene {
        Scene {
            model: Arc::new((*self.model).clone()),
            spec: self.spec.clone(),
            index: self.index.clone(),
            visuals: self.visuals.clone(),
        }
    }

    fn resolve(m: &MjModel, spec: &SceneSpec) -> Result<SceneIndex, ComposeError> {
        use mujoco_rs::mujoco_c::_mjtObjBase::*;
        let jnt_qposadr = m.jnt_qposadr();
        let jnt_dofadr = m.jnt_dofadr();
        let jnt_range = m.jnt_range();
        let arm_joint = |i: usize| id(m, mjOBJ_JOINT, &format!("{ARM_PREFIX}{}", ARM_JOINTS[i]));
        let mut index = SceneIndex {
            arm_qpos: [0; 7],
            arm_dof: [0; 7],
            arm_actuator: [0; 7],
            arm_range: [[0.0; 2]; 7],
            arm_velocity_limit: [0.0; 7],
            arm_torque_limit: [0.0; 7],
            hand_qpos: [0; 8],
            hand_actuator: [0; 7],
            pad_geom: [0; 6],
            pad_sensor: [0; 6],
            flange_site: id(m, mjOBJ_SITE, &format!("{ARM_PREFIX}flange"))?,
            tcp_site: id(m, mjOBJ_SITE, &format!("{HAND_PREFIX}tcp"))?,
            arm_base_body: id(m, mjOBJ_BODY, &format!("{ARM_PREFIX}lwr4_base"))?,
            palm_body: id(m, mjOBJ_BODY, &format!("{HAND_PREFIX}palm"))?,
            table_geom: id(m, mjOBJ_GEOM, "table_top")?,
            object_body: vec![],
            object_qpos: vec![],
            object_dof: vec![],
            camera: vec![],
            robot_bodies: vec![],
        };
        let frcrange = m.jnt_actfrcrange();
        for i in 0..7 {
            let j = arm_joint(i)?;
            index.arm_qpos[i] = jnt_qposadr[j] as usize;
            index.arm_dof[i] = jnt_dofadr[j] as usize;
            index.arm_range[i] = jnt_range[j];
            index.arm_torque_limit[i] = frcrange[j][1];
            index.arm_actuator[i] = id(m, mjOBJ_ACTUATOR, &format!("{ARM_PREFIX}actuator{}", i + 1))?;
        }
        let numeric = id(m, mjOBJ_NUMERIC, &format!("{ARM_PREFIX}lwr4_velocity_limits"))?;
        let adr = m.numeric_adr()[numeric] as usize;
        let data = m.numeric_data();
        for i in 0..7 {
            index.arm_velocity_limit[i] = data[adr + i];
        }
        for (i, name) in HAND_JOINTS.iter().enumerate() {
            index.hand_qpos[i] = jnt_qposadr[id(m, mjOBJ_JOINT, &format!("{HAND_PREFIX}{name}"))?] as usize;
        }
        for (i, name) in HAND_ACTUATORS.iter().enumerate() {
            index.hand_actuator[i] = id(m, mjOBJ_ACTUATOR, &format!("{HAND_PREFIX}{name}"))?;
        }
        let sensor_adr = m.sensor_adr();
        for (i, pad) in PADS.iter().enumerate() {
            index.pad_geom[i] = id(m, mjOBJ_GEOM, &format!("{HAND_PREFIX}{pad}_pad"))?;
            index.pad_sensor[i] = sensor_adr[id(m, mjOBJ_SENSOR, &format!("{HAND_PREFIX}{pad}_pad"))?] as usize;
        }
        for (obj, _) in &spec.objects {
            let name = format!("{OBJECT_PREFIX}{}", obj.name);
            index.object_body.push(id(m, mjOBJ_BODY, &name)?);
            let j = id(m, mjOBJ_JOINT, &name)?;
            index.object_qpos.push(jnt_qposadr[j] as usize);
            index.object_dof.push(jnt_dofadr[j] as usize);
        }
        for c in &spec.cameras {
            index.camera.push(id(m, mjOBJ_CAMERA, &c.name)?);
        }
        let parent = m.body_parentid();
        let mut in_robot = vec![false; m.ffi().nbody as usize];
        for b in 0..in_robot.len() {
            in_robot[b] = b == index.arm_base_body || (b > 0 && in_robot[parent[b] as usize]);
            if in_robot[b] {
                index.robot_bodies.push(b);
            }
        }
        Ok(index)
    }

    /// A renderer of this scene's visuals (for any [`super::Sim`] of it).
    pub fn renderer(&self) -> crate::sim::SceneRenderer {
        let visuals = self.visuals.items.iter().map(|(v, _)| v.clone()).collect();
        crate::sim::SceneRenderer::from_visuals(visuals, self.visuals.labels.clone())
    }

    /// The object models, in scene order.
    pub fn objects(&self) -> impl Iterator<Item = &ObjectModel> {
        self.spec.objects.iter().map(|(o, _)| o)
    }

    /// Contact margin of object `k`'s collision geoms, metres (0 for an object without any):
    /// a contact already pushes within it, so an object at rest floats that far above what it
    /// rests on.
    pub fn object_margin(&self, k: usize) -> f64 {
        let m = &self.model;
        let (gbody, contype, conaff) = (m.geom_bodyid(), m.geom_contype(), m.geom_conaffinity());
        let Some(&body) = self.index.object_body.get(k) else { return 0.0 };
        let colliding = |g: &usize| gbody[*g] as usize == body && (contype[*g] != 0 || conaff[*g] != 0);
        (0..m.ffi().ngeom as usize).find(colliding).map_or(0.0, |g| m.geom_margin()[g])
    }

    /// The camera specs, in scene order.
    pub fn cameras(&self) -> &[CameraSpec] {
        &self.spec.cameras
    }

    /// Finds a camera by name.
    pub fn camera_index(&self, name: &str) -> Option<usize> {
        self.spec.cameras.iter().position(|c| c.name == name)
    }

    /// Number of actuators of the hand.
    pub fn hand_actuator_count(&self) -> usize {
        HAND_ACTUATORS.len()
    }
}
