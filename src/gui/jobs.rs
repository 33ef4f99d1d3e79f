//! The jobs panel: a dataset generated and an ML approach 2 model trained in the background
//! (`model_store::train_ml2`, the default model's own recipe at other grid and
//! heading steps or with another regressor), with a progress bar; when it is done the model is
//! saved under `out/` and, if asked, swapped into the run's ML localizers between two ticks
//! ([`Roster::set_model`]) without stopping the run, and into the session for later restarts.
//!
//! A background job needs a thread, so it exists only where threads do (not in the browser
//! build). A swap happens at whatever tick the job finishes: a run with a swap is not one the
//! headless mode reproduces (the report says which model each ML localizer began with; the
//! panel says at which tick it changed).

use std::sync::Arc;
use std::sync::atomic::{AtomicU32, Ordering};

use bevy::prelude::*;

use super::GuiError;
use super::session::Session;
use crate::field::Field;
use crate::localization::Roster;
use crate::ml::model::{Model, ModelKind};
use crate::model_store::{ML2_DEFAULT, Ml2Training};
use crate::sim::Clock;

pub(super) fn plugin(app: &mut App) {
    app.init_resource::<Jobs>().add_systems(
        Update,
        jobs_system
            .after(super::timeline::what_if)
            .in_set(super::GuiSet::Update),
    );
}

/// What a finished job gives: the model, its rows and training rows, or why it failed.
type JobResult = Result<(Model, usize, usize), crate::ml::MlError>;

/// Work on a thread of its own, with the share done (0 to 1) and its result when it is over:
/// the jobs panel's training and the "what if" frames rendered again.
pub struct Background<T> {
    /// The share done (an f32's bits).
    progress: Arc<AtomicU32>,
    result: Arc<std::sync::Mutex<Option<T>>>,
}

impl<T: Send + 'static> Background<T> {
    /// Runs `work` on a thread named `name`; `work` reports the share done to the function it
    /// is given.
    #[cfg(not(target_arch = "wasm32"))]
    pub fn spawn(
        name: &str,
        work: impl FnOnce(&(dyn Fn(f32) + Sync)) -> T + Send + 'static,
    ) -> Result<Self, GuiError> {
        let progress = Arc::new(AtomicU32::new(0));
        let result = Arc::new(std::sync::Mutex::new(None));
        let (p, r) = (progress.clone(), result.clone());
        std::thread::Builder::new()
            .name(name.into())
            .spawn(move || {
                let out = work(&|share: f32| p.store(share.to_bits(), Ordering::Relaxed));
                if let Ok(mut slot) = r.lock() {
                    *slot = Some(out);
                }
            })
            .map_err(|e| GuiError::Thread(e.to_string()))?;
        Ok(Self { progress, result })
    }

    /// Background work needs a thread: none in the browser build.
    #[cfg(target_arch = "wasm32")]
    pub fn spawn(
        _name: &str,
        _work: impl FnOnce(&(dyn Fn(f32) + Sync)) -> T + Send + 'static,
    ) -> Result<Self, GuiError> {
        Err(GuiError::NotInBrowser(
            "background work needs threads: not in the browser build".into(),
        ))
    }

    /// The share done.
    pub fn progress(&self) -> f32 {
        f32::from_bits(self.progress.load(Ordering::Relaxed))
    }

    /// The result, once (`None` while the work goes on).
    pub fn take(&self) -> Option<T> {
        self.result.lock().ok().and_then(|mut r| r.take())
    }
}

/// The jobs panel's state.
#[derive(Resource)]
pub struct Jobs {
    pub how: Ml2Training,
    /// Swap the model into the run when it is done.
    pub swap: bool,
    /// Asked for by the Start button.
    pub asked: bool,
    job: Option<Background<JobResult>>,
    pub status: String,
}

impl Default for Jobs {
    fn default() -> Self {
        Self {
            how: ML2_DEFAULT,
            swap: true,
            asked: false,
            job: None,
            status: String::new(),
        }
    }
}

