//! The rig's cameras, rendered offscreen by MuJoCo's own renderer through EGL
//! (Mesa's llvmpipe where there is no GPU), on a thread of their own: an EGL
//! context is current on one thread, and the console calls a robot from
//! another thread than the one that built it. The thread keeps a copy of the
//! model and draws the state it is sent (qpos, qvel, act, mocap, after
//! `mj_forward`), as dm_control's `Physics.render(camera_id=…)` draws it.

use crate::rig::Snapshot;
use glutin::api::egl::{
    context::PossiblyCurrentContext, device::Device, display::Display, surface::Surface,
};
use glutin::config::{ConfigSurfaceTypes, ConfigTemplateBuilder};
use glutin::context::{ContextApi, ContextAttributesBuilder, GlProfile, Version};
use glutin::prelude::{GlDisplay, NotCurrentGlContext, PossiblyCurrentGlContext};
use glutin::surface::{PbufferSurface, SurfaceAttributesBuilder};
use mujoco_rs::mujoco_c::{self as ffi, mjtCatBit, mjtObj, mjtRndFlag};
use mujoco_rs::prelude::{
    MjData, MjModel, MjrContext, MjrRectangle, MjvCamera, MjvOption, MjvPerturb, MjvScene,
};
use std::num::NonZero;
use std::sync::mpsc::{self, Receiver, SyncSender};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// The cameras the rig's MJCF names (scene.xml and the arms' wrists).
pub const RIG_CAMERAS: [&str; 7] = [
    "top",
    "angle",
    "front_close",
    "left_pillar",
    "right_pillar",
    "left_wrist",
    "right_wrist",
];

/// What a camera's frame is drawn with. The default is the MJCF's own, as
/// dm_control draws gym-aloha's observation: the shadow of the one light that
/// casts one (a 4096² shadow map), the materials' reflections, the skybox
/// (the rig has none) and the offscreen buffer's 4 samples a pixel. Each can be
/// turned off for speed on software GL; the camera's pose, field of view and
/// size stay what they are.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Quality {
    pub shadows: bool,
    pub reflections: bool,
    pub skybox: bool,
    /// Samples a pixel (multisampling); `None`: the MJCF's `offsamples`.
    pub samples: Option<u32>,
    /// The shadow map's side (pixels); `None`: the MJCF's `shadowsize`.
    pub shadow_size: Option<u32>,
}

impl Default for Quality {
    fn default() -> Quality {
        Quality {
            shadows: true,
            reflections: true,
            skybox: true,
            samples: None,
            shadow_size: None,
        }
    }
}

impl Quality {
    /// Everything off: no shadow, no reflections, no skybox, one sample a
    /// pixel. The same camera, pose and size; the arms cast no shadow on the
    /// table and edges are not smoothed.
    pub fn fast() -> Quality {
        Quality {
            shadows: false,
            reflections: false,
            skybox: false,
            samples: Some(0),
            shadow_size: None,
        }
    }
}

/// Where one camera's frame went, in order.
#[derive(Debug, Clone, Copy, Default)]
pub struct Phases {
    /// `mjv_updateScene`: the geoms, lights and camera from the state.
    pub update: Duration,
    /// `mjr_render` and `mjr_finish`: the drawing itself (with the shadow map).
    pub render: Duration,
    /// `mjr_readPixels`: the multisample resolve and the read-back.
    pub read: Duration,
    /// Rows flipped top first in place (OpenGL reads bottom up).
    pub flip: Duration,
}

impl Phases {
    pub fn total(&self) -> Duration {
        self.update + self.render + self.read + self.flip
    }
}

/// One frame of each camera, RGB rows top first.
pub struct Frames {
    pub rgb: Vec<Vec<u8>>,
    /// Time spent drawing and reading each camera.
    pub elapsed: Vec<Duration>,
    /// Each camera's time by phase; zero where the frame was the last one's
    /// (the state had not changed since).
    pub phases: Vec<Phases>,
    /// The frames are the last ones again: the state had not changed.
    pub reused: bool,
    /// The frames were drawn ahead ([`Cameras::prefetch`]), while the
    /// caller went on.
    pub prefetched: bool,
}

