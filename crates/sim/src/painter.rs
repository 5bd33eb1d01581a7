//! Painting the camera's frames — render, lens, specks, lighting — on a thread of their own
//! (issue 11: a frame is a quarter of a vision run's work, and it is not needed until it
//! arrives, a frame period or more after its capture).
//!
//! The frames are painted in capture order by one [`Painter`] whichever way it runs, so its
//! random streams (image noise, specks) are drawn in the same order and a run gives the same
//! bits on the thread as in place (tested). Images travel to the thread and back by value
//! through bounded channels: nothing is allocated per frame.

use std::sync::mpsc::{sync_channel, Receiver, SyncSender};
use std::thread::JoinHandle;
use std::time::Instant;

use visforce_control::vision::GreyImage;

use visforce_control::vision::{CameraIntrinsics, CameraPose};

use crate::camera::LensDistortion;
use crate::noise::Gaussian;
use crate::render::{MarkerDisk, RenderConfig, Renderer, ToolGeometry};

/// What a captured frame shows.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Shot {
    /// The view blocked (`faults.occlusion_*`): background grey, nothing drawn.
    Blocked,
    /// The markers seen from `pose`, the tool if any, the lighting's gain if it changed.
    Seen {
        pose: CameraPose,
        tool: Option<ToolGeometry>,
        lighting_gain: Option<f64>,
    },
}

/// The renderer and the random streams of the image: paints a [`Shot`] into a frame.
pub(crate) struct Painter {
    pub(crate) renderer: Renderer,
    pub(crate) noise: Gaussian,
    pub(crate) specks: Gaussian,
    pub(crate) markers: Vec<MarkerDisk>,
    pub(crate) lens: LensDistortion,
    pub(crate) intrinsics: CameraIntrinsics,
    pub(crate) spurious_blobs: u64,
}

impl Painter {
    /// Paints `shot` into `image`: the render, the lens, the specks every frame has, the
    /// lighting change.
    pub(crate) fn paint(&mut self, shot: &Shot, image: &mut GreyImage) {
        let Shot::Seen {
            pose,
            tool,
            lighting_gain,
        } = shot
        else {
            block_view(image, self.renderer.config());
            return;
        };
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

/// A frame to paint: its slot in the rig's ring, what it shows, and its image.
pub(crate) struct Job {
    slot: usize,
    shot: Shot,
    image: GreyImage,
}

/// A painted frame: its slot, its image, and how long painting took, ns.
pub(crate) struct Painted {
    pub(crate) slot: usize,
    pub(crate) image: GreyImage,
    pub(crate) paint_ns: f64,
}

/// Where frames are painted: in place, when asked, or on a thread of their own.
pub(crate) enum Studio {
    InPlace(Box<Painter>),
    Thread {
        jobs: Option<SyncSender<Job>>,
        done: Receiver<Painted>,
        handle: Option<JoinHandle<()>>,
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
        let spawned = std::thread::Builder::new()
            .name("visforce-camera".into())
            .spawn(move || {
                let Ok(mut painter) = take.recv() else {
                    return;
                };
                for mut job in inbox {
                    let started = Instant::now();
                    painter.paint(&job.shot, &mut job.image);
                    let painted = Painted {
                        slot: job.slot,
                        image: job.image,
                        paint_ns: started.elapsed().as_nanos() as f64,
                    };
                    if outbox.send(painted).is_err() {
                        return;
                    }
                }
            });
        let painter = Box::new(painter);
        match spawned {
            Ok(handle) => match give.send(painter) {
                Ok(()) => Studio::Thread {
                    jobs: Some(jobs),
                    done,
                    handle: Some(handle),
                },
                Err(back) => Studio::InPlace(back.0),
            },
            Err(_) => Studio::InPlace(painter),
        }
    }

    /// Paints `shot` into `image` of `slot`: done on return in place (`Some`), or sent to the
    /// thread (`None`: the image comes back from [`Self::collect`]).
    pub(crate) fn paint(&mut self, slot: usize, shot: Shot, mut image: GreyImage) -> Option<Painted> {
        match self {
            Studio::InPlace(painter) => {
                let started = Instant::now();
                painter.paint(&shot, &mut image);
                Some(Painted {
                    slot,
                    image,
                    paint_ns: started.elapsed().as_nanos() as f64,
                })
            }
            Studio::Thread { jobs, .. } => {
                let job = Job { slot, shot, image };
                if let Some(Err(_)) = jobs.as_ref().map(|j| j.send(job)) {
                    self.rethrow();
                }
                None
            }
        }
    }

    /// The next frame the thread has painted, in the order they were sent; waits for it.
    pub(crate) fn collect(&mut self) -> Painted {
        match self {
            Studio::InPlace(_) => unreachable!("frames painted in place are never collected"),
            Studio::Thread { done, .. } => match done.recv() {
                Ok(painted) => painted,
                Err(_) => self.rethrow(),
            },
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
        if let Studio::Thread { jobs, done, handle } = self {
            // Closing the job channel ends the thread's loop; frames still in the pipe are
            // drained so that it is not left blocked on a full outbox.
            jobs.take();
            while done.recv().is_ok() {}
            if let Some(handle) = handle.take() {
                let _ = handle.join();
            }
        }
    }
}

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
