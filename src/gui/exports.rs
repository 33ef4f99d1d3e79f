//! One-click exports of the run so far into `out/` (native only): the report, the TUM
//! trajectories, a screenshot.

use bevy::prelude::*;

use std::path::PathBuf;

use super::error::GuiError;
use super::panels;
use super::script::report_json;
use crate::competition;
use crate::io::WriteError;
use crate::localization::LocalizerId;
use crate::sim::Clock;

pub(super) fn plugin(app: &mut App) {
    app.add_systems(Last, exports);
}

/// The panels' export buttons: files under `out/`, named by the tick (native only).
#[cfg(not(target_arch = "wasm32"))]
fn exports(world: &mut World) {
    use panels::{Export, PanelState};
    let Some(what) = world.resource_mut::<PanelState>().export.take() else {
        return;
    };
    let tick = world.get_resource::<Clock>().map_or(0, |c| c.tick);
    let dir = PathBuf::from("out");
    let result: Result<String, GuiError> = (|| {
        std::fs::create_dir_all(&dir).map_err(|e| WriteError::new(&dir, e))?;
        match what {
            Export::Report => {
                let json = report_json(world);
                let path = dir.join(format!("report-{tick}.json"));
                crate::io::write_atomic(&path, json.as_bytes())
                    .map_err(|e| WriteError::new(&path, e))?;
                Ok(path.display().to_string())
            }
            Export::Trajectories => {
                let folder = dir.join(format!("tum-{tick}"));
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
                            .filter_map(|r| {
                                Some((r.time, r.estimates.get(i).copied().flatten()?.pose))
                            })
                            .collect();
                        files.push((name, poses));
                    }
                }
                competition::write_tum(&folder, &files)?;
                Ok(format!(
                    "{} ({} trajectories)",
                    folder.display(),
                    files.len()
                ))
            }
            Export::Screenshot => {
                let path = dir.join(format!("screenshot-{tick}.png"));
                let target = path.clone();
                world
                    .spawn(bevy::render::view::screenshot::Screenshot::primary_window())
                    .observe(
                        move |shot: On<bevy::render::view::screenshot::ScreenshotCaptured>,
                              mut panel: ResMut<PanelState>| {
                            panel.message = match save_png(&shot.image, &target) {
                                Ok(()) => format!("wrote {}", target.display()),
                                Err(e) => e.to_string(),
                            };
                        },
                    );
                Ok(format!("{} (when the frame is captured)", path.display()))
            }
        }
    })();
    world.resource_mut::<PanelState>().message = match result {
        Ok(what) => format!("wrote {what}"),
        Err(e) => format!("export failed: {e}"),
    };
}

/// Encodes a captured screenshot as PNG (RGB) and writes it atomically.
pub(super) fn save_png(image: &Image, path: &std::path::Path) -> Result<(), GuiError> {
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
    crate::io::write_atomic(path, &bytes).map_err(|e| WriteError::file(path, e).into())
}
