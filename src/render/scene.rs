//! Renders a simulation's live state: every visual geom of the MuJoCo model at its current
//! pose (`geom_xpos`/`geom_xmat` after `mj_forward`), objects with their own (textured)
//! meshes, through a camera of the scene.

use mujoco_rs::prelude::*;
use nalgebra::Vector3;

use super::raster::{DrawItem, Frame, Lighting, Outputs, RenderMesh, rasterize};
use super::{seg, tessellate};
use crate::geometry::pose::pose_from_mujoco;
use crate::geometry::{Camera, Pose};
use crate::sim::{Scene, Sim};

/// Where a drawable's pose comes from.
#[derive(Clone, Copy, Debug)]
enum Anchor {
    /// A geom's world pose.
    Geom(usize),
    /// A body's world pose (objects: their mesh is in the body frame).
    Body(usize),
}

#[derive(Clone, Debug)]
struct Drawable {
    mesh: RenderMesh,
    anchor: Anchor,
    seg_id: u16,
    color: [f32; 3],
}

/// Static render data of a scene, built once; [`SceneRenderer::render`] reads poses per frame.
#[derive(Clone, Debug)]
pub struct SceneRenderer {
    drawables: Vec<Drawable>,
    /// Segmentation labels: (id, name), sorted by id.
    pub labels: Vec<(u16, String)>,
}

/// Errors rendering a frame.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RenderError {
    /// The camera name is not in the scene.
    #[error("unknown camera '{name}' (the scene has: {available})")]
    UnknownCamera {
        /// Asked-for name.
        name: String,
        /// The scene's cameras.
        available: String,
    },
    /// The camera is unusable.
    #[error("{0}")]
    BadCamera(String),
}

impl SceneRenderer {
    /// Collects the drawable geometry of `scene`: geoms in visual groups 0–2, objects' meshes.
    pub fn new(scene: &Scene) -> Self {
        let m = &scene.model;
        let nbody = m.ffi().nbody as usize;
        let robot_rank = seg::robot_ranks(scene);
        let object_of_body = |b: usize| scene.index.object_body.iter().position(|&ob| ob == b);
        let (gtype, gsize, gbody, ggroup, grgba, gmat, gdata) = (
            m.geom_type(),
            m.geom_size(),
            m.geom_bodyid(),
            m.geom_group(),
            m.geom_rgba(),
            m.geom_matid(),
            m.geom_dataid(),
        );
        let mat_rgba = m.mat_rgba();
        let mut drawables = Vec::new();
        let mut labels = vec![
            (seg::BACKGROUND, "background".to_string()),
            (seg::TABLE, "table".into()),
            (seg::FLOOR, "floor".into()),
            (seg::FIXTURE, "fixture".into()),
        ];
        for b in 0..nbody {
            if let Some(r) = robot_rank[b] {
                labels.push((
                    seg::ROBOT_FIRST + r,
                    format!("robot/{}", m.id_to_name(MjtObjBase::mjOBJ_BODY, b).unwrap_or("link")),
                ));
            }
        }
        for (i, (obj, _)) in scene.spec.objects.iter().enumerate() {
            drawables.push(Drawable {
                mesh: RenderMesh::from(&obj.mesh),
                anchor: Anchor::Body(scene.index.object_body[i]),
                seg_id: seg::object_id(i),
                color: [obj.rgba[0], obj.rgba[1], obj.rgba[2]],
            });
            labels.push((seg::object_id(i), format!("object/{}", obj.name)));
        }
        for g in 0..m.ffi().ngeom as usize {
            let body = gbody[g] as usize;
            let rgba = if gmat[g] >= 0 { mat_rgba[gmat[g] as usize] } else { grgba[g] };
            if ggroup[g] > 2 || rgba[3] == 0.0 || object_of_body(body).is_some() {
                continue;
            }
            let s = gsize[g];
            let mesh = match gtype[g] {
                MjtGeomBase::mjGEOM_PLANE => tessellate::plane(s[0], s[1]),
                MjtGeomBase::mjGEOM_SPHERE => tessellate::sphere(s[0]),
                MjtGeomBase::mjGEOM_CAPSULE => tessellate::capsule(s[0], s[1]),
                MjtGeomBase::mjGEOM_ELLIPSOID => tessellate::ellipsoid(s),
                MjtGeomBase::mjGEOM_CYLINDER => tessellate::cylinder(s[0], s[1]),
                MjtGeomBase::mjGEOM_BOX => tessellate::boxed(s),
                MjtGeomBase::mjGEOM_MESH if gdata[g] >= 0 => mujoco_mesh(m, gdata[g] as usize),
                _ => continue,
            };
            let name = m.id_to_name(MjtObjBase::mjOBJ_BODY, body).unwrap_or("");
            let seg_id = match (robot_rank[body], gtype[g]) {
                (Some(r), _) => seg::ROBOT_FIRST + r,
                (None, MjtGeomBase::mjGEOM_PLANE) => seg::FLOOR,
                _ if name == "table" => seg::TABLE,
                _ => seg::FIXTURE,
            };
            drawables.push(Drawable { mesh, anchor: Anchor::Geom(g), seg_id, color: [rgba[0], rgba[1], rgba[2]] });
        }
        labels.sort();
        SceneRenderer { drawables, labels }
    }

