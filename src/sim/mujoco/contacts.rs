//! Which MuJoCo contacts matter to a grasp: the robot touching the table or the object before
//! the fingers close, and which pads touch the object (ground truth, for judging a trial).

use mujoco_rs::prelude::*;
use mujoco_rs::wrappers::mj_model::traits::ModelType;

use super::scene::Scene;
use crate::sim::physics::{Obstacle, RobotContact};
use crate::sim::tactile::PAD_COUNT;

/// Geom classes of one scene, for one object.
#[derive(Clone, Debug)]
pub(crate) struct ContactClassifier {
    robot: Vec<bool>,
    object: Vec<bool>,
    pad_of_geom: Vec<Option<usize>>,
    table_geom: usize,
    body_name: Vec<String>,
    geom_body: Vec<usize>,
}

impl ContactClassifier {
    /// Classifies the geoms of `scene` with respect to object `object` (an index into the
    /// scene's objects; out of range means no geom is the object).
    pub fn new(scene: &Scene, object: usize) -> Self {
        use mujoco_rs::mujoco_c::_mjtObjBase::mjOBJ_BODY;
        let m = &scene.model;
        let ngeom = m.ffi().ngeom as usize;
        let nbody = m.ffi().nbody as usize;
        let root = m.body_rootid();
        let bodies = m.geom_bodyid();
        let robot_root = root[scene.index.arm_base_body] as usize;
        let object_body = scene.index.object_body.get(object).copied();
        let mut pad_of_geom = vec![None; ngeom];
        for (p, &g) in scene.index.pad_geom.iter().enumerate() {
            pad_of_geom[g] = Some(p);
        }
        ContactClassifier {
            robot: (0..ngeom).map(|g| root[bodies[g] as usize] as usize == robot_root).collect(),
            object: (0..ngeom).map(|g| Some(bodies[g] as usize) == object_body).collect(),
            pad_of_geom,
            table_geom: scene.index.table_geom,
            body_name: (0..nbody).map(|b| m.id_to_name(mjOBJ_BODY, b).unwrap_or("?").to_string()).collect(),
            geom_body: bodies.iter().map(|&b| b as usize).collect(),
        }
    }

    /// The strongest contact of the robot with the table or the object above `min_force_n`.
    pub fn robot_collision<M: ModelType>(&self, data: &MjData<M>, min_force_n: f64) -> Option<RobotContact> {
        let mut worst: Option<RobotContact> = None;
        for (k, c) in data.contact().iter().enumerate() {
            let (g1, g2) = (c.geom1 as usize, c.geom2 as usize);
            let (robot, other) = if self.robot[g1] {
                (g1, g2)
            } else if self.robot[g2] {
                (g2, g1)
            } else {
                continue;
            };
            let obstacle = if other == self.table_geom {
                Obstacle::Table
            } else if self.object[other] {
                Obstacle::Object
            } else {
                continue;
            };
            let force_n = data.contact_force(k)[0];
            if force_n > min_force_n && worst.as_ref().is_none_or(|w| force_n > w.force_n) {
                worst =
                    Some(RobotContact { robot_body: self.body_name[self.geom_body[robot]].clone(), obstacle, force_n });
            }
        }
        worst
    }

    /// Normal force each pad receives from the object, newton.
    pub fn pad_object_forces<M: ModelType>(&self, data: &MjData<M>) -> [f64; PAD_COUNT] {
        self.pad_object_contacts(data).map(|c| c.map_or(0.0, |(_, f)| f))
    }

    /// Where each pad touches the object: the force-weighted mean of its contact points
    /// (world frame) and their total normal force; `None` for a pad that does not touch.
    pub fn pad_object_contacts<M: ModelType>(&self, data: &MjData<M>) -> [Option<([f64; 3], f64)>; PAD_COUNT] {
        let mut sum = [([0.0; 3], 0.0); PAD_COUNT];
        for (k, c) in data.contact().iter().enumerate() {
            let (g1, g2) = (c.geom1 as usize, c.geom2 as usize);
            let pad = match (self.pad_of_geom[g1], self.pad_of_geom[g2]) {
                (Some(p), _) if self.object[g2] => p,
                (_, Some(p)) if self.object[g1] => p,
                _ => continue,
            };
            let f = data.contact_force(k)[0].max(0.0);
            for i in 0..3 {
                sum[pad].0[i] += f * c.pos[i];
            }
            sum[pad].1 += f;
        }
        sum.map(|(p, f)| (f > 0.0).then(|| (p.map(|v| v / f), f)))
    }

    /// Total normal force between any robot geom and the object, newton.
    pub fn robot_object_force<M: ModelType>(&self, data: &MjData<M>) -> f64 {
        let mut total = 0.0;
        for (k, c) in data.contact().iter().enumerate() {
            let (g1, g2) = (c.geom1 as usize, c.geom2 as usize);
            if (self.robot[g1] && self.object[g2]) || (self.robot[g2] && self.object[g1]) {
                total += data.contact_force(k)[0].max(0.0);
            }
        }
        total
    }
}
