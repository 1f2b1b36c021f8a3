//! [`WideFaceHull`]: a convex polyhedron whose contact face keeps its widest four vertices.
//!
//! parry builds a contact manifold from the two shapes' support faces, and a face there holds
//! at most four vertices. `ConvexPolyhedron` takes the first four of a face that has more
//! (parry 0.31, `local_support_feature`: "TODO: select four vertices that maximize the
//! area"). A round base, such as a bottle's or a cup's 32-gon, then touches the table on a
//! sliver at one side of its rim, and the object rocks on the table and never settles. This
//! wrapper picks four vertices spread over the whole face instead and delegates everything
//! else to the polyhedron.

use rapier3d::math::{Pose, Real, Vector};
use rapier3d::parry::bounding_volume::{Aabb, BoundingSphere};
use rapier3d::parry::mass_properties::MassProperties;
use rapier3d::parry::query::{PointProjection, PointQuery, Ray, RayCast, RayIntersection};
use rapier3d::parry::shape::{
    ConvexPolyhedron, FeatureId, PackedFeatureId, PolygonalFeature, PolygonalFeatureMap, Shape, ShapeType, SubShapeId,
    SupportMap, TypedShape,
};

/// A convex polyhedron whose support face is a wide quadrilateral of its vertices.
#[derive(Clone, Debug)]
pub struct WideFaceHull(pub ConvexPolyhedron);

/// Up to four of `points` (a convex polygon, in order) spanning it widely, as indices in
/// polygon order: a first vertex (the one nearest `hint`, the contact's witness point, or else
/// the one farthest from the centroid), the vertex farthest from it, and on either side of the
/// chord between them the vertex farthest from it. Starting at the witness keeps the
/// neighbourhood of the contact inside the quadrilateral, as parry does for a cylinder's cap.
pub fn widest_four(points: &[Vector], hint: Option<Vector>) -> Vec<usize> {
    let n = points.len();
    if n <= 4 {
        return (0..n).collect();
    }
    let by_distance = |from: Vector| {
        move |i: &usize, j: &usize| {
            (points[*i] - from).length_squared().total_cmp(&(points[*j] - from).length_squared())
        }
    };
    let a = match hint {
        Some(h) => (0..n).min_by(by_distance(h)),
        None => (0..n).max_by(by_distance(points.iter().copied().sum::<Vector>() / n as Real)),
    }
    .unwrap_or(0);
    let c = (0..n).max_by(by_distance(points[a])).unwrap_or(0);
    if (points[c] - points[a]).length_squared() == 0.0 {
        return vec![a];
    }
    let (lo, hi) = (a.min(c), a.max(c));
    let off_chord = |i: usize| (points[i] - points[lo]).cross(points[hi] - points[lo]).length();
    // A side vertex on the chord itself would add no area.
    let side = |range: Vec<usize>| {
        range.into_iter().filter(|&i| off_chord(i) > 0.0).max_by(|&i, &j| off_chord(i).total_cmp(&off_chord(j)))
    };
    let mut chosen = vec![lo, hi];
    chosen.extend(side((lo + 1..hi).collect()));
    chosen.extend(side((hi + 1..n).chain(0..lo).collect()));
    chosen.sort_unstable();
    chosen.dedup();
    chosen
}

impl SupportMap for WideFaceHull {
    fn local_support_point(&self, dir: Vector) -> Vector {
        self.0.local_support_point(dir)
    }
}

impl WideFaceHull {
    fn support_face(&self, dir: Vector, hint: Option<Vector>, out: &mut PolygonalFeature) {
        let hull = &self.0;
        let faces = hull.faces();
        let best = (0..faces.len()).max_by(|&i, &j| faces[i].normal.dot(dir).total_cmp(&faces[j].normal.dot(dir)));
        let Some(best) = best else { return };
        let face = &faces[best];
        let first = face.first_vertex_or_edge as usize;
        let ring = first..first + face.num_vertices_or_edges as usize;
        let vids = &hull.vertices_adj_to_face()[ring.clone()];
        let eids = &hull.edges_adj_to_face()[ring];
        let points: Vec<Vector> = vids.iter().map(|&v| hull.points()[v as usize]).collect();
        let chosen = widest_four(&points, hint);
        let n = points.len();
        let edge_count = hull.edges().len() as u32;
        for (k, &i) in chosen.iter().enumerate() {
            out.vertices[k] = points[i];
            out.vids[k] = PackedFeatureId::vertex(vids[i]);
            // A side of the quadrilateral is a hull edge only between neighbours on the face;
            // a chord gets an id of its own (past the hull's edges, one per starting vertex), so
            // contacts on it never inherit another edge's warm-start impulse.
            let next = chosen[(k + 1) % chosen.len()];
            out.eids[k] = if next == (i + 1) % n {
                PackedFeatureId::edge(eids[i])
            } else {
                PackedFeatureId::edge(edge_count + vids[i])
            };
        }
        out.fid = PackedFeatureId::face(best as u32);
        out.num_vertices = chosen.len();
    }
}

impl PolygonalFeatureMap for WideFaceHull {
    fn local_support_feature(&self, dir: Vector, out: &mut PolygonalFeature) {
        self.support_face(dir, None, out);
    }

