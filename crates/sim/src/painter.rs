//! Painting the camera's frames — render, lens, specks, lighting — and perceiving them, on a
//! thread of their own (issue 11: a frame is a third of a vision run's work, and it is not
//! needed until it arrives, a frame period or more after its capture). A real workcell does
//! the same: the camera's thread finds the blobs, the 1 kHz loop gets them.
//!
//! The frames are painted in capture order by one [`Painter`] whichever way it runs, so its
//! random streams (image noise, specks) are drawn in the same order, and its copy of the
//! controller's perception sees the same images: a run gives the same bits on the thread as
//! in place (tested). Images and blob lists travel to the thread and back by value through
//! bounded channels, polled, each side parked while it waits and unparked by the other:
//! nothing is allocated per frame, on either thread.

use std::sync::mpsc::{sync_channel, Receiver, SyncSender, TryRecvError, TrySendError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use nalgebra::Vector3;
use visforce_vision::perception::{Blob, Perception, PerceptionError};
use visforce_vision::GreyImage;

use visforce_vision::{CameraIntrinsics, CameraPose};

use crate::camera::LensDistortion;
use crate::noise::Gaussian;
use crate::render::{MarkerDisk, RenderConfig, Renderer, ToolGeometry};

/// What a captured frame shows.
#[derive(Debug, Clone, Copy)]
#[allow(
    clippy::large_enum_variant,
    reason = "one Shot a frame moves into a preallocated channel slot; boxing `Seen` would allocate a frame"
)]
pub(crate) enum Shot {
    /// The view blocked (`faults.occlusion_*`): background grey, nothing drawn.
    Blocked,
    /// The markers seen from `pose`, the tool if any, the lighting's gain if it changed.
    Seen {
        pose: CameraPose,
        tool: Option<ToolGeometry>,
        lighting_gain: Option<f64>,
        /// How far the surface, and the markers drawn on it, moved since the start
        /// (`surface.drop_*`), m.
        surface_shift: Vector3<f64>,
    },
}

/// A frame's image, and what perception found in it (`None`: not perceived here).
pub(crate) struct Canvas {
    pub(crate) image: GreyImage,
    /// Room for the perception's `max_blobs`.
    pub(crate) blobs: Vec<Blob>,
    pub(crate) perceived: Option<Result<(), PerceptionError>>,
}

impl Canvas {
    /// What perception made of the frame, if it ran here.
    pub(crate) fn perceived(&self) -> Option<Result<&[Blob], PerceptionError>> {
        self.perceived
            .as_ref()
            .map(|r| r.clone().map(|()| self.blobs.as_slice()))
    }
}

/// The renderer and the random streams of the image, and a copy of the controller's
/// perception: paints a [`Shot`] into a frame, and perceives it.
pub(crate) struct Painter {
    pub(crate) renderer: Renderer,
    pub(crate) noise: Gaussian,
    pub(crate) specks: Gaussian,
    pub(crate) markers: Vec<MarkerDisk>,
    /// The shift `markers` are drawn with (they move with the surface).
    pub(crate) markers_shift: Vector3<f64>,
    pub(crate) lens: LensDistortion,
    pub(crate) intrinsics: CameraIntrinsics,
    pub(crate) spurious_blobs: u64,
    pub(crate) perception: Option<Perception>,
}

impl Painter {
    /// Paints `shot` into `image`: the render, the lens, the specks every frame has, the
    /// lighting change.
    pub(crate) fn paint(&mut self, shot: &Shot, image: &mut GreyImage) {
        let Shot::Seen {
            pose,
            tool,
            lighting_gain,
            surface_shift,
        } = shot
        else {
            block_view(image, self.renderer.config());
            return;
        };
        if *surface_shift != self.markers_shift {
            let by = surface_shift - self.markers_shift;
            for marker in &mut self.markers {
                marker.center += by;
            }
            self.markers_shift = *surface_shift;
        }
        self.renderer
            .render(pose, &self.markers, tool.as_ref(), &mut self.noise, image);
        self.lens.apply(&self.intrinsics, image);
        add_specks(
            image,
            self.spurious_blobs,
            self.renderer.config(),
            &mut self.specks,
        );
        if let Some(gain) = lighting_gain {
            scale_brightness(image, *gain);
        }
    }
}

/// A frame to paint: its slot in the rig's ring, what it shows, its canvas, and whether to
/// perceive it.
pub(crate) struct Job {
    slot: usize,
    shot: Shot,
    canvas: Canvas,
    perceive: bool,
}

