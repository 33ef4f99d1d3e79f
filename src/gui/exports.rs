//! One-click exports of the run so far: the report, the TUM trajectories, a screenshot. The
//! files are made alike on both targets; natively they are written under `out/`, in the page
//! they become the browser's downloads (one per file).

use bevy::prelude::*;

use super::error::GuiError;
use super::panels::{Export, PanelState};
use super::script::report_json;
use crate::competition;
use crate::localization::LocalizerId;
use crate::sim::Clock;

pub(super) fn plugin(app: &mut App) {
    app.add_systems(Last, exports);
}

/// A file an export makes: its path under `out/` (`/`-separated) and its bytes.
pub(super) struct Made {
    pub path: String,
    pub bytes: Vec<u8>,
}

/// The panels' export buttons: the files, named by the tick.
fn exports(world: &mut World) {
    let Some(what) = world.resource_mut::<PanelState>().export.take() else {
        return;
    };
    let tick = world.get_resource::<Clock>().map_or(0, |c| c.tick);
    let files = match what {
        Export::Report => vec![Made {
            path: format!("report-{tick}.json"),
            bytes: report_json(world).into_bytes(),
        }],
        Export::Trajectories => trajectories(world, tick),
        Export::Screenshot => {
            let path = format!("screenshot-{tick}.png");
            world
                .spawn(bevy::render::view::screenshot::Screenshot::primary_window())
                .observe(
                    move |shot: On<bevy::render::view::screenshot::ScreenshotCaptured>,
                          mut panel: ResMut<PanelState>| {
                        let made = png(&shot.image).map(|bytes| Made {
                            path: path.clone(),
                            bytes,
                        });
                        panel.message = report(made.and_then(|m| save(&[m])));
                    },
                );
            world.resource_mut::<PanelState>().message =
                "screenshot: when the frame is captured".into();
            return;
        }
    };
    world.resource_mut::<PanelState>().message = report(save(&files));
}

fn report(saved: Result<String, GuiError>) -> String {
    match saved {
        Ok(what) => what,
        Err(e) => format!("export failed: {e}"),
    }
}

/// One TUM file per localizer and the truth's, in a folder named by the tick.
fn trajectories(world: &World, tick: u64) -> Vec<Made> {
    let mut files: Vec<competition::Trajectory> = Vec::new();
    if let Some(t) = world.get_resource::<crate::telemetry::Telemetry>() {
        files.push((
            LocalizerId::Truth,
            t.records.iter().map(|r| (r.time, r.truth)).collect(),
        ));
    }
    if let Some(log) = world.get_resource::<crate::telemetry::EstimateLog>() {
        for (i, &name) in log.names.iter().enumerate() {
            if name == LocalizerId::Truth {
                continue;
            }
            let poses = log
                .records
                .iter()
                .filter_map(|r| Some((r.time, r.estimates.get(i).copied().flatten()?.pose)))
                .collect();
            files.push((name, poses));
        }
    }
    files
        .iter()
        .map(|(name, poses)| Made {
            path: format!("tum-{tick}/{name}.tum"),
            bytes: competition::run::tum(poses).into_bytes(),
        })
        .collect()
}

/// Writes the files under `out/`, each atomically; what was written.
#[cfg(not(target_arch = "wasm32"))]
fn save(files: &[Made]) -> Result<String, GuiError> {
    use crate::io::WriteError;
    let out = std::path::Path::new("out");
    for f in files {
        let path = out.join(&f.path);
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(|e| WriteError::new(dir, e))?;
        }
        crate::io::write_atomic(&path, &f.bytes).map_err(|e| WriteError::file(&path, e))?;
    }
    Ok(match files {
        [one] => format!("wrote out/{}", one.path),
        _ => format!("wrote {} files under out/", files.len()),
    })
}

/// Hands the files to the browser as downloads (a folder's `/` becomes `-`).
#[cfg(target_arch = "wasm32")]
fn save(files: &[Made]) -> Result<String, GuiError> {
    for f in files {
        super::web::download(&f.path.replace('/', "-"), &f.bytes).map_err(GuiError::Download)?;
    }
    Ok(match files {
        [one] => format!("downloaded {}", one.path),
        _ => format!("downloaded {} files", files.len()),
    })
}

/// A captured screenshot as PNG (RGB).
pub(super) fn png(image: &Image) -> Result<Vec<u8>, GuiError> {
    let img = image
        .clone()
        .try_into_dynamic()
        .map_err(|e| GuiError::Screenshot(e.to_string()))?
        .to_rgb8();
    let mut bytes = Vec::new();
    img.write_to(
        &mut std::io::Cursor::new(&mut bytes),
        image::ImageFormat::Png,
    )
    .map_err(|e| GuiError::Screenshot(e.to_string()))?;
    Ok(bytes)
}

/// Encodes a captured screenshot as PNG and writes it atomically.
#[cfg(not(target_arch = "wasm32"))]
pub(super) fn save_png(image: &Image, path: &std::path::Path) -> Result<(), GuiError> {
    let bytes = png(image)?;
    crate::io::write_atomic(path, &bytes).map_err(|e| crate::io::WriteError::file(path, e).into())
}
