//! The ceiling camera as the controller meets it (SPEC §1, §4): frames captured at 30 Hz from
//! the true (possibly moving) camera, rendered with the markers and the tool, distorted by the
//! lens, and delivered one frame period after their capture — plus the camera faults of
//! `[faults]` (issue 7): frames that never arrive, extra latency, a blocked view, a lighting
//! change and spurious dark specks.
//!
//! Every image buffer is allocated by [`CameraRig::new`]: capturing and delivering frames
//! allocates nothing. Frames are painted on a thread of their own where the machine has a
//! second core ([`crate::painter`]), with the same bits as in place.

use nalgebra::{IsometryMatrix3, Vector3};
use serde::Serialize;
use visforce_vision::guidance::VisionError;
use visforce_vision::perception::{Blob, Perception, PerceptionError};
use visforce_vision::GreyImage;

use crate::camera::{LensDistortion, TrueCamera};
use crate::faults::FaultClock;
use crate::noise::Gaussian;
use crate::painter::{Canvas, Painted, Painter, Shot, Studio};
use crate::render::{MarkerDisk, RenderConfig, Renderer, ToolGeometry};
use crate::scenario::{FaultsConfig, Scenario};
use crate::surface::{Surface, SurfaceShape};
use crate::workcell::{render_config, FRAME_DT, MARKER_FROM_TIP};

/// Random streams of the camera faults (distinct from the image noise's 23 and the F/T's 11).
const DROP_STREAM: u64 = 29;
const SPECK_STREAM: u64 = 31;

/// Frames the controller refused, by the reason it gave (`Controller::on_frame`'s errors).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct FramesRejected {
    /// No marker of the map and no marker-like blob anywhere: the view is blocked.
    pub view_blocked: u32,
    /// Perception could not analyse the frame (too many blobs, wrong size).
    pub perception: u32,
    /// Any other reason.
    pub other: u32,
}

impl FramesRejected {
    /// Counts one refusal.
    fn count(&mut self, error: &VisionError) {
        match error {
            VisionError::ViewBlocked { .. } => self.view_blocked += 1,
            VisionError::Perception(_) => self.perception += 1,
            _ => self.other += 1,
        }
    }
}