enum Request {
    Draw(Snapshot),
}

pub struct Cameras {
    names: Vec<String>,
    size: (u32, u32),
    gl: String,
    requests: Option<SyncSender<Request>>,
    frames: Receiver<Result<Frames, String>>,
    /// The state of a prefetch whose frames are not taken yet.
    pending: Option<Snapshot>,
    thread: Option<JoinHandle<()>>,
}

impl Cameras {
    /// The camera ids of `names` in `model`; an error names the first one it
    /// lacks and lists those it has.
    pub fn ids(model: &MjModel, names: &[String]) -> Result<Vec<usize>, String> {
        names
            .iter()
            .map(|n| {
                model.name_to_id(mjtObj::mjOBJ_CAMERA, n).ok_or_else(|| {
                    let have: Vec<&str> = (0..model.ffi().ncam as usize)
                        .filter_map(|i| model.id_to_name(mjtObj::mjOBJ_CAMERA, i))
                        .collect();
                    format!("the rig has no camera '{n}' (it has {})", have.join(", "))
                })
            })
            .collect()
    }

    /// Starts the render thread with its GL context; an error says why there
    /// is no GL (no EGL library, no device, no context).
    pub fn start(model: &MjModel, names: &[String], size: (u32, u32)) -> Result<Cameras, String> {
        Cameras::start_with(model, names, size, Quality::default())
    }

    pub fn start_with(
        model: &MjModel,
        names: &[String],
        size: (u32, u32),
        quality: Quality,
    ) -> Result<Cameras, String> {
        let ids = Cameras::ids(model, names)?;
        let mut model = model.clone();
        {
            // The offscreen buffer is the frame's size: every pixel of it is
            // cleared, multisampled and resolved, so none more than asked.
            let vis = model.vis_mut();
            vis.global.offwidth = size.0 as i32;
            vis.global.offheight = size.1 as i32;
            if let Some(n) = quality.samples {
                vis.quality.offsamples = n as i32;
            }
            if let Some(n) = quality.shadow_size {
                vis.quality.shadowsize = n as i32;
            }
        }
        let (requests, inbox) = mpsc::sync_channel::<Request>(1);
        let (outbox, frames) = mpsc::sync_channel::<Result<Frames, String>>(1);
        let (ready_tx, ready) = mpsc::sync_channel::<Result<String, String>>(1);
        let thread = std::thread::Builder::new()
            .name("mujoco-aloha cameras".into())
            .spawn(move || {
                let mut data = MjData::new(&model);
                let mut r = match Offscreen::new(&model, &ids, size, quality) {
                    Ok(r) => {
                        let _ = ready_tx.send(Ok(r.gl.describe()));
                        r
                    }
                    Err(e) => {
                        let _ = ready_tx.send(Err(format!("no OpenGL through EGL: {e}")));
                        return;
                    }
                };
                let mut last: Option<(Snapshot, Vec<Vec<u8>>)> = None;
                while let Ok(Request::Draw(s)) = inbox.recv() {
                    let reply = match &last {
                        Some((seen, rgb)) if same_state(seen, &s) => Ok(Frames {
                            rgb: rgb.clone(),
                            elapsed: vec![Duration::ZERO; rgb.len()],
                            phases: vec![Phases::default(); rgb.len()],
                            reused: true,
                            prefetched: false,
                        }),
                        _ => r.draw(&mut data, &s).inspect(|f| {
                            last = Some((s.clone(), f.rgb.clone()));
                        }),
                    };
                    let _ = outbox.send(reply);
                }
            })
            .map_err(|e| format!("cannot start the render thread: {e}"))?;
        match ready.recv() {
            Ok(Ok(gl)) => Ok(Cameras {
                names: names.to_vec(),
                size,
                gl,
                requests: Some(requests),
                frames,
                pending: None,
                thread: Some(thread),
            }),
            Ok(Err(e)) => {
                let _ = thread.join();
                Err(e)
            }
            Err(_) => {
                let _ = thread.join();
                Err("the render thread ended while it set up OpenGL".into())
            }
        }
    }

