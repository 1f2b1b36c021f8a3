//! What MuJoCo's model draws and logs: every visual geom (groups 0–2) and the objects' own
//! meshes with their segmentation ids, the lights, and the robot links' visual primitives.

use mujoco_rs::prelude::*;
use mujoco_rs::wrappers::mj_model::traits::ModelType;
use nalgebra::{Quaternion, Translation3, UnitQuaternion, Vector3};

use super::scene::Scene;
use crate::geometry::Pose;
use crate::geometry::pose::pose_from_mujoco;
use crate::render::{Lighting, RenderMesh, seg, tessellate};
use crate::sim::physics::{LinkVisual, Primitive, RobotLink, Visual};

/// Where a drawable's pose comes from.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Anchor {
    /// A geom's world pose.
    Geom(usize),
    /// A body's world pose (objects: their mesh is in the body frame).
    Body(usize),
}

/// The drawables of a scene, built once per compiled scene.
#[derive(Clone, Debug, Default)]
pub(crate) struct SceneVisuals {
    /// Each drawable and where its pose comes from.
    pub items: Vec<(Visual, Anchor)>,
    /// Segmentation labels: (id, name), sorted by id.
    pub labels: Vec<(u16, String)>,
}

/// Collects the drawable geometry of a compiled scene: geoms in visual groups 0–2, objects'
/// meshes.
pub(crate) fn collect(m: &MjModel, index: &super::scene::SceneIndex, spec: &crate::sim::SceneSpec) -> SceneVisuals {
    let nbody = m.ffi().nbody as usize;
    let robot_rank = ranks(m, index.arm_base_body);
    let object_of_body = |b: usize| index.object_body.iter().position(|&ob| ob == b);
    let (gtype, gsize, gbody, ggroup, grgba, gmat, gdata) =
        (m.geom_type(), m.geom_size(), m.geom_bodyid(), m.geom_group(), m.geom_rgba(), m.geom_matid(), m.geom_dataid());
    let mat_rgba = m.mat_rgba();
    let mut items = Vec::new();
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
    for (i, (obj, _)) in spec.objects.iter().enumerate() {
        let visual = Visual {
            mesh: RenderMesh::from(&obj.mesh),
            seg_id: seg::object_id(i),
            color: [obj.rgba[0], obj.rgba[1], obj.rgba[2]],
            object: Some(i),
        };
        items.push((visual, Anchor::Body(index.object_body[i])));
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
        let visual = Visual { mesh, seg_id, color: [rgba[0], rgba[1], rgba[2]], object: None };
        items.push((visual, Anchor::Geom(g)));
    }
    labels.sort();
    SceneVisuals { items, labels }
}

/// The current world pose of every drawable.
pub(crate) fn poses<M: ModelType>(visuals: &SceneVisuals, data: &MjData<M>) -> Vec<Pose> {
    let (gx, gm, bx, bm) = (data.geom_xpos(), data.geom_xmat(), data.xpos(), data.xmat());
    visuals
        .items
        .iter()
        .map(|(_, anchor)| match *anchor {
            Anchor::Geom(g) => pose_from_mujoco(&gx[g], &gm[g]),
            Anchor::Body(b) => pose_from_mujoco(&bx[b], &bm[b]),
        })
        .collect()
}

/// The scene's directional lights and headlight ambient term.
pub(crate) fn lighting<M: ModelType>(m: &MjModel, data: &MjData<M>) -> Lighting {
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
        colors: None,
        closed: false,
    }
}

/// Every body of the robot's tree with its visual primitives (group 2), in
/// [`super::scene::SceneIndex::robot_bodies`] order.
pub(crate) fn robot_links(scene: &Scene) -> Vec<RobotLink> {
    let m = &scene.model;
    let (types, sizes, bodies, groups) = (m.geom_type(), m.geom_size(), m.geom_bodyid(), m.geom_group());
    let (gpos, gquat, rgba) = (m.geom_pos(), m.geom_quat(), m.geom_rgba());
    let mut links: Vec<RobotLink> = scene
        .index
        .robot_bodies
        .iter()
        .map(|&b| RobotLink {
            name: m.id_to_name(MjtObjBase::mjOBJ_BODY, b).unwrap_or("body").replace('/', "_"),
            visuals: vec![],
        })
        .collect();
    for g in 0..m.ffi().ngeom as usize {
        let b = bodies[g] as usize;
        let Some(link) = scene.index.robot_bodies.iter().position(|&id| id == b).filter(|_| groups[g] == 2) else {
            continue;
        };
        let s = sizes[g];
        let shape = match types[g] {
            MjtGeomBase::mjGEOM_BOX => Primitive::Box(Vector3::new(s[0], s[1], s[2])),
            MjtGeomBase::mjGEOM_CAPSULE => Primitive::Capsule(s[0], s[1]),
            MjtGeomBase::mjGEOM_CYLINDER => Primitive::Cylinder(s[0], s[1]),
            MjtGeomBase::mjGEOM_SPHERE => Primitive::Sphere(s[0]),
            _ => continue,
        };
        let q = gquat[g];
        let link_from_geom = Pose::from_parts(
            Translation3::new(gpos[g][0], gpos[g][1], gpos[g][2]),
            UnitQuaternion::from_quaternion(Quaternion::new(q[0], q[1], q[2], q[3])),
        );
        links[link].visuals.push(LinkVisual { id: g, shape, link_from_geom, rgba: rgba[g] });
    }
    links
}

/// Rank of every body in the robot's tree (arm base = 0, then model order); `None` for bodies
/// outside it. Robot link `k` gets id [`seg::ROBOT_FIRST`]` + k`.
pub fn robot_ranks(scene: &Scene) -> Vec<Option<u16>> {
    ranks(&scene.model, scene.index.arm_base_body)
}

fn ranks(m: &MjModel, root: usize) -> Vec<Option<u16>> {
    let nbody = m.ffi().nbody as usize;
    let parent = m.body_parentid();
    let mut ranks = vec![None; nbody];
    let mut next = 0u16;
    for b in 0..nbody {
        if b == root || (b > 0 && ranks[parent[b] as usize].is_some()) {
            ranks[b] = Some(next);
            next += 1;
        }
    }
    ranks
}
