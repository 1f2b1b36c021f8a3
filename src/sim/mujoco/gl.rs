//! MuJoCo's own OpenGL renderer as a second backend (feature `mujoco-gl`), for cross-checking
//! the CPU rasterizer: the same [`Frame`] (depth in metres along the optical axis,
//! segmentation ids of [`super::seg`], optional RGB) for a camera of the scene.
//!
//! The OpenGL context comes from mujoco-rs (`renderer` feature): an offscreen EGL pbuffer on
//! the first EGL device that gives one (a GPU, or Mesa's software device), no display needed.
//! Where none can be made, [`MujocoGlRenderer::new`] returns [`GlRenderError::NoContext`].
//!
//! Conventions, and how they meet the project's camera model ([`crate::geometry::Camera`]):
//! - MuJoCo's fixed camera with `fovy` and no sensor size has a symmetric frustum whose half
//!   height is `tan(fovy / 2)`, its width following the viewport's aspect, i.e. square pixels
//!   with `fy = H / 2 / tan(fovy / 2)`, as [`crate::geometry::Camera::from_mujoco`] assumes.
//! - OpenGL samples pixel `(i, j)` at window coordinates `(i + 0.5, j + 0.5)` and puts the
//!   optical axis at `(W / 2, H / 2)`; the OpenCV model samples pixel centres at integer
//!   coordinates with `cx = W / 2 - 1/2`, `cy = H / 2 - 1/2`. The two agree: no half-pixel shift.
//! - OpenGL rows run bottom-up; rows are flipped so row 0 is the top of the image.
//! - MuJoCo renders with a reversed depth buffer (1 at the near plane, 0 at the far plane).
//!   The buffer is read raw (`mjDEPTH_ZEROFAR`) and linearised in f64 with the near and far
//!   planes of the frame's own frustum (`vis.map.znear`/`zfar` × `stat.extent`):
//!   `z = n·f / (n + d·(f − n))`, the distance along the optical axis, as the rasterizer reports.
//! - Depth and segmentation come from one pass of MuJoCo's segmentation mode (flat colour =
//!   scene-geom index + 1, no lighting, multisampling off, so each pixel is sampled at its
//!   centre like the rasterizer does); RGB, when asked for, from a second, normal pass.
//! - Only what the rasterizer draws is drawn: geoms in visual groups 0–2 with non-zero alpha
//!   of the types it tessellates, objects through their visual geom `object/<name>/visual`
//!   (id `100 + i`); no decor (sites, frames, contact markers).
//!
//! An OpenGL context is bound to the thread that made it current: use a renderer on the thread
//! that created it.

use std::sync::Arc;

use mujoco_rs::mujoco_c::{mjtDepthMap, mjtRndFlag, mjv_copyData};
use mujoco_rs::prelude::*;
use mujoco_rs::renderer::MjRenderer;

use super::{Scene, Sim};
use crate::render::{Frame, Outputs, seg};
use crate::sim::render::RenderError;
use crate::sim::spec::OBJECT_PREFIX;

/// Extra scene-geom slots beyond the model's geoms (none are needed without decor).
const EXTRA_GEOMS: usize = 16;

/// Errors of the OpenGL backend.
#[derive(Debug, thiserror::Error)]
pub enum GlRenderError {
    /// No OpenGL context could be created (no EGL, no usable device or driver).
    #[error("no OpenGL context: {0}")]
    NoContext(String),
    /// The camera is unknown or unusable.
    #[error(transparent)]
    Camera(#[from] RenderError),
    /// The simulation runs another scene than the renderer was built for.
    #[error("the simulation's model is not the one this renderer was built for")]
    WrongScene,
    /// MuJoCo's renderer failed.
    #[error("MuJoCo OpenGL rendering failed: {0}")]
    Render(String),
}

/// Formats an error with its chain of sources.
fn chain(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut src = e.source();
    while let Some(inner) = src {
        s.push_str(": ");
        s.push_str(&inner.to_string());
        src = inner.source();
    }
    s
}

/// MuJoCo's OpenGL renderer for the cameras of one scene.
pub struct MujocoGlRenderer {
    // Field order is drop order: the rendering context must be freed while the OpenGL
    // context (owned by `gl`) still exists; `Drop` makes it current first.
    context: MjrContext,
    scene: MjvScene,
    option: MjvOption,
    /// Scratch copy of the simulation's state (MuJoCo's scene update wants mutable data).
    data: MjData<Arc<MjModel>>,
    /// Owns the OpenGL context (and a small context of its own, unused).
    gl: MjRenderer,
    model: Arc<MjModel>,
    /// Project segmentation id of each model geom; `None`: not drawn.
    geom_seg: Vec<Option<u16>>,
    /// Offscreen buffer size.
    buffer: (u32, u32),
}

impl std::fmt::Debug for MujocoGlRenderer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MujocoGlRenderer").field("buffer", &self.buffer).finish_non_exhaustive()
    }
}