/// A painted frame: its slot, its canvas, and how long painting and perceiving took, ns.
pub(crate) struct Painted {
    pub(crate) slot: usize,
    pub(crate) canvas: Canvas,
    pub(crate) paint_ns: f64,
    pub(crate) perceive_ns: Option<f64>,
}

impl Painter {
    /// [`Painter::paint`] `job`, then perception if asked and there is one, timed.
    fn run(&mut self, job: Job) -> Painted {
        let Job {
            slot,
            shot,
            mut canvas,
            perceive,
        } = job;
        let started = Instant::now();
        self.paint(&shot, &mut canvas.image);
        let paint_ns = started.elapsed().as_nanos() as f64;
        canvas.perceived = None;
        let mut perceive_ns = None;
        if let (true, Some(perception)) = (perceive, &mut self.perception) {
            let started = Instant::now();
            canvas.blobs.clear();
            let blobs = &mut canvas.blobs;
            let found = perception
                .detect(&canvas.image)
                .map(|found| blobs.extend_from_slice(found));
            canvas.perceived = Some(found);
            perceive_ns = Some(started.elapsed().as_nanos() as f64);
        }
        Painted {
            slot,
            canvas,
            paint_ns,
            perceive_ns,
        }
    }
}

/// Where frames are painted: in place, when asked, or on a thread of their own.
pub(crate) enum Studio {
    InPlace(Box<Painter>),
    Thread {
        jobs: Option<SyncSender<Job>>,
        done: Receiver<Painted>,
        handle: Option<JoinHandle<()>>,
        perceives: bool,
    },
}

impl Studio {
    /// A studio for `painter`: on a thread of its own when `threaded` (in place if no thread
    /// can be started), for up to `capacity` frames at once.
    pub(crate) fn new(painter: Painter, threaded: bool, capacity: usize) -> Self {
        if !threaded {
            return Studio::InPlace(Box::new(painter));
        }
        let (jobs, inbox) = sync_channel::<Job>(capacity);
        let (outbox, done) = sync_channel::<Painted>(capacity);
        // The painter goes over once the thread runs, so that a failed spawn keeps it here.
        let (give, take) = sync_channel::<Box<Painter>>(1);
        let control = std::thread::current();
        let spawned = std::thread::Builder::new()
            .name("visforce-camera".into())
            .spawn(move || {
                let Some(mut painter) = wait_for(&take) else {
                    return;
                };
                while let Some(job) = wait_for(&inbox) {
                    // The outbox holds as many frames as can be in flight: never full.
                    if outbox.try_send(painter.run(job)).is_err() {
                        return;
                    }
                    control.unpark();
                }
            });
        let painter = Box::new(painter);
        let perceives = painter.perception.is_some();
        match spawned {
            Ok(handle) => match give.try_send(painter) {
                Ok(()) => {
                    handle.thread().unpark();
                    Studio::Thread {
                        jobs: Some(jobs),
                        done,
                        handle: Some(handle),
                        perceives,
                    }
                }
                Err(back) => Studio::InPlace(match back {
                    TrySendError::Full(p) | TrySendError::Disconnected(p) => p,
                }),
            },
            Err(_) => Studio::InPlace(painter),
        }
    }

    /// Paints `shot` into `canvas` of `slot` (and perceives it if `perceive`): done on return
    /// in place (`Some`), or sent to the thread (`None`: the canvas comes back from
    /// [`Self::collect`]).
    pub(crate) fn paint(
        &mut self,
        slot: usize,
        shot: Shot,
        canvas: Canvas,
        perceive: bool,
    ) -> Option<Painted> {
        let job = Job {
            slot,
            shot,
            canvas,
            perceive,
        };
        match self {
            Studio::InPlace(painter) => Some(painter.run(job)),
            Studio::Thread { jobs, handle, .. } => {
                // As many slots as frames in flight: the channel is never full.
                let sent = jobs.as_ref().is_some_and(|j| j.try_send(job).is_ok());
                if let (true, Some(handle)) = (sent, handle) {
                    handle.thread().unpark();
                    return None;
                }
                self.rethrow()
            }
        }
    }

    /// Whether frames are perceived here (the painter has a perception).
    pub(crate) fn perceives(&self) -> bool {
        match self {
            Studio::InPlace(painter) => painter.perception.is_some(),
            Studio::Thread { perceives, .. } => *perceives,
        }
    }