    pub fn names(&self) -> &[String] {
        &self.names
    }

    pub fn size(&self) -> (u32, u32) {
        self.size
    }

    /// The GL the frames are drawn with: EGL's version and GL's vendor,
    /// renderer and version strings (`llvmpipe` is Mesa's software rasterizer).
    pub fn gl(&self) -> &str {
        &self.gl
    }

    /// Every camera's frame of this state: a prefetch's of the same state
    /// if one was started (waiting for it to end), else drawn now (after
    /// waiting for a prefetch of another state to end).
    pub fn render(&mut self, state: Snapshot) -> Result<Frames, String> {
        let gone = || "the render thread is gone".to_string();
        if let Some(ahead) = self.pending.take() {
            let frames = self.frames.recv().map_err(|_| gone())?;
            if same_state(&ahead, &state) {
                let mut frames = frames?;
                frames.prefetched = true;
                return Ok(frames);
            }
        }
        self.send(state)?;
        self.frames.recv().map_err(|_| gone())?
    }

    /// The frames drawn ahead of a state at most `max_age_s` older than
    /// `now` (waiting for the draw to end), for a robot whose frames lag its
    /// joints on purpose (`frame_lag_periods`); None when no draw is out or
    /// it is older (its frames are then dropped).
    pub fn take_ahead(&mut self, now: &Snapshot, max_age_s: f64) -> Option<Result<Frames, String>> {
        let ahead = self.pending.take()?;
        let frames = match self.frames.recv() {
            Ok(frames) => frames,
            Err(_) => return Some(Err("the render thread is gone".to_string())),
        };
        // Half a physics step of slack for the float sum of times.
        let age = now.time - ahead.time;
        (age >= 0.0 && age <= max_age_s + 1e-4).then(|| {
            frames.map(|mut f| {
                f.prefetched = true;
                f
            })
        })
    }

    /// Starts drawing this state's frames on the render thread and returns:
    /// the next [`Cameras::render`] of the same state takes them. One at a
    /// time: while one is out, this does nothing.
    pub fn prefetch(&mut self, state: Snapshot) -> Result<(), String> {
        if self.pending.is_some() {
            return Ok(());
        }
        self.send(state.clone())?;
        self.pending = Some(state);
        Ok(())
    }

    fn send(&self, state: Snapshot) -> Result<(), String> {
        let gone = || "the render thread is gone".to_string();
        self.requests
            .as_ref()
            .ok_or_else(gone)?
            .send(Request::Draw(state))
            .map_err(|_| gone())
    }
}

