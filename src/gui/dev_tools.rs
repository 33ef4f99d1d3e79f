//! Developer tools: where a frame's time goes (`--frame-stats`: the simulation's ticks, our
//! systems and UI, the whole frame) and the CPU clock spans our systems time themselves with.

use bevy::prelude::*;

use super::GuiSet;
use crate::sim::Clock;

pub(super) fn plugin(app: &mut App) {
    app.init_resource::<FrameStats>()
        .add_systems(
            RunFixedMainLoop,
            (
                sim_begin.in_set(bevy::app::RunFixedMainLoopSystems::BeforeFixedMainLoop),
                sim_end.in_set(bevy::app::RunFixedMainLoopSystems::AfterFixedMainLoop),
            ),
        )
        .add_systems(Update, ours_begin.in_set(GuiSet::Stats));
}

/// Where a frame's time goes (`--frame-stats`): the simulation's ticks, our own systems and UI
/// (everything of this module's, egui's layout included), and the whole frame.
#[derive(Resource, Default, Debug, Clone)]
pub struct FrameStats {
    pub frames: u64,
    /// Seconds, summed over the frames counted.
    pub frame: f64,
    pub sim: f64,
    /// The simulation's wall time: the CPU of its thread and whatever its rayon helpers take
    /// while it waits for them (the render's rows run on every core).
    pub sim_wall: f64,
    /// Simulated seconds of the ticks counted.
    pub simulated: f64,
    pub ours: f64,
    pub ticks: u64,
    /// Frames drawn while the run waited for its controller (a program over the bridge to
    /// connect and say hello: [`crate::DriverWait`]), warm-up included.
    pub waiting: u64,
    last_tick: u64,
    sim_mark: Option<(f64, bevy::platform::time::Instant)>,
}

impl FrameStats {
    /// Frames before this are warm-up (shader compilation, the first uploads), not counted.
    const WARMUP: u64 = 30;
    fn counting(&self) -> bool {
        self.frames >= Self::WARMUP
    }

    /// The frames counted (after the warm-up).
    pub fn counted(&self) -> u64 {
        self.frames.saturating_sub(Self::WARMUP)
    }

    /// A one-line summary, per counted frame.
    pub fn summary(&self) -> String {
        let n = self.frames.saturating_sub(Self::WARMUP).max(1) as f64;
        format!(
            "frames {} (after {} warm-up): frame {:.2} ms (wall), simulation {:.2} ms CPU on its thread, {:.2} ms wall ({:.1} ticks, {:.1} % of the {:.1} ms they simulate), our systems and UI {:.2} ms CPU",
            self.frames.saturating_sub(Self::WARMUP),
            Self::WARMUP,
            1000.0 * self.frame / n,
            1000.0 * self.sim / n,
            1000.0 * self.sim_wall / n,
            self.ticks as f64 / n,
            100.0 * self.sim_wall / self.simulated.max(1e-9),
            1000.0 * self.simulated / n,
            1000.0 * self.ours / n
        ) + &if self.waiting > 0 {
            format!(
                "; {} frames drawn while the run waited for its driver",
                self.waiting
            )
        } else {
            String::new()
        }
    }
}

/// This thread's CPU time (s): what a system costs, not what the renderer's threads take from
/// it on a busy machine (wall time where the platform has no thread clock).
fn thread_cpu() -> f64 {
    #[cfg(unix)]
    {
        let mut ts = libc::timespec {
            tv_sec: 0,
            tv_nsec: 0,
        };
        // SAFETY: clock_gettime writes one timespec into the valid pointer given.
        if unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) } == 0 {
            return ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9;
        }
    }
    thread_local! {
        static START: bevy::platform::time::Instant = bevy::platform::time::Instant::now();
    }
    START.with(|s| s.elapsed().as_secs_f64())
}

/// CPU time of our systems since the frame's start (ns), summed over threads.
static OURS_NS: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

/// Counts the CPU time from here to the end of the scope as ours.
pub(crate) struct Span(f64);

pub(crate) fn span() -> Span {
    Span(thread_cpu())
}

impl Drop for Span {
    fn drop(&mut self) {
        let ns = ((thread_cpu() - self.0).max(0.0) * 1e9) as u64;
        OURS_NS.fetch_add(ns, std::sync::atomic::Ordering::Relaxed);
    }
}

// Exclusive: they run on the thread that runs the fixed loop, so the thread clock is its own.
fn sim_begin(world: &mut World) {
    world.resource_mut::<FrameStats>().sim_mark =
        Some((thread_cpu(), bevy::platform::time::Instant::now()));
}

fn sim_end(world: &mut World) {
    let (tick, hz) = world
        .get_resource::<Clock>()
        .map_or((0, 1), |c| (c.tick, c.tick_hz.max(1)));
    let mut s = world.resource_mut::<FrameStats>();
    if let Some((cpu, wall)) = s.sim_mark.take()
        && s.counting()
    {
        s.sim += thread_cpu() - cpu;
        s.sim_wall += wall.elapsed().as_secs_f64();
        let ticks = tick.saturating_sub(s.last_tick);
        s.ticks += ticks;
        s.simulated += ticks as f64 / f64::from(hz);
    }
    s.last_tick = tick;
}

fn ours_begin(
    mut s: ResMut<FrameStats>,
    time: Res<Time<Real>>,
    wait: Option<Res<crate::DriverWait>>,
) {
    if wait.is_some_and(|w| w.0.is_some()) {
        s.waiting += 1;
    }
    // What our systems and the UI took in the previous frame.
    let ns = OURS_NS.swap(0, std::sync::atomic::Ordering::Relaxed);
    if s.counting() {
        s.frame += time.delta_secs_f64();
        s.ours += ns as f64 * 1e-9;
    }
    s.frames += 1;
}
