//! Collisions of the open hand with the believed object and the table, in parry3d.
//!
//! The hand's collision geoms are parry3d primitives; the object is its convex collision
//! parts (the same decomposition the physics engine collides) at the believed pose; the table
//! is a slab under its top, as wide as the top (a finger may pass below the top beyond its
//! edge). A hand pose collides when any geom comes within a margin of an obstacle.

use std::sync::Arc;

use nalgebra::{Point3, UnitQuaternion, Vector3};
use parry3d::bounding_volume::Aabb;
use parry3d::math::{Pose as PPose, Rotation, Vector as PVector};
use parry3d::partitioning::{Bvh, BvhBuildStrategy};
use parry3d::query::distance;
use parry3d::shape::{Ball, Capsule, ConvexPolyhedron, Cuboid, Cylinder, Shape};

use super::hand::HandShape;
use crate::geometry::Pose;
use crate::geometry::mesh::to_parry;
use crate::models::ObjectModel;
use crate::sim::physics::{Primitive, TableTop};

/// What a hand pose runs into.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Obstacle {
    /// A convex part of the believed object.
    Object,
    /// The table.
    Table,
}

/// The believed object's convex parts and the table, in parry3d.
pub struct Obstacles {
    parts: Arc<Vec<ConvexPolyhedron>>,
    /// A sphere holding each part, world frame: most geom–part pairs lie far apart, and the
    /// spheres rule them out before GJK.
    part_spheres: Vec<(Point3<f64>, f64)>,
    world_from_model: PPose,
    table_top_z: f64,
    table: Cuboid,
    world_from_table: PPose,
}

impl std::fmt::Debug for Obstacles {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Obstacles").field("parts", &self.parts.len()).finish_non_exhaustive()
    }
}

/// Half thickness of the table slab, metres (the testbed's top is 40 mm thick; what lies
/// under it is out of the hand's way).
const TABLE_HALF_THICKNESS_M: f64 = 0.05;

/// Added to a geom's bounding sphere before the sphere test, metres: parry measures in f32,
/// and the test must never rule out a pair GJK would find within the margin.
const SPHERE_SLACK_M: f64 = 1e-4;

/// A parry3d pose from ours.
pub fn to_parry_pose(p: &Pose) -> PPose {
    let t = p.translation.vector;
    let q = p.rotation;
    PPose::from_parts(
        PVector::new(t.x as f32, t.y as f32, t.z as f32),
        Rotation::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32),
    )
}

impl Obstacles {
    /// The object's collision parts at `world_from_model` (its surface's hull if it has none)
    /// and the table under `table`.
    pub fn new(model: &ObjectModel, world_from_model: &Pose, table: &TableTop) -> Self {
        Self::with_parts(Arc::new(Self::parts(model)), world_from_model, table)
    }

    /// As [`Self::new`], with the object's parts from [`Self::parts`] (hulls are costly: a
    /// planner keeps them per model).
    pub fn with_parts(parts: Arc<Vec<ConvexPolyhedron>>, world_from_model: &Pose, table: &TableTop) -> Self {
        let [hx, hy] = table.half_extent.map(|h| h as f32);
        let (c, table_top_z) = (table.centre, table.z());
        let part_spheres = parts
            .iter()
            .map(|part| {
                let points = part.points();
                let n = points.len().max(1) as f64;
                let centre =
                    points.iter().fold(Vector3::zeros(), |c, p| c + Vector3::new(p.x as f64, p.y as f64, p.z as f64))
                        / n;
                let radius = points
                    .iter()
                    .map(|p| (Vector3::new(p.x as f64, p.y as f64, p.z as f64) - centre).norm())
                    .fold(0.0, f64::max);
                (world_from_model * Point3::from(centre), radius)
            })
            .collect();
        Obstacles {
            parts,
            part_spheres,
            world_from_model: to_parry_pose(world_from_model),
            table_top_z,
            table: Cuboid::new(PVector::new(hx, hy, TABLE_HALF_THICKNESS_M as f32)),
            world_from_table: to_parry_pose(&Pose::translation(c.x, c.y, table_top_z - TABLE_HALF_THICKNESS_M)),
        }
    }