impl Drop for Cameras {
    fn drop(&mut self) {
        self.requests = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// The same state to the bit: the same picture.
fn same_state(a: &Snapshot, b: &Snapshot) -> bool {
    fn bits(x: &[f64], y: &[f64]) -> bool {
        x.len() == y.len() && x.iter().zip(y).all(|(p, q)| p.to_bits() == q.to_bits())
    }
    a.time.to_bits() == b.time.to_bits()
        && bits(&a.qpos, &b.qpos)
        && bits(&a.qvel, &b.qvel)
        && bits(&a.act, &b.act)
        && bits(&a.mocap_pos, &b.mocap_pos)
        && bits(&a.mocap_quat, &b.mocap_quat)
}

/// An EGL context on the first EGL device (Mesa's software one without a
/// GPU), current on the render thread, as mujoco-rs's renderer makes it.
struct Gl {
    display: Display,
    context: PossiblyCurrentContext,
    surface: Surface<PbufferSurface>,
}

impl Gl {
    fn new() -> Result<Gl, String> {
        let device = Device::query_devices()
            .map_err(|e| e.to_string())?
            .next()
            .ok_or("no EGL device")?;
        // SAFETY: a device EGL listed; no native display.
        let display = unsafe { Display::with_device(&device, None) }.map_err(|e| e.to_string())?;
        let template = ConfigTemplateBuilder::new()
            .with_surface_type(ConfigSurfaceTypes::PBUFFER)
            .with_alpha_size(0)
            .with_depth_size(24)
            .with_stencil_size(8)
            .build();
        // SAFETY: the display is valid; the template asks for common formats.
        let config = unsafe { display.find_configs(template) }
            .map_err(|e| e.to_string())?
            .next()
            .ok_or("no EGL config with a pbuffer")?;
        let attrs = ContextAttributesBuilder::new()
            .with_profile(GlProfile::Compatibility)
            .with_context_api(ContextApi::OpenGl(Some(Version::new(2, 0))))
            .build(None);
        // SAFETY: display and config are valid.
        let context =
            unsafe { display.create_context(&config, &attrs) }.map_err(|e| e.to_string())?;
        // MuJoCo draws into its own framebuffer objects: the pbuffer only
        // carries the context.
        let one = NonZero::new(1).unwrap();
        let sattrs = SurfaceAttributesBuilder::<PbufferSurface>::new().build(one, one);
        // SAFETY: display and config are valid, the size is not zero.
        let surface = unsafe { display.create_pbuffer_surface(&config, &sattrs) }
            .map_err(|e| e.to_string())?;
        let context = context.make_current(&surface).map_err(|e| e.to_string())?;
        Ok(Gl {
            display,
            context,
            surface,
        })
    }

    fn make_current(&self) -> Result<(), String> {
        self.context
            .make_current(&self.surface)
            .map_err(|e| format!("EGL: {e}"))
    }

    /// EGL's version and glGetString's vendor, renderer and version.
    fn describe(&self) -> String {
        type GetString = unsafe extern "C" fn(u32) -> *const std::ffi::c_char;
        let f = self.display.get_proc_address(c"glGetString");
        if f.is_null() {
            return self.display.version_string();
        }
        // SAFETY: glGetString's signature; the context is current on this thread.
        let get: GetString =
            unsafe { std::mem::transmute::<*const std::ffi::c_void, GetString>(f) };
        let s = |name: u32| {
            // SAFETY: the GL_VENDOR, GL_RENDERER and GL_VERSION names.
            let p = unsafe { get(name) };
            if p.is_null() {
                "?".to_string()
            } else {
                // SAFETY: GL returns a NUL-terminated static string.
                unsafe { std::ffi::CStr::from_ptr(p) }
                    .to_string_lossy()
                    .into_owned()
            }
        };
        format!(
            "{}; GL {} / {} / {}",
            self.display.version_string(),
            s(0x1F00),
            s(0x1F01),
            s(0x1F02)
        )
    }
}

/// MuJoCo's scene and rendering context for the rig's cameras, on the thread
/// that owns the GL context. Fields drop in order: the context's GL objects
/// before the GL context.
struct Offscreen {
    context: MjrContext,
    scene: MjvScene,
    option: MjvOption,
    cameras: Vec<MjvCamera>,
    viewport: MjrRectangle,
    gl: Gl,
}

impl Offscreen {
    fn new(
        model: &MjModel,
        ids: &[usize],
        size: (u32, u32),
        quality: Quality,
    ) -> Result<Offscreen, String> {
        let gl = Gl::new()?;
        // SAFETY: the GL context was just made current on this thread, where
        // the context stays and is dropped.
        let mut context = unsafe { MjrContext::new(model) };
        context.offscreen();
        // Room for every model geom and 100 decorations, as mujoco-rs's renderer.
        let mut scene = MjvScene::new(model, model.ffi().ngeom as usize + 100);
        {
            // SAFETY: flags of a valid scene; mjv_updateScene leaves them.
            let flags = &mut unsafe { scene.ffi_mut() }.flags;
            flags[mjtRndFlag::mjRND_SHADOW as usize] = quality.shadows as u8;
            flags[mjtRndFlag::mjRND_REFLECTION as usize] = quality.reflections as u8;
            flags[mjtRndFlag::mjRND_SKYBOX as usize] = quality.skybox as u8;
        }
        Ok(Offscreen {
            context,
            scene,
            option: MjvOption::default(),
            cameras: ids.iter().map(|&id| MjvCamera::new_fixed(id)).collect(),
            viewport: MjrRectangle::new(0, 0, size.0 as i32, size.1 as i32),
            gl,
        })
    }

    fn draw(&mut self, data: &mut MjData<&MjModel>, s: &Snapshot) -> Result<Frames, String> {
        let fits = data.qpos().len() == s.qpos.len()
            && data.qvel().len() == s.qvel.len()
            && data.act().len() == s.act.len()
            && data.mocap_pos().len() * 3 == s.mocap_pos.len()
            && data.mocap_quat().len() * 4 == s.mocap_quat.len();
        if !fits {
            return Err("the state does not fit the cameras' model".into());
        }
        data.qpos_mut().copy_from_slice(&s.qpos);
        data.qvel_mut().copy_from_slice(&s.qvel);
        data.act_mut().copy_from_slice(&s.act);
        for (i, p) in data.mocap_pos_mut().iter_mut().enumerate() {
            p.copy_from_slice(&s.mocap_pos[3 * i..3 * i + 3]);
        }
        for (i, q) in data.mocap_quat_mut().iter_mut().enumerate() {
            q.copy_from_slice(&s.mocap_quat[4 * i..4 * i + 4]);
        }
        unsafe { data.ffi_mut().time = s.time };
        data.forward();
        self.gl.make_current()?;
        let (w, h) = (self.viewport.width as usize, self.viewport.height as usize);
        let n = self.cameras.len();
        let mut frames = Frames {
            rgb: Vec::with_capacity(n),
            elapsed: Vec::with_capacity(n),
            phases: Vec::with_capacity(n),
            reused: false,
            prefetched: false,
        };
        let perturb = MjvPerturb::default();
        for cam in self.cameras.iter_mut() {
            let mut p = Phases::default();
            let t = Instant::now();
            self.scene.update_with_catmask(
                data,
                &self.option,
                &perturb,
                cam,
                mjtCatBit::mjCAT_ALL as i32,
            );
            let t1 = Instant::now();
            p.update = t1 - t;
            // SAFETY: the scene and context are valid, the context's GL
            // context current on this thread.
            unsafe {
                ffi::mjr_render(self.viewport, self.scene.ffi_mut(), self.context.ffi());
                ffi::mjr_finish();
            }
            let t2 = Instant::now();
            p.render = t2 - t1;
            let mut rgb = vec![0u8; 3 * w * h];
            self.context
                .read_pixels(Some(&mut rgb), None, &self.viewport)
                .map_err(|e| format!("render: {e}"))?;
            let t3 = Instant::now();
            p.read = t3 - t2;
            flip_rows(&mut rgb, 3 * w);
            p.flip = t3.elapsed();
            frames.elapsed.push(p.total());
            frames.phases.push(p);
            frames.rgb.push(rgb);
        }
        Ok(frames)
    }
}

/// Rows top first, in place.
fn flip_rows(buf: &mut [u8], row: usize) {
    let h = buf.len() / row;
    for i in 0..h / 2 {
        let (top, bottom) = buf.split_at_mut((h - 1 - i) * row);
        top[i * row..(i + 1) * row].swap_with_slice(&mut bottom[..row]);
    }
}
