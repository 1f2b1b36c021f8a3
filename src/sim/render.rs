//! Renders a world's live state through a camera: every visual the engine describes
//! ([`Physics::visuals`]) at its current pose ([`Physics::visual_poses`]), with the CPU
//! rasterizer. Whatever the engine, the cameras see the same kind of image.

use crate::geometry::Camera;
use crate::render::raster::{DrawItem, Frame, Lighting, Outputs, rasterize};
use crate::sim::physics::{Physics, Visual};

/// Static render data of a scene, built once; [`SceneRenderer::render`] reads poses per frame.
#[derive(Clone, Debug)]
pub struct SceneRenderer {
    visuals: Vec<Visual>,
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
    #[error(transparent)]
    BadCamera(#[from] crate::geometry::camera::CameraError),
}

impl SceneRenderer {
    /// A renderer of the visuals a world describes.
    pub fn new(world: &dyn Physics) -> Self {
        Self::from_visuals(world.visuals(), world.labels())
    }

    /// A renderer of `visuals` (in the order of the world's [`Physics::visual_poses`]).
    pub fn from_visuals(visuals: Vec<Visual>, labels: Vec<(u16, String)>) -> Self {
        SceneRenderer { visuals, labels }
    }

    /// Renders camera `camera` of the world's current state.
    pub fn render(&self, world: &dyn Physics, camera: usize, outputs: Outputs) -> Result<Frame, RenderError> {
        let cam = self.camera(world, camera)?;
        Ok(self.render_with(world, &cam, outputs))
    }

    /// The OpenCV camera of scene camera `camera`, checked.
    pub fn camera(&self, world: &dyn Physics, camera: usize) -> Result<Camera, RenderError> {
        let cameras = &world.spec().cameras;
        if camera >= cameras.len() {
            let available = cameras.iter().map(|c| c.name.as_str()).collect::<Vec<_>>().join(", ");
            return Err(RenderError::UnknownCamera { name: format!("#{camera}"), available });
        }
        let cam = world.camera(camera);
        cam.validate().map_err(RenderError::BadCamera)?;
        Ok(cam)
    }

    /// Renders the current state through any camera (e.g. one with calibration error).
    pub fn render_with(&self, world: &dyn Physics, camera: &Camera, outputs: Outputs) -> Frame {
        rasterize(camera, &self.items(world, |_| true), &world.lighting(), outputs)
    }

    /// Renders the current state in another style: `lighting`, each visual in the colour
    /// `colour` gives it, and `extra` items drawn with the scene (domain randomisation).
    pub fn render_styled(
        &self,
        world: &dyn Physics,
        camera: &Camera,
        lighting: &Lighting,
        colour: impl Fn(&Visual) -> [f32; 3],
        extra: &[DrawItem<'_>],
        outputs: Outputs,
    ) -> Frame {
        let mut items: Vec<DrawItem<'_>> = self
            .visuals
            .iter()
            .zip(world.visual_poses())
            .map(|(v, pose)| DrawItem { mesh: &v.mesh, world_from_local: pose, seg_id: v.seg_id, color: colour(v) })
            .collect();
        items.extend_from_slice(extra);
        rasterize(camera, &items, lighting, outputs)
    }

    /// The visuals `keep` accepts, at their current poses.
    fn items(&self, world: &dyn Physics, keep: impl Fn(&Visual) -> bool) -> Vec<DrawItem<'_>> {
        self.visuals
            .iter()
            .zip(world.visual_poses())
            .filter(|(v, _)| keep(v))
            .map(|(v, pose)| DrawItem { mesh: &v.mesh, world_from_local: pose, seg_id: v.seg_id, color: v.color })
            .collect()
    }

    /// Renders object instance `object` alone (no occluders), for full silhouettes
    /// (BOP's `mask/`).
    pub fn render_object_only(&self, world: &dyn Physics, camera: &Camera, object: usize) -> Frame {
        let items = self.items(world, |v| v.object == Some(object));
        rasterize(camera, &items, &Lighting::default(), Outputs::default())
    }

    /// Looks a camera up by name.
    pub fn camera_index(world: &dyn Physics, name: &str) -> Result<usize, RenderError> {
        let cameras = &world.spec().cameras;
        cameras.iter().position(|c| c.name == name).ok_or_else(|| RenderError::UnknownCamera {
            name: name.into(),
            available: cameras.iter().map(|c| c.name.as_str()).collect::<Vec<_>>().join(", "),
        })
    }
}