    /// The object's collision parts in its model frame (its surface's hull if it has none).
    pub fn parts(model: &ObjectModel) -> Vec<ConvexPolyhedron> {
        let mut parts: Vec<ConvexPolyhedron> = model
            .collision
            .iter()
            .filter_map(|m| {
                let pts: Vec<PVector> = m.vertices.iter().map(to_parry).collect();
                ConvexPolyhedron::from_convex_hull(&pts)
            })
            .collect();
        if parts.is_empty() {
            let pts: Vec<PVector> = model.points.iter().map(to_parry).collect();
            parts.extend(ConvexPolyhedron::from_convex_hull(&pts));
        }
        parts
    }

    /// The first obstacle within `object_margin` (object) or `table_margin` (table) metres of
    /// the hand `shape` with its palm at `world_from_palm`, if any.
    pub fn hit(
        &self,
        shape: &HandShape,
        world_from_palm: &Pose,
        object_margin: f64,
        table_margin: f64,
    ) -> Option<Obstacle> {
        for g in &shape.geoms {
            let centre = world_from_palm * Point3::from(g.palm_from_geom.translation.vector);
            let radius = g.bounding_radius() + SPHERE_SLACK_M;
            let (geom, local) = parry_shape(&g.shape);
            let pose = to_parry_pose(&(world_from_palm * g.palm_from_geom * local));
            let near = |other_pose: &PPose, other: &dyn Shape, margin: f64| {
                distance(&pose, geom.as_ref(), other_pose, other).is_ok_and(|d| (d.distance as f64) < margin)
            };
            if centre.z - radius < self.table_top_z + table_margin
                && near(&self.world_from_table, &self.table, table_margin)
            {
                return Some(Obstacle::Table);
            }
            let hits_part = self.parts.iter().zip(&self.part_spheres).any(|(p, (c, r))| {
                (centre - c).norm() - radius - r < object_margin && near(&self.world_from_model, p, object_margin)
            });
            if hits_part {
                return Some(Obstacle::Object);
            }
        }
        None
    }
}

/// A hand primitive as a parry3d shape, and the turn from the geom's frame to the shape's
/// (parry's cylinders stand along y, MuJoCo's along z).
fn parry_shape(p: &Primitive) -> (Box<dyn Shape>, Pose) {
    let f = |v: f64| v as f32;
    match *p {
        Primitive::Box(h) => (Box::new(Cuboid::new(PVector::new(f(h.x), f(h.y), f(h.z)))), Pose::identity()),
        Primitive::Cylinder(r, half) => (
            Box::new(Cylinder::new(f(half), f(r))),
            Pose::from_parts(
                Vector3::zeros().into(),
                UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2),
            ),
        ),
        Primitive::Capsule(r, half) => (Box::new(Capsule::new_z(f(half), f(r))), Pose::identity()),
        Primitive::Sphere(r) => (Box::new(Ball::new(f(r))), Pose::identity()),
    }
}

/// The believed object's surface points (world frame) under a BVH, so that each hand geom
/// tests only the points near it.
pub struct PointIndex {
    /// The points, in the order the planner reports them.
    pub points: Vec<Point3<f64>>,
    bvh: Bvh,
}

impl std::fmt::Debug for PointIndex {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PointIndex").field("points", &self.points.len()).finish_non_exhaustive()
    }
}

/// Half size of each point's box in the BVH, metres: the BVH is f32, and its queries must
/// never miss a point the f64 test would find.
const POINT_BOX_M: f64 = 1e-5;

impl PointIndex {
    /// An index over `points` (world frame).
    pub fn new(points: Vec<Point3<f64>>) -> Self {
        let bvh = Bvh::from_iter(
            BvhBuildStrategy::Binned,
            points.iter().enumerate().map(|(i, p)| (i, point_box(p, POINT_BOX_M))),
        );
        PointIndex { points, bvh }
    }