    fn local_support_feature_toward(&self, dir: Vector, hint: Vector, out: &mut PolygonalFeature) {
        self.support_face(dir, Some(hint), out);
    }

    fn is_convex_polyhedron(&self) -> bool {
        true
    }
}

impl RayCast for WideFaceHull {
    fn cast_local_ray_and_get_normal(&self, ray: &Ray, max_toi: Real, solid: bool) -> Option<RayIntersection> {
        self.0.cast_local_ray_and_get_normal(ray, max_toi, solid)
    }
}

impl PointQuery for WideFaceHull {
    fn project_local_point(&self, pt: Vector, solid: bool) -> PointProjection {
        self.0.project_local_point(pt, solid)
    }

    fn project_local_point_and_get_feature(&self, pt: Vector) -> (PointProjection, FeatureId) {
        self.0.project_local_point_and_get_feature(pt)
    }
}

impl Shape for WideFaceHull {
    fn compute_local_aabb(&self) -> Aabb {
        self.0.compute_local_aabb()
    }

    fn compute_local_bounding_sphere(&self) -> BoundingSphere {
        self.0.compute_local_bounding_sphere()
    }

    fn compute_aabb(&self, position: &Pose) -> Aabb {
        self.0.compute_aabb(position)
    }

    fn clone_dyn(&self) -> Box<dyn Shape> {
        Box::new(self.clone())
    }

    fn scale_dyn(&self, scale: Vector, _num_subdivisions: u32) -> Option<Box<dyn Shape>> {
        Some(Box::new(WideFaceHull(self.0.clone().scaled(scale)?)))
    }

    fn mass_properties(&self, density: Real) -> MassProperties {
        self.0.mass_properties(density)
    }

    fn is_convex(&self) -> bool {
        true
    }

    fn shape_type(&self) -> ShapeType {
        ShapeType::Custom
    }

    fn as_typed_shape(&self) -> TypedShape<'_> {
        TypedShape::Custom(self)
    }

    fn ccd_thickness(&self) -> Real {
        self.0.ccd_thickness()
    }

    fn ccd_angular_thickness(&self) -> Real {
        self.0.ccd_angular_thickness()
    }

    fn as_support_map(&self) -> Option<&dyn SupportMap> {
        Some(self as &dyn SupportMap)
    }

    fn as_polygonal_feature_map(&self) -> Option<(&dyn PolygonalFeatureMap, Real)> {
        Some((self as &dyn PolygonalFeatureMap, 0.0))
    }

    fn feature_normal_at_point(&self, _subshape: SubShapeId, feature: FeatureId, _point: Vector) -> Option<Vector> {
        self.0.feature_normal(feature)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_four_vertices_span_a_regular_polygon() {
        // A 32-gon of unit radius: parry's first four vertices enclose under 6 % of the inscribed
        // square's area.
        let n = 32;
        let points: Vec<Vector> = (0..n)
            .map(|i| {
                let a = i as Real * std::f32::consts::TAU / n as Real;
                Vector::new(a.cos(), a.sin(), 0.0)
            })
            .collect();
        let chosen = widest_four(&points, None);
        assert_eq!(chosen.len(), 4);
        assert!(chosen.windows(2).all(|w| w[0] < w[1]), "in polygon order: {chosen:?}");
        let area = |ids: &[usize]| {
            let p: Vec<Vector> = ids.iter().map(|&i| points[i]).collect();
            0.5 * (p[2] - p[0]).cross(p[3] - p[1]).length()
        };
        // The inscribed square (area 2) is the largest quadrilateral in a circle.
        assert!(area(&chosen) > 1.95, "area {}", area(&chosen));
        assert!(area(&[0, 1, 2, 3]) < 0.12);
        // From a witness point, the quadrilateral starts at the nearest vertex.
        let near_9 = widest_four(&points, Some(points[9] * 1.01));
        assert!(near_9.contains(&9) && area(&near_9) > 1.95, "{near_9:?}");
    }

    #[test]
    fn small_faces_keep_every_vertex() {
        let points = [Vector::X, Vector::Y, Vector::NEG_X];
        assert_eq!(widest_four(&points, None), vec![0, 1, 2]);
    }

    #[test]
    fn degenerate_faces_give_no_empty_corners() {
        // Five points on a line: the two ends only, no zero-area corners.
        let line: Vec<Vector> = (0..5).map(|i| Vector::new(i as Real, 0.0, 0.0)).collect();
        assert_eq!(widest_four(&line, None), vec![0, 4]);
        let same = vec![Vector::ONE; 6];
        assert_eq!(widest_four(&same, None).len(), 1);
        // A pentagon keeps four distinct corners in face order.
        let pentagon: Vec<Vector> = (0..5)
            .map(|i| {
                let a = i as Real * std::f32::consts::TAU / 5.0;
                Vector::new(a.cos(), a.sin(), 0.0)
            })
            .collect();
        let chosen = widest_four(&pentagon, None);
        assert_eq!(chosen.len(), 4);
        assert!(chosen.windows(2).all(|w| w[0] < w[1]), "{chosen:?}");
    }
}