thread_local! {
    /// Whether this thread runs one of several simulations at once, a core each.
    static CORES_TAKEN: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Whether this thread was told every core already runs a simulation
/// ([`cores_taken_on_this_thread`]).
pub(crate) fn cores_taken() -> bool {
    CORES_TAKEN.with(std::cell::Cell::get)
}

/// Tells the rigs [`CameraRig::new`] builds on this thread that every core already runs a
/// simulation (a suite's worker, one per core): their frames are then painted in place, as
/// a painting thread would only compete with the other simulations (measured: `visforce paper
/// --seeds 1,2,3,4,5` 6.6–7.6 s with the threads, 5.6–6.9 s without).
pub fn cores_taken_on_this_thread(taken: bool) {
    CORES_TAKEN.with(|c| c.set(taken));
}

/// A frame in flight: its canvas (`None` while it is being painted on the thread), capture
/// time and the time it arrives.
struct InFlight {
    canvas: Option<Canvas>,
    capture_t: f64,
    arrives_at: f64,
}

/// The camera, its painter, the camera faults and the frames in flight.
pub struct CameraRig {
    camera: TrueCamera,
    studio: Studio,
    faults: FaultsConfig,
    drops: Gaussian,
    /// How long the last frame handed back by the painter took to paint and to perceive, ns.
    last_paint_ns: Option<f64>,
    last_perceive_ns: Option<f64>,
    /// A ring of frames: `in_flight` of them from `oldest` on, in capture order.
    frames: Vec<InFlight>,
    oldest: usize,
    in_flight: usize,
    next_capture: f64,
    dropped: u32,
    rejected: FramesRejected,
    /// How far the surface moved since the start (`surface.drop_*`): the markers with it.
    surface_shift: Vector3<f64>,
}

impl CameraRig {
    /// The rig of `scenario`, the markers at `lifted` (on `surface`); its frames are painted
    /// on a thread of their own if `sim.camera_thread` asks, the machine has more than one
    /// core and this thread has not been told they are all taken
    /// ([`cores_taken_on_this_thread`]). With `perception` (a
    /// copy of the controller's) every captured frame is perceived there too, and
    /// [`Arrival::perceived`] carries what it found.
    pub fn new(
        scenario: &Scenario,
        surface: &SurfaceShape,
        lifted: &[Vector3<f64>],
        perception: Option<Perception>,
    ) -> Self {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        let threaded = scenario.sim.camera_thread && cores > 1 && !cores_taken();
        Self::with_painting_thread(scenario, surface, lifted, perception, threaded)
    }

    /// [`Self::new`], with the frames painted on a thread of their own or in place, as asked
    /// (the same bits either way).
    pub fn with_painting_thread(
        scenario: &Scenario,
        surface: &SurfaceShape,
        lifted: &[Vector3<f64>],
        perception: Option<Perception>,
        threaded: bool,
    ) -> Self {
        let camera = TrueCamera::new(&scenario.camera);
        let markers = lifted
            .iter()
            .map(|p| MarkerDisk {
                center: *p,
                normal: surface.normal(p),
            })
            .collect();
        let faults = scenario.faults.clone();
        // A frame is delivered `FRAME_DT + latency` after its capture, and one is captured
        // every `FRAME_DT`: at most ⌈1 + latency/FRAME_DT⌉ + 1 are in flight at once.
        let capacity = (1.0 + faults.frame_latency_s / FRAME_DT).ceil() as usize + 1;
        let (width, height) = (camera.intrinsics.width, camera.intrinsics.height);
        let painter = Painter {
            renderer: Renderer::new(
                RenderConfig {
                    blur_sigma_px: scenario.camera.blur_px,
                    ..render_config()
                },
                camera.intrinsics,
            ),
            noise: Gaussian::new(scenario.seed, 23),
            specks: Gaussian::new(scenario.seed, SPECK_STREAM),
            markers,
            markers_shift: Vector3::zeros(),
            lens: LensDistortion::new(scenario.camera.distortion_k1),
            intrinsics: camera.intrinsics,
            spurious_blobs: faults.spurious_blobs,
            perception,
        };
        let max_blobs = painter
            .perception
            .as_ref()
            .map_or(0, |p| p.config().max_blobs);
        Self {
            studio: Studio::new(painter, threaded, capacity),
            frames: (0..capacity)
                .map(|_| InFlight {
                    canvas: Some(Canvas {
                        image: GreyImage::new(width, height),
                        blobs: Vec::with_capacity(max_blobs),
                        perceived: None,
                    }),
                    capture_t: 0.0,
                    arrives_at: 0.0,
                })
                .collect(),
            oldest: 0,
            in_flight: 0,
            camera,
            drops: Gaussian::new(scenario.seed, DROP_STREAM),
            faults,
            last_paint_ns: None,
            last_perceive_ns: None,
            next_capture: 0.0,
            dropped: 0,
            rejected: FramesRejected::default(),
            surface_shift: Vector3::zeros(),
        }
    }

    /// The surface moved by `shift` from where it started (`surface.drop_*`): frames
    /// captured from now on draw the markers painted on it moved with it.
    pub fn move_surface(&mut self, shift: Vector3<f64>) {
        self.surface_shift = shift;
    }

    /// The true camera (for the metrics).
    pub fn camera(&self) -> &TrueCamera {
        &self.camera
    }

    /// The true camera, to schedule its move.
    pub fn camera_mut(&mut self) -> &mut TrueCamera {
        &mut self.camera
    }

    /// Frames that never arrived (`faults.frame_drop_rate`).
    pub fn dropped(&self) -> u32 {
        self.dropped
    }

    /// Frames the controller refused, by reason.
    pub fn rejected(&self) -> FramesRejected {
        self.rejected
    }

    /// The image taken before the arm covers the markers (the arm parked out of view), with
    /// the spurious specks every frame has (not perceived here: the controller takes its map
    /// from it). Call it before the first capture.
    pub fn reference_frame(&mut self) -> &GreyImage {
        let shot = Shot::Seen {
            pose: self.camera.pose_at(0.0),
            tool: None,
            lighting_gain: None,
            surface_shift: self.surface_shift,
        };
        self.paint(0, shot, false);
        self.settle(0);
        &self.canvas(0).image
    }

    /// Paints `shot` into the frame of `slot`, in place or on the thread. A slot whose frame
    /// is still being painted (captures that outran their deliveries: the caller never took
    /// them) is waited for and painted over, as in place.
    fn paint(&mut self, slot: usize, shot: Shot, perceive: bool) {
        self.settle(slot);
        let Some(canvas) = self.frames[slot].canvas.take() else {
            unreachable!("a settled slot holds its canvas");
        };
        if let Some(painted) = self.studio.paint(slot, shot, canvas, perceive) {
            self.put_back(painted);
        }
    }

    /// Waits until the canvas of `slot` is back from the painting thread (at once in place).
    fn settle(&mut self, slot: usize) {
        while self.frames[slot].canvas.is_none() {
            let painted = self.studio.collect();
            self.put_back(painted);
        }
    }

    fn put_back(&mut self, painted: Painted) {
        self.last_paint_ns = Some(painted.paint_ns);
        self.last_perceive_ns = painted.perceive_ns.or(self.last_perceive_ns);
        self.frames[painted.slot].canvas = Some(painted.canvas);
    }

    /// The canvas of a settled slot.
    fn canvas(&self, slot: usize) -> &Canvas {
        match &self.frames[slot].canvas {
            Some(canvas) => canvas,
            None => unreachable!("slot {slot} was settled"),
        }
    }

    /// How long the last frame painted took, ns, once per frame (`None` until the next one
    /// comes back from the painter).
    pub fn take_paint_ns(&mut self) -> Option<f64> {
        self.last_paint_ns.take()
    }

    /// How long the last frame perceived by the rig took, ns, once per frame.
    pub fn take_perceive_ns(&mut self) -> Option<f64> {
        self.last_perceive_ns.take()
    }

    /// Whether the rig perceives its frames (it was given a perception).
    pub fn perceives(&self) -> bool {
        self.studio.perceives()
    }

    /// Whether the rig's frames are painted on a thread of their own.
    pub fn paints_on_thread(&self) -> bool {
        matches!(self.studio, Studio::Thread { .. })
    }

    /// Whether a frame is due for capture at `t` (30 Hz from t = 0).
    pub fn due(&self, t: f64) -> bool {
        t >= self.next_capture - 1e-9
    }

    /// The oldest frame in flight, once it has arrived by `t`; hand it to the controller,
    /// then call [`Self::delivered`]. Waits for its painting to finish.
    pub fn arrived(&mut self, t: f64) -> Option<Arrival<'_>> {
        let oldest = self.oldest;
        let frame = &self.frames[oldest];
        if !(self.in_flight > 0 && t >= frame.arrives_at - 1e-9) {
            return None;
        }
        self.settle(oldest);
        let frame = &self.frames[oldest];
        let canvas = self.canvas(oldest);
        Some(Arrival {
            capture_t: frame.capture_t,
            image: &canvas.image,
            perceived: canvas.perceived(),
        })
    }

    /// Hands each frame that has arrived by `t` to `receive`, oldest first; `receive` answers
    /// with the controller's reason if it refused the frame.
    pub fn deliver<E>(
        &mut self,
        t: f64,
        mut receive: impl FnMut(Arrival<'_>) -> Result<Option<VisionError>, E>,
    ) -> Result<(), E> {
        while let Some(arrival) = self.arrived(t) {
            let refused = receive(arrival)?;
            self.delivered(refused.as_ref());
        }
        Ok(())
    }

    /// The frame of [`Self::arrived`] is delivered; `refused` is the controller's reason if it
    /// could not use it.
    pub fn delivered(&mut self, refused: Option<&VisionError>) {
        if let Some(error) = refused {
            self.rejected.count(error);
        }
        self.oldest = (self.oldest + 1) % self.frames.len();
        self.in_flight -= 1;
    }

    /// Captures the frame of time `t` with the tool at `tool`: it arrives one frame period
    /// plus `faults.frame_latency_s` after its scheduled capture, unless it is dropped. The
    /// fault times are read on `clock`.
    pub fn capture(&mut self, t: f64, tool: &ToolGeometry, clock: &FaultClock) {
        let scheduled = self.next_capture;
        self.next_capture += FRAME_DT;
        let faults = &self.faults;
        if faults.frame_drop_rate > 0.0 && self.drops.uniform(0.0, 1.0) < faults.frame_drop_rate {
            self.dropped += 1;
            return;
        }
        let slot = (self.oldest + self.in_flight) % self.frames.len();
        self.in_flight += 1;
        let frame = &mut self.frames[slot];
        frame.capture_t = t;
        frame.arrives_at = scheduled + FRAME_DT + faults.frame_latency_s;
        let shot = if clock.within(t, faults.occlusion_at_s, faults.occlusion_s) {
            Shot::Blocked
        } else {
            let lit = faults.lighting_gain != 1.0 && clock.reached(t, faults.lighting_at_s);
            Shot::Seen {
                pose: self.camera.pose_at(t),
                tool: Some(*tool),
                lighting_gain: lit.then_some(faults.lighting_gain),
                surface_shift: self.surface_shift,
            }
        };
        self.paint(slot, shot, true);
    }
}

/// A frame delivered: its capture time, its image, and — when the rig perceives its frames —
/// what perception found in it or why it refused it.
#[derive(Debug)]
pub struct Arrival<'a> {
    pub capture_t: f64,
    pub image: &'a GreyImage,
    pub perceived: Option<Result<&'a [Blob], PerceptionError>>,
}