impl MujocoGlRenderer {
    /// Creates an OpenGL context and MuJoCo's rendering context for `scene`.
    ///
    /// Returns [`GlRenderError::NoContext`] (never panics) when no OpenGL context can be made.
    /// MuJoCo itself ends the process if a context exists but cannot allocate its buffers.
    pub fn new(scene: &Scene) -> Result<Self, GlRenderError> {
        let model = scene.model.clone();
        // The pbuffer is not drawn to (MuJoCo renders into its own framebuffer object).
        let gl = MjRenderer::builder()
            .width(1)
            .height(1)
            .rgb(false)
            .depth(false)
            .build(&model)
            .map_err(|e| GlRenderError::NoContext(chain(&e)))?;
        // SAFETY: `build` succeeded, so its OpenGL context is current on this thread; it lives
        // (in `gl`) as long as this rendering context, and `Drop` makes it current again.
        let mut context = unsafe { MjrContext::new(&model) };
        context.offscreen();
        let (mut bw, mut bh) = (context.ffi().offWidth.max(0) as u32, context.ffi().offHeight.max(0) as u32);
        let (need_w, need_h) = scene.cameras().iter().fold((1, 1), |(w, h), c| (w.max(c.width), h.max(c.height)));
        if need_w > bw || need_h > bh {
            (bw, bh) = (bw.max(need_w), bh.max(need_h));
            context.resize_offscreen(bw, bh);
            context.offscreen();
        }
        // SAFETY: a plain field of MuJoCo's context, read by mjr_readPixels.
        unsafe { context.ffi_mut().readDepthMap = mjtDepthMap::mjDEPTH_ZEROFAR as i32 };
        let scene_v = MjvScene::new(&model, model.ffi().ngeom as usize + EXTRA_GEOMS);
        let data = MjData::new(model.clone());
        Ok(MujocoGlRenderer {
            context,
            scene: scene_v,
            option: MjvOption::default(),
            data,
            gl,
            geom_seg: geom_seg_ids(scene),
            model,
            buffer: (bw, bh),
        })
    }

    /// Makes this renderer's OpenGL context current on the calling thread.
    fn make_current(&self) -> Result<(), GlRenderError> {
        // mujoco-rs exposes making the context current only through its asset uploads; one
        // over an empty asset list does just that.
        let m = &*self.model;
        let r = if m.nhfield() == 0 {
            self.gl.update_hfields_from(m)
        } else if m.ntex() == 0 {
            self.gl.update_textures_from(m)
        } else {
            self.gl.update_hfields_from(m)
        };
        r.map_err(|e| GlRenderError::Render(chain(&e)))
    }

    /// Renders scene camera `camera` of the simulation's current state.
    pub fn render(&mut self, sim: &Sim, camera: usize, outputs: Outputs) -> Result<Frame, GlRenderError> {
        if !Arc::ptr_eq(&sim.scene().model, &self.model) {
            return Err(GlRenderError::WrongScene);
        }
        let specs = sim.scene().cameras();
        if camera >= specs.len() {
            let available = specs.iter().map(|c| c.name.as_str()).collect::<Vec<_>>().join(", ");
            return Err(RenderError::UnknownCamera { name: format!("#{camera}"), available }.into());
        }
        sim.camera(camera).validate().map_err(RenderError::BadCamera)?;
        let (w, h) = (specs[camera].width as usize, specs[camera].height as usize);
        let mj_cam = sim.scene().index.camera[camera];

        self.make_current()?;
        // SAFETY: both datas belong to `self.model` (checked above); `dest` is allocated.
        unsafe {
            mjv_copyData(self.data.ffi_mut(), self.model.ffi(), sim.data().ffi());
        }
        let mut cam = MjvCamera::new_fixed(mj_cam);
        let catmask = MjtCatBit::mjCAT_STATIC as i32 | MjtCatBit::mjCAT_DYNAMIC as i32;
        self.scene.update_with_catmask(&mut self.data, &self.option, &MjvPerturb::default(), &mut cam, catmask);

        // Project id per scene geom; geoms the rasterizer does not draw get segid -1, which
        // MuJoCo's segmentation pass skips.
        let ngeom = self.scene.ffi().ngeom as usize;
        let mut lut = vec![seg::BACKGROUND; ngeom];
        // SAFETY: only `segid` is changed, which MuJoCo reads as "skip when negative".
        let geoms = unsafe { self.scene.geoms_mut() };
        for (k, g) in geoms.iter_mut().enumerate() {
            let id = (g.objtype == MjtObj::mjOBJ_GEOM as i32 && g.objid >= 0)
                .then(|| self.geom_seg.get(g.objid as usize).copied().flatten())
                .flatten();
            match id {
                Some(id) => lut[k] = id,
                None => g.segid = -1,
            }
        }
        let glcam = &self.scene.ffi().camera[0];
        let (near, far) = (glcam.frustum_near as f64, glcam.frustum_far as f64);

        let vp = MjrRectangle::new(0, 0, w as i32, h as i32);
        let mut ids = vec![0u8; 3 * w * h];
        let mut raw = vec![0f32; w * h];
        self.set_segmentation(true);
        self.scene.render(&vp, &self.context);
        self.context.read_pixels(Some(&mut ids), Some(&mut raw), &vp).map_err(|e| GlRenderError::Render(chain(&e)))?;

        let mut depth = vec![0f32; w * h];
        let mut segm = vec![seg::BACKGROUND; w * h];
        for j in 0..h {
            let src = j * w; // OpenGL row j counts from the bottom
            let dst = (h - 1 - j) * w;
            for i in 0..w {
                let p = &ids[3 * (src + i)..3 * (src + i) + 3];
                let code = p[0] as usize | (p[1] as usize) << 8 | (p[2] as usize) << 16;
                if code == 0 || code > ngeom {
                    continue;
                }
                segm[dst + i] = lut[code - 1];
                let d = raw[src + i] as f64;
                depth[dst + i] = (near * far / (near + d * (far - near))) as f32;
            }
        }

        let rgb = if outputs.rgb {
            self.set_segmentation(false);
            self.scene.render(&vp, &self.context);
            let mut buf = vec![0u8; 3 * w * h];
            self.context.read_pixels(Some(&mut buf), None, &vp).map_err(|e| GlRenderError::Render(chain(&e)))?;
            let row = 3 * w;
            let mut flipped = vec![0u8; buf.len()];
            for j in 0..h {
                flipped[(h - 1 - j) * row..(h - j) * row].copy_from_slice(&buf[j * row..(j + 1) * row]);
            }
            Some(flipped)
        } else {
            None
        };
        Ok(Frame { width: w, height: h, depth, seg: segm, rgb })
    }