    /// Renders camera `camera` of the simulation's current state.
    pub fn render(&self, sim: &Sim, camera: usize, outputs: Outputs) -> Result<Frame, RenderError> {
        let cam = self.camera(sim, camera)?;
        Ok(self.render_with(sim, &cam, outputs))
    }

    /// The OpenCV camera of scene camera `camera`, checked.
    pub fn camera(&self, sim: &Sim, camera: usize) -> Result<Camera, RenderError> {
        let n = sim.scene().cameras().len();
        if camera >= n {
            let available = sim.scene().cameras().iter().map(|c| c.name.as_str()).collect::<Vec<_>>().join(", ");
            return Err(RenderError::UnknownCamera { name: format!("#{camera}"), available });
        }
        let cam = sim.camera(camera);
        cam.validate().map_err(RenderError::BadCamera)?;
        Ok(cam)
    }

    /// Renders the current state through any camera (e.g. one with calibration error).
    pub fn render_with(&self, sim: &Sim, camera: &Camera, outputs: Outputs) -> Frame {
        let data = sim.data();
        let (gx, gm, bx, bm) = (data.geom_xpos(), data.geom_xmat(), data.xpos(), data.xmat());
        let items: Vec<DrawItem> = self
            .drawables
            .iter()
            .map(|d| {
                let pose: Pose = match d.anchor {
                    Anchor::Geom(g) => pose_from_mujoco(&gx[g], &gm[g]),
                    Anchor::Body(b) => pose_from_mujoco(&bx[b], &bm[b]),
                };
                DrawItem { mesh: &d.mesh, world_from_local: pose, seg_id: d.seg_id, color: d.color }
            })
            .collect();
        rasterize(camera, &items, &lighting(sim), outputs)
    }

    /// Renders object instance `object` alone (no occluders), for full silhouettes
    /// (BOP's `mask/`).
    pub fn render_object_only(&self, sim: &Sim, camera: &Camera, object: usize) -> Frame {
        let data = sim.data();
        let items: Vec<DrawItem> = self
            .drawables
            .iter()
            .filter(|d| d.seg_id == seg::object_id(object))
            .filter_map(|d| match d.anchor {
                Anchor::Body(b) => Some(DrawItem {
                    mesh: &d.mesh,
                    world_from_local: pose_from_mujoco(&data.xpos()[b], &data.xmat()[b]),
                    seg_id: d.seg_id,
                    color: d.color,
                }),
                Anchor::Geom(_) => None,
            })
            .collect();
        rasterize(camera, &items, &Lighting::default(), Outputs::default())
    }

    /// Looks a camera up by name.
    pub fn camera_index(sim: &Sim, name: &str) -> Result<usize, RenderError> {
        sim.scene().camera_index(name).ok_or_else(|| RenderError::UnknownCamera {
            name: name.into(),
            available: sim.scene().cameras().iter().map(|c| c.name.as_str()).collect::<Vec<_>>().join(", "),
        })
    }
}

/// The scene's directional lights and headlight ambient term.
fn lighting(sim: &Sim) -> Lighting {
    let m = &sim.scene().model;
    let data = sim.data();
    let diffuse = m.light_diffuse();
    let dirs = data.light_xdir();
    let ambient = m.vis().headlight.ambient;
    let lights = (0..m.ffi().nlight as usize)
        .map(|l| {
            let d = diffuse[l];
            (Vector3::from(dirs[l]).normalize(), (d[0] + d[1] + d[2]) / 3.0)
        })
        .collect();
    Lighting { ambient: (ambient[0] + ambient[1] + ambient[2]) / 3.0 + 0.1, lights }
}

/// A MuJoCo mesh asset in its geom's frame.
fn mujoco_mesh(m: &MjModel, mesh: usize) -> RenderMesh {
    let (va, vn) = (m.mesh_vertadr()[mesh] as usize, m.mesh_vertnum()[mesh] as usize);
    let (fa, fnum) = (m.mesh_faceadr()[mesh] as usize, m.mesh_facenum()[mesh] as usize);
    let verts = &m.mesh_vert()[va..va + vn];
    let faces = &m.mesh_face()[fa..fa + fnum];
    RenderMesh {
        positions: verts.iter().map(|v| nalgebra::Point3::new(v[0] as f64, v[1] as f64, v[2] as f64)).collect(),
        triangles: faces.iter().map(|f| [f[0] as u32, f[1] as u32, f[2] as u32]).collect(),
        uvs: None,
        texture: None,
        closed: false,
    }
}
