//! The rig's cameras, rendered offscreen by MuJoCo's own renderer through EGL
//! (Mesa's llvmpipe where there is no GPU), on a thread of their own: an EGL
//! context is current on one thread, and the console calls a robot from
//! another thread than the one that built it. The thread keeps a copy of the
//! model and draws the state it is sent (qpos, qvel, act, mocap, after
//! `mj_forward`), as dm_control's `Physics.render(camera_id=…)` draws it.

use crate::rig::Snapshot;
use mujoco_rs::mujoco_c::mjtObj;
use mujoco_rs::prelude::{MjData, MjModel, MjvCamera};
use mujoco_rs::renderer::MjRenderer;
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

/// One frame of each camera, RGB rows top first.
pub struct Frames {
    pub rgb: Vec<Vec<u8>>,
    /// Time spent drawing and reading each camera.
    pub elapsed: Vec<Duration>,
}

pub struct Cameras {
    names: Vec<String>,
    size: (u32, u32),
    requests: Option<SyncSender<Snapshot>>,
    frames: Receiver<Result<Frames, String>>,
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
        let ids = Cameras::ids(model, names)?;
        let mut model = model.clone();
        {
            // The offscreen buffer must hold the frame (dm_control refuses larger ones).
            let global = &mut model.vis_mut().global;
            global.offwidth = global.offwidth.max(size.0 as i32);
            global.offheight = global.offheight.max(size.1 as i32);
        }
        let (requests, inbox) = mpsc::sync_channel::<Snapshot>(1);
        let (outbox, frames) = mpsc::sync_channel::<Result<Frames, String>>(1);
        let (ready_tx, ready) = mpsc::sync_channel::<Result<(), String>>(1);
        let thread = std::thread::Builder::new()
            .name("mujoco-aloha cameras".into())
            .spawn(move || {
                let mut data = MjData::new(&model);
                let built = MjRenderer::builder()
                    .width(size.0)
                    .height(size.1)
                    .build(&model);
                let mut renderer = match built {
                    Ok(r) => {
                        let _ = ready_tx.send(Ok(()));
                        r
                    }
                    Err(e) => {
                        let _ = ready_tx.send(Err(format!("no OpenGL through EGL: {e}")));
                        return;
                    }
                };
                while let Ok(s) = inbox.recv() {
                    let _ = outbox.send(draw(&mut renderer, &mut data, &ids, &s));
                }
            })
            .map_err(|e| format!("cannot start the render thread: {e}"))?;
        match ready.recv() {
            Ok(Ok(())) => Ok(Cameras {
                names: names.to_vec(),
                size,
                requests: Some(requests),
                frames,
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

    /// Every camera's frame of this state.
    pub fn render(&self, state: Snapshot) -> Result<Frames, String> {
        let gone = || "the render thread is gone".to_string();
        self.requests
            .as_ref()
            .ok_or_else(gone)?
            .send(state)
            .map_err(|_| gone())?;
        self.frames.recv().map_err(|_| gone())?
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

fn draw(
    renderer: &mut MjRenderer,
    data: &mut MjData<&MjModel>,
    ids: &[usize],
    s: &Snapshot,
) -> Result<Frames, String> {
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
    let mut frames = Frames {
        rgb: Vec::with_capacity(ids.len()),
        elapsed: Vec::with_capacity(ids.len()),
    };
    for &id in ids {
        let t0 = Instant::now();
        renderer.set_camera(MjvCamera::new_fixed(id));
        renderer
            .sync_data(data)
            .map_err(|e| format!("render: {e}"))?;
        renderer.render().map_err(|e| format!("render: {e}"))?;
        let rgb = renderer.rgb_flat().ok_or("render: RGB is off")?.to_vec();
        frames.elapsed.push(t0.elapsed());
        frames.rgb.push(rgb);
    }
    Ok(frames)
}