    /// Indices of the points that may lie within `radius` of `centre` (world frame), in no
    /// particular order; every point that does is among them.
    pub fn near(&self, centre: &Point3<f64>, radius: f64) -> Vec<usize> {
        let query = point_box(centre, radius + POINT_BOX_M);
        self.bvh.intersect_aabb(&query).map(|i| i as usize).collect()
    }
}

/// The f32 box of half size `half` about `p`, rounded outwards.
fn point_box(p: &Point3<f64>, half: f64) -> Aabb {
    let lo = |v: f64| ((v - half) as f32).next_down();
    let hi = |v: f64| ((v + half) as f32).next_up();
    Aabb::new(PVector::new(lo(p.x), lo(p.y), lo(p.z)), PVector::new(hi(p.x), hi(p.y), hi(p.z)))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A hand of one 1 cm cube at the palm's origin.
    fn cube_hand() -> HandShape {
        let geom = super::super::hand::HandGeom {
            geom: 0,
            palm_from_geom: Pose::identity(),
            shape: Primitive::Box(Vector3::repeat(0.005)),
            finger: None,
        };
        HandShape {
            q: [0.0; 7],
            geoms: vec![geom],
            pad_faces: [(Point3::origin(), Vector3::x()); 6],
            palm_from_tcp: Pose::identity(),
            tip_z: 0.005,
            pinch_centre: Point3::origin(),
            half_opening_m: 0.0,
            fingers: super::super::hand::FingerSet::Two,
            pad_width_axis: [Vector3::y(); 3],
            distal_pad_half_length: 0.0,
        }
    }

    #[test]
    fn the_table_is_as_wide_as_its_top() {
        // A 0.9 × 0.8 m top at z = 0 and the paper's box far from the edges: a cube 2 cm under
        // the top hits the table over it, and not 2 cm beyond its edge; above the top, nothing.
        let table = TableTop { centre: Point3::origin(), half_extent: [0.45, 0.40] };
        let spec = crate::models::object::ObjectSpec::paper(crate::models::PaperObject::Box);
        let object = crate::models::ObjectModel::build(&spec).unwrap();
        let obstacles = Obstacles::new(&object, &Pose::translation(-0.3, 0.0, 0.1), &table);
        let hand = cube_hand();
        let at = |x: f64, y: f64, z: f64| obstacles.hit(&hand, &Pose::translation(x, y, z), 0.001, 0.001);
        assert_eq!(at(0.40, 0.0, -0.02), Some(Obstacle::Table));
        assert_eq!(at(0.475, 0.0, -0.02), None, "beyond the +x edge");
        assert_eq!(at(0.0, -0.425, -0.02), None, "beyond the -y edge");
        assert_eq!(at(0.40, 0.0, 0.02), None, "above the top");
        assert_eq!(at(-0.3, 0.0, 0.1), Some(Obstacle::Object));
    }

    #[test]
    fn the_point_index_finds_every_point_within_the_radius() {
        // A 21³ lattice 1 cm apart; queries about off-lattice centres, radii from 0 to 4 cm.
        let points: Vec<Point3<f64>> = (0..21 * 21 * 21)
            .map(|i| Point3::new((i % 21) as f64 * 0.01, (i / 21 % 21) as f64 * 0.01, (i / 441) as f64 * 0.01))
            .collect();
        let index = PointIndex::new(points.clone());
        for (k, radius) in [0.0, 0.003, 0.01, 0.0173, 0.04].into_iter().enumerate() {
            let centre = Point3::new(0.1 + 0.0013 * k as f64, 0.05, 0.0 + 0.01 * k as f64);
            let near = index.near(&centre, radius);
            let within: Vec<usize> = (0..points.len()).filter(|&i| (points[i] - centre).norm() <= radius).collect();
            assert!(within.iter().all(|i| near.contains(i)), "radius {radius}: {within:?} not all in {near:?}");
            // The boxes bound the sphere loosely, never by more than its box's corners.
            assert!(near.iter().all(|&i| (points[i] - centre).amax() <= radius + 1e-4), "radius {radius}");
        }
    }
}