    /// The next frame the thread has painted, in the order they were sent; waits for it.
    pub(crate) fn collect(&mut self) -> Painted {
        let Studio::Thread { done, .. } = self else {
            unreachable!("frames painted in place are never collected")
        };
        match wait_for_painted(done) {
            Some(painted) => painted,
            None => self.rethrow(),
        }
    }

    /// The painting thread stopped: it panicked (a bug), so its panic goes on here.
    fn rethrow(&mut self) -> ! {
        if let Studio::Thread { jobs, handle, .. } = self {
            jobs.take();
            if let Some(Err(panic)) = handle.take().map(JoinHandle::join) {
                std::panic::resume_unwind(panic);
            }
        }
        panic!("the camera's painting thread stopped");
    }
}

impl Drop for Studio {
    fn drop(&mut self) {
        if let Studio::Thread { jobs, handle, .. } = self {
            // Without a sender the thread's wait ends once the jobs sent are done (their
            // frames fit in the outbox); then it is joined.
            jobs.take();
            if let Some(handle) = handle.take() {
                handle.thread().unpark();
                let _ = handle.join();
            }
        }
    }
}

/// The next message on `channel`, polling [`WORKER_SPINS`] times, then parking the thread
/// while there is none (the sender unparks it); `None` once the sender is gone and the
/// channel empty. Channels are only ever
/// polled, never waited on: a blocking receive allocates its waiter the first time it waits,
/// which would be at some frame of the run (nothing is allocated per frame).
fn wait_for<T>(channel: &Receiver<T>) -> Option<T> {
    let mut spins = 0u32;
    loop {
        match channel.try_recv() {
            Ok(message) => return Some(message),
            Err(TryRecvError::Empty) if spins < WORKER_SPINS => {
                spins += 1;
                std::hint::spin_loop();
            }
            Err(TryRecvError::Empty) => std::thread::park(),
            Err(TryRecvError::Disconnected) => return None,
        }
    }
}

/// How long the painting thread polls for its next frame before it parks: a parked thread
/// takes tens of µs to wake on a virtual machine, about a third of a frame's painting.
/// Measured on `visforce run flat` (2-core VM, 6 runs each): parked at once, median 0.50 s;
/// 2 000 polls 0.44 s; 20 000 polls 0.45 s; the rig's side polling too made it slower (the
/// two threads share the core's time).
const WORKER_SPINS: u32 = 2_000;

/// [`wait_for`] on the rig's side, which the painting thread unparks by the thread that
/// built the studio: a rig moved to another thread since is not unparked, so it also
/// re-polls every [`REPOLL`].
fn wait_for_painted(channel: &Receiver<Painted>) -> Option<Painted> {
    loop {
        match channel.try_recv() {
            Ok(message) => return Some(message),
            Err(TryRecvError::Empty) => std::thread::park_timeout(REPOLL),
            Err(TryRecvError::Disconnected) => return None,
        }
    }
}

/// How often a rig waiting for a frame looks again without being unparked.
const REPOLL: Duration = Duration::from_micros(200);

/// The view blocked (`faults.occlusion_*`): every pixel at the background grey.
pub(crate) fn block_view(image: &mut GreyImage, config: &RenderConfig) {
    image
        .pixels_mut()
        .fill(config.background.round().clamp(0.0, 255.0) as u8);
}

/// A lighting change (`faults.lighting_gain`): `I ← min(255, round(g·I))`.
pub(crate) fn scale_brightness(image: &mut GreyImage, gain: f64) {
    for p in image.pixels_mut() {
        *p = (f64::from(*p) * gain).round().min(255.0) as u8;
    }
}

/// `count` dark specks (`faults.spurious_blobs`) at uniform random places: each one pixel, or
/// two side by side (horizontally or vertically, at random), at the path markers' grey — dust
/// on the table, smaller than the smallest blob perception takes for a marker (0.3 of a
/// marker's ≈ 7.5 px).
pub(crate) fn add_specks(
    image: &mut GreyImage,
    count: u64,
    config: &RenderConfig,
    rng: &mut Gaussian,
) {
    let level = config.marker_level.round().clamp(0.0, 255.0) as u8;
    let (w, h) = (image.width() as f64, image.height() as f64);
    for _ in 0..count {
        let x = rng.uniform(0.0, w) as usize;
        let y = rng.uniform(0.0, h) as usize;
        image.set(x, y, level);
        match rng.uniform(0.0, 3.0) as u8 {
            0 => image.set(x + 1, y, level),
            1 => image.set(x, y + 1, level),
            _ => {}
        }
    }
}