    /// Switches MuJoCo's segmentation mode (with index colours) on or off.
    fn set_segmentation(&mut self, on: bool) {
        // SAFETY: plain flags of the scene.
        let flags = unsafe { &mut self.scene.ffi_mut().flags };
        flags[mjtRndFlag::mjRND_SEGMENT as usize] = on as u8;
        flags[mjtRndFlag::mjRND_IDCOLOR as usize] = on as u8;
        // The rasterizer draws both sides of every triangle; so must this, or a mesh with
        // inward-wound triangles (the paper's cup has some) shows what lies behind them.
        flags[mjtRndFlag::mjRND_CULL_FACE as usize] = 0;
    }
}

impl Drop for MujocoGlRenderer {
    fn drop(&mut self) {
        // The rendering context (dropped first) is freed with OpenGL calls.
        let _ = self.make_current();
    }
}

/// The project's segmentation id of every model geom, by the rules of
/// [`super::SceneRenderer`]; `None` for geoms it does not draw.
fn geom_seg_ids(scene: &Scene) -> Vec<Option<u16>> {
    let m = &scene.model;
    let robot_rank = super::visuals::robot_ranks(scene);
    let (gtype, gbody, ggroup, grgba, gmat, gdata) =
        (m.geom_type(), m.geom_bodyid(), m.geom_group(), m.geom_rgba(), m.geom_matid(), m.geom_dataid());
    let mat_rgba = m.mat_rgba();
    (0..m.ffi().ngeom as usize)
        .map(|g| {
            let body = gbody[g] as usize;
            if let Some(i) = scene.index.object_body.iter().position(|&ob| ob == body) {
                let visual = format!("{OBJECT_PREFIX}{}/visual", scene.spec.objects[i].0.name);
                return (m.id_to_name(MjtObjBase::mjOBJ_GEOM, g) == Some(visual.as_str())).then(|| seg::object_id(i));
            }
            let rgba = if gmat[g] >= 0 { mat_rgba[gmat[g] as usize] } else { grgba[g] };
            if ggroup[g] > 2 || rgba[3] == 0.0 {
                return None;
            }
            let drawn = match gtype[g] {
                MjtGeomBase::mjGEOM_PLANE
                | MjtGeomBase::mjGEOM_SPHERE
                | MjtGeomBase::mjGEOM_CAPSULE
                | MjtGeomBase::mjGEOM_ELLIPSOID
                | MjtGeomBase::mjGEOM_CYLINDER
                | MjtGeomBase::mjGEOM_BOX => true,
                MjtGeomBase::mjGEOM_MESH => gdata[g] >= 0,
                _ => false,
            };
            if !drawn {
                return None;
            }
            let name = m.id_to_name(MjtObjBase::mjOBJ_BODY, body).unwrap_or("");
            Some(match (robot_rank[body], gtype[g]) {
                (Some(r), _) => seg::ROBOT_FIRST + r,
                (None, MjtGeomBase::mjGEOM_PLANE) => seg::FLOOR,
                _ if name == "table" => seg::TABLE,
                _ => seg::FIXTURE,
            })
        })
        .collect()
}