impl Jobs {
    /// The share done of the job under way (`None`: none).
    pub fn progress(&self) -> Option<f32> {
        self.job.as_ref().map(Background::progress)
    }

    /// The regressors a job may train: the default model's (one linear model per marker), the
    /// paper's four and smartcore's (the SVR on at most `ml::extra::SVR_MAX_ROWS` of the rows,
    /// a seeded subset; the status line says how many).
    pub const KINDS: [ModelKind; 9] = [
        ModelKind::MarkerRidge,
        ModelKind::Rf,
        ModelKind::Knn,
        ModelKind::Mlp,
        ModelKind::Gb,
        ModelKind::Ridge,
        ModelKind::Lasso,
        ModelKind::Tree,
        ModelKind::Svr,
    ];
}

/// Starts the job asked for; takes a finished job's model.
pub fn jobs_system(
    mut jobs: ResMut<Jobs>,
    mut session: ResMut<Session>,
    roster: Option<ResMut<Roster>>,
    field: Option<Res<Field>>,
    clock: Option<Res<Clock>>,
) {
    let _cpu = super::dev_tools::span();
    if std::mem::take(&mut jobs.asked) && jobs.job.is_none() {
        match &field {
            Some(f) => start(&mut jobs, f.level.clone()),
            None => jobs.status = "no run to train for yet".into(),
        }
    }
    let Some(result) = jobs.job.as_ref().and_then(Background::take) else {
        return;
    };
    jobs.job = None;
    let (model, rows, trained) = match result {
        Ok(r) => r,
        Err(e) => {
            jobs.status = format!("the job failed: {e}");
            return;
        }
    };
    let sigma = model.header.residual_sigma.unwrap_or_default();
    let mut status = format!(
        "trained {:?} on {trained} of {rows} rows in {:.1} s; held-out RMS {:.0} mm, {:.0} mm, {:.1}°",
        jobs.how.kind,
        model.header.train_seconds,
        1000.0 * sigma[0],
        1000.0 * sigma[1],
        sigma[2].to_degrees()
    );
    #[cfg(not(target_arch = "wasm32"))]
    {
        let path = std::path::PathBuf::from("out").join(format!(
            "model-{}.model",
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.as_secs())
        ));
        let saved = std::fs::create_dir_all("out")
            .map_err(|e| e.to_string())
            .and_then(|()| model.save(&path).map_err(|e| e.to_string()));
        status += &match saved {
            Ok(()) => format!("; saved as {}", path.display()),
            Err(e) => format!("; not saved: {e}"),
        };
    }
    let model = Arc::new(model);
    let has_ml = session.specs.iter().any(|s| s.model().is_some());
    if jobs.swap && has_ml {
        if let Some(mut roster) = roster {
            roster.set_model(&model);
        }
        session.specs = session.specs.iter().map(|s| s.with_model(&model)).collect();
        status += &format!(
            "; the ML localizers use it from tick {}",
            clock.map_or(0, |c| c.tick + 1)
        );
    } else if jobs.swap {
        status += "; this run has no ML localizer to give it to (an ML scenario has)";
    }
    jobs.status = status;
}

fn start(jobs: &mut Jobs, level: Arc<crate::level::LoadedLevel>) {
    let how = jobs.how;
    if !(how.grid.is_finite() && how.grid >= 0.03 && how.headings >= 1) {
        jobs.status = "the grid step must be at least 3 cm, and one heading at least".into();
        return;
    }
    let spawned = Background::spawn("rafsim-job", move |progress| {
        crate::model_store::train_ml2(&level, &how, progress)
    });
    match spawned {
        Ok(job) => {
            jobs.job = Some(job);
            jobs.status = format!(
                "generating dataset A at {:.0} cm × {} headings, then training {:?}...",
                100.0 * how.grid,
                how.headings,
                how.kind
            );
        }
        Err(e) => jobs.status = format!("could not start the job: {e}"),
    }
}
