//! Where candidate grasps come from: the [`GraspPlanner`] plug-in point.
//!
//! A planner sees the object's model at the believed pose, the table and the hand, never the
//! true pose, and returns ranked candidates. The [`super::planner::MotionPlanner`] then tries
//! them in order (opening, table clearance, collisions, IK, trajectories). The executor's
//! default, [`ConfiguredPlanner`], answers with the planner `grasp.planner` names:
//! [`super::synthesis::SynthesizedGrasps`] (the default: grasps synthesised from the model),
//! [`AnnotatedGrasps`] (hand-made annotations for the paper's objects, principal axes of the
//! point cloud for any other) or [`PrincipalAxesGrasps`] (principal axes for every object); an
//! object's own `[[mesh_object.grasp]]` grasps come first whatever it names.

use nalgebra::UnitQuaternion;

use super::annotation::{GraspAnnotation, annotations_for, default_annotations};
use super::config::{GraspConfig, PlannerKind};
use super::planner::{Candidate, rank_candidates};
use super::synthesis::{FilterCounts, SynthesizedGrasp, SynthesizedGrasps};
use crate::geometry::Pose;
use crate::models::ObjectModel;

/// What a planner is asked.
#[derive(Clone, Copy, Debug)]
pub struct GraspRequest<'a> {
    /// The object's model (its reconstruction, as the estimator knows it).
    pub model: &'a ObjectModel,
    /// Where the object is believed to be.
    pub world_from_model: &'a Pose,
    /// Height of the table top, world z, metres.
    pub table_top_z: f64,
    /// The palm's orientation at the arm's home pose (fingers down): candidates that turn
    /// the wrist least from it are cheapest to reach.
    pub home_palm: UnitQuaternion<f64>,
    /// Finger set, orientation mode, tilt limit and the other grasp settings.
    pub config: &'a GraspConfig,
}

/// Ranked candidates and the annotations they refer to.
#[derive(Clone, Debug, Default)]
pub struct RankedGrasps {
    /// Grasps in the model frame; [`Candidate::annotation`] indexes them.
    pub annotations: Vec<GraspAnnotation>,
    /// World-frame candidates, best first.
    pub candidates: Vec<Candidate>,
    /// How many candidates survived each of the planner's own filters (empty for fixed lists).
    pub filters: FilterCounts,
    /// For a synthesising planner: each annotation's mode, contacts and quality, in the same order.
    pub synthesized: Vec<SynthesizedGrasp>,
    /// The planner that answered, when it is not the one the configuration names (`user`:
    /// the object's own grasps).
    pub planner: Option<String>,
}

/// A source of candidate grasps.
pub trait GraspPlanner: Send + Sync {
    /// A short name for records (`annotated`, `principal_axes`).
    fn name(&self) -> &str;
    /// Ranked candidates for the request (empty when it has none).
    fn plan(&self, request: &GraspRequest<'_>) -> RankedGrasps;
    /// The name of the planner that answers requests under `config` (records name it).
    fn name_for(&self, _config: &GraspConfig) -> String {
        self.name().to_string()
    }
}

/// The planner a configuration names (`grasp.planner`): the executor's default.
#[derive(Debug, Default)]
pub struct ConfiguredPlanner {
    synthesis: SynthesizedGrasps,
}

impl GraspPlanner for ConfiguredPlanner {
    fn name(&self) -> &str {
        "configured"
    }

    fn plan(&self, request: &GraspRequest<'_>) -> RankedGrasps {
        if !request.model.grasps.is_empty() {
            let mut r = ranked(request.model.grasps.iter().map(GraspAnnotation::from_spec).collect(), request);
            r.planner = Some("user".into());
            return r;
        }
        match request.config.planner {
            PlannerKind::Synthesis => self.synthesis.plan(request),
            PlannerKind::Annotated => AnnotatedGrasps.plan(request),
            PlannerKind::PrincipalAxes => PrincipalAxesGrasps.plan(request),
        }
    }

    fn name_for(&self, config: &GraspConfig) -> String {
        crate::names::Named::name(config.planner).to_string()
    }
}

/// Candidates from fixed annotations, ranked by wrist turn.
pub fn ranked(annotations: Vec<GraspAnnotation>, request: &GraspRequest<'_>) -> RankedGrasps {
    let candidates =
        rank_candidates(request.model, request.world_from_model, &annotations, request.config, request.home_palm);
    RankedGrasps { annotations, candidates, ..RankedGrasps::default() }
}

/// The object's annotations ([`annotations_for`]): hand-made for the paper objects,
/// principal axes of the point cloud otherwise.
#[derive(Clone, Copy, Debug, Default)]
pub struct AnnotatedGrasps;

impl GraspPlanner for AnnotatedGrasps {
    fn name(&self) -> &str {
        "annotated"
    }

    fn plan(&self, request: &GraspRequest<'_>) -> RankedGrasps {
        ranked(annotations_for(request.model), request)
    }
}

/// Grasps across the principal axes of the point cloud, for every object alike.
#[derive(Clone, Copy, Debug, Default)]
pub struct PrincipalAxesGrasps;

impl GraspPlanner for PrincipalAxesGrasps {
    fn name(&self) -> &str {
        "principal_axes"
    }

    fn plan(&self, request: &GraspRequest<'_>) -> RankedGrasps {
        ranked(default_annotations(request.model), request)
    }
}

/// A fixed list of annotations, for every object (tests, and users who bring their own).
#[derive(Clone, Debug, Default)]
pub struct FixedGrasps(pub Vec<GraspAnnotation>);

impl GraspPlanner for FixedGrasps {
    fn name(&self) -> &str {
        "fixed"
    }

    fn plan(&self, request: &GraspRequest<'_>) -> RankedGrasps {
        ranked(self.0.clone(), request)
    }
}