/// The stylus as the camera sees it, the tip at `base_from_tip`: drawn from the tip up to the
/// marker ([`MARKER_FROM_TIP`]), which crowns it — seen from the ceiling the marker is the
/// tool's top (the hand and the arm above it are not drawn). `p_mark = p_tip − R t_mark`.
pub fn stylus_seen(base_from_tip: &IsometryMatrix3<f64>) -> ToolGeometry {
    let rot = *base_from_tip.rotation.matrix();
    let tip = base_from_tip.translation.vector;
    let marker = tip - rot * MARKER_FROM_TIP;
    ToolGeometry {
        tip,
        top: marker,
        marker,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::painter::{add_specks, block_view, scale_brightness};
    use crate::scenario::FaultPhase;

    fn grey(level: u8) -> GreyImage {
        let mut image = GreyImage::new(8, 8);
        image.pixels_mut().fill(level);
        image
    }

    #[test]
    fn brightness_saturates_at_255_and_halves_with_rounding() {
        let mut image = grey(150);
        image.set(0, 0, 40);
        image.set(1, 0, 101);
        scale_brightness(&mut image, 2.0);
        assert_eq!(image.get(0, 0), Some(80));
        assert_eq!(image.get(2, 2), Some(255));
        let mut image = grey(150);
        image.set(1, 0, 101);
        scale_brightness(&mut image, 0.5);
        assert_eq!(image.get(1, 0), Some(51));
        assert_eq!(image.get(3, 3), Some(75));
    }

    #[test]
    fn specks_are_one_or_two_marker_dark_pixels_each() {
        let config = render_config();
        let mut image = GreyImage::new(256, 256);
        image.pixels_mut().fill(150);
        add_specks(&mut image, 40, &config, &mut Gaussian::new(5, SPECK_STREAM));
        let dark = image.pixels().iter().filter(|&&p| p == 40).count();
        assert!((40..=80).contains(&dark), "{dark} dark pixels");
        assert!(image.pixels().iter().all(|&p| p == 40 || p == 150));
    }

    #[test]
    fn a_blocked_view_is_uniform_background() {
        let mut image = grey(7);
        block_view(&mut image, &render_config());
        assert!(image.pixels().iter().all(|&p| p == 150));
    }

    /// Capture at every due tick of `seconds` s (1 kHz), delivering what has arrived first;
    /// the capture and arrival times of the delivered frames.
    fn delivered(scenario: &Scenario, seconds: f64) -> (Vec<(f64, f64)>, CameraRig) {
        let surface = crate::workcell::surface_of(scenario);
        let lifted = [Vector3::new(0.6, 0.0, 0.2), Vector3::new(0.62, 0.02, 0.2)];
        let mut rig = CameraRig::new(scenario, &surface, &lifted, None);
        let clock = FaultClock::new(FaultPhase::Run);
        let tip = Vector3::new(0.6, 0.0, 0.25);
        let tool = upright_tool(tip);
        let mut out = Vec::new();
        for tick in 0..(seconds * 1e3) as usize {
            let t = tick as f64 * 1e-3;
            while let Some(arrival) = rig.arrived(t) {
                out.push((arrival.capture_t, t));
                rig.delivered(None);
            }
            if rig.due(t) {
                rig.capture(t, &tool, &clock);
            }
        }
        (out, rig)
    }

    /// The stylus upright with its tip at `tip`, the marker 0.1 m above.
    fn upright_tool(tip: Vector3<f64>) -> ToolGeometry {
        ToolGeometry {
            tip,
            top: tip + Vector3::z() * 0.1,
            marker: tip + Vector3::z() * 0.1,
        }
    }

    /// A delivered frame: capture time, pixels, blobs if the rig perceived it.
    type Delivered = (f64, Vec<u8>, Option<Vec<Blob>>);

    /// Every delivered frame's pixels and blobs, from a rig built as asked, through the faults
    /// that change a frame (lighting, occlusion, specks, drops).
    fn frames_of(threaded: bool, perceive: bool) -> Vec<Delivered> {
        let mut scenario = Scenario::default();
        for key in [
            "faults.spurious_blobs=3",
            "faults.frame_drop_rate=0.2",
            "faults.lighting_at_s=0.3",
            "faults.lighting_gain=0.8",
            "faults.occlusion_at_s=0.5",
            "faults.occlusion_s=0.1",
        ] {
            scenario.set(key).unwrap();
        }
        let surface = crate::workcell::surface_of(&scenario);
        let lifted = [Vector3::new(0.6, 0.0, 0.2), Vector3::new(0.62, 0.02, 0.2)];
        let intrinsics = TrueCamera::new(&scenario.camera).intrinsics;
        let perception = perceive.then(|| {
            Perception::new(Default::default(), intrinsics.width, intrinsics.height).unwrap()
        });
        let mut rig =
            CameraRig::with_painting_thread(&scenario, &surface, &lifted, perception, threaded);
        assert_eq!(rig.perceives(), perceive);
        let clock = FaultClock::new(FaultPhase::Run);
        let mut out = vec![(-1.0, rig.reference_frame().pixels().to_vec(), None)];
        for tick in 0..900 {
            let t = f64::from(tick) * 1e-3;
            let tip = Vector3::new(0.6 + 0.05 * t, 0.0, 0.25);
            let tool = upright_tool(tip);
            while let Some(arrival) = rig.arrived(t) {
                let blobs = arrival.perceived.map(|r| r.unwrap().to_vec());
                out.push((arrival.capture_t, arrival.image.pixels().to_vec(), blobs));
                rig.delivered(None);
            }
            if rig.due(t) {
                rig.capture(t, &tool, &clock);
            }
        }
        // Frames still in flight on the thread when the rig goes: dropping it must not hang.
        drop(rig);
        out
    }

    #[test]
    fn captures_never_delivered_paint_over_their_slots_in_both_modes() {
        let scenario = Scenario::default();
        let surface = crate::workcell::surface_of(&scenario);
        let lifted = [Vector3::new(0.6, 0.0, 0.2)];
        let clock = FaultClock::new(FaultPhase::Run);
        let tip = Vector3::new(0.6, 0.0, 0.25);
        let tool = upright_tool(tip);
        for threaded in [false, true] {
            let mut rig =
                CameraRig::with_painting_thread(&scenario, &surface, &lifted, None, threaded);
            for k in 0..10 {
                rig.capture(f64::from(k) * FRAME_DT, &tool, &clock);
            }
            assert!(rig.arrived(1.0).is_some(), "threaded {threaded}");
        }
    }

    #[test]
    fn a_thread_told_the_cores_are_taken_paints_in_place() {
        let scenario = Scenario::default();
        let surface = crate::workcell::surface_of(&scenario);
        let lifted = [Vector3::new(0.6, 0.0, 0.2)];
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        let rig = CameraRig::new(&scenario, &surface, &lifted, None);
        assert_eq!(rig.paints_on_thread(), cores > 1);
        cores_taken_on_this_thread(true);
        assert!(!CameraRig::new(&scenario, &surface, &lifted, None).paints_on_thread());
        cores_taken_on_this_thread(false);
        let mut off = scenario.clone();
        off.sim.camera_thread = false;
        assert!(!CameraRig::new(&off, &surface, &lifted, None).paints_on_thread());
        let forced = CameraRig::with_painting_thread(&scenario, &surface, &lifted, None, true);
        assert!(forced.paints_on_thread());
    }

    #[test]
    fn painting_on_the_thread_gives_the_frames_painted_in_place() {
        let in_place = frames_of(false, true);
        assert!(in_place.len() > 20, "{} frames", in_place.len());
        assert!(in_place[1..].iter().all(|(_, _, blobs)| blobs.is_some()));
        assert_eq!(frames_of(true, true), in_place);
        let unperceived = frames_of(true, false);
        assert!(unperceived.iter().all(|(_, _, blobs)| blobs.is_none()));
        let pixels = |frames: &[Delivered]| {
            frames
                .iter()
                .map(|f| (f.0, f.1.clone()))
                .collect::<Vec<_>>()
        };
        assert_eq!(pixels(&unperceived), pixels(&in_place));
    }

    #[test]
    fn frames_arrive_one_period_plus_the_latency_after_capture_in_order() {
        for latency in [0.0, 0.1, 0.5] {
            let mut scenario = Scenario::default();
            scenario.faults.frame_latency_s = latency;
            let (frames, _) = delivered(&scenario, 3.0);
            assert!(frames.len() >= 70, "{latency}: {} frames", frames.len());
            for w in frames.windows(2) {
                assert!(w[1].0 > w[0].0, "{latency}: out of order");
            }
            for (capture, arrival) in &frames {
                let delay = arrival - capture;
                assert!(
                    (delay - FRAME_DT - latency).abs() <= 1.5e-3,
                    "{latency}: delay {delay}"
                );
            }
        }
    }

    #[test]
    fn the_drop_rate_is_seeded_and_about_what_was_asked() {
        let mut scenario = Scenario::default();
        scenario.faults.frame_drop_rate = 0.5;
        let (a, rig) = delivered(&scenario, 20.0);
        let (b, _) = delivered(&scenario, 20.0);
        assert_eq!(a, b, "same seed, same frames");
        let total = a.len() as f64 + f64::from(rig.dropped());
        let rate = f64::from(rig.dropped()) / total;
        assert!((rate - 0.5).abs() < 0.06, "drop rate {rate} of {total}");
    }
}
