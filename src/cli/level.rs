//! `rafsim level check`: validate a level and summarise it; `rafsim level model`: write the
//! level's default ML model to a file (the browser build's `model.bin`).

use std::collections::BTreeMap;
use std::path::PathBuf;

use super::{CliError, CliResult, load_level};

#[derive(clap::Subcommand, Debug)]
pub enum LevelCommand {
    /// Validate a level file and print a summary (markers, solids, slots).
    Check { file: PathBuf },
    /// Write the level's default ML model (the one `play` and `match` use, trained and cached
    /// at first use) to a file: what `web/build.sh` ships as the page's `model.bin`.
    Model {
        file: PathBuf,
        #[arg(long)]
        out: PathBuf,
    },
}

pub fn run(c: LevelCommand) -> CliResult {
    match c {
        LevelCommand::Model { file, out } => {
            let l = load_level(&file)?;
            let store = crate::model_store::ModelStore::user();
            let model = store
                .default_ml2(&l, &|s| eprintln!("{s}"))
                .map_err(|e| CliError::failed(e.to_string()))?;
            // The file the store read or wrote: named by the key the model records.
            let key = model.header.inputs.unwrap_or_default();
            let from = store
                .dir()
                .join(crate::model_store::default_file_name_for(&key));
            let bytes = std::fs::read(&from)
                .map_err(|e| CliError::failed(format!("{}: {e}", from.display())))?;
            crate::io::write_atomic(&out, &bytes)
                .map_err(|e| CliError::input(format!("{}: {e}", out.display())))?;
            println!(
                "{}: the default ML model of {}",
                out.display(),
                file.display()
            );
            Ok(())
        }
        LevelCommand::Check { file } => {
            let l = load_level(&file)?;
            let lv = &l.level;
            println!("{}: ok — {}", file.display(), lv.name);
            println!("  floor       {} x {} m", lv.floor.size.0, lv.floor.size.1);
            println!(
                "  markers     {} floor + {} wall = {} ({}), marker-set hash {:016x}",
                lv.floor_markers.len(),
                lv.wall_markers.len(),
                lv.floor_markers.len() + lv.wall_markers.len(),
                lv.dictionary,
                l.marker_set_hash()
            );
            let mut kinds: BTreeMap<String, usize> = BTreeMap::new();
            for s in &lv.solids {
                *kinds.entry(format!("{:?}", s.kind)).or_default() += 1;
            }
            let solids: Vec<String> = kinds.iter().map(|(k, n)| format!("{n} {k}")).collect();
            println!("  solids      {} ({})", lv.solids.len(), solids.join(", "));
            let mut slots: BTreeMap<String, usize> = BTreeMap::new();
            for s in &lv.slots {
                *slots.entry(format!("{:?}", s.kind)).or_default() += 1;
            }
            let slots_s: Vec<String> = slots.iter().map(|(k, n)| format!("{n} {k}")).collect();
            println!("  slots       {} ({})", lv.slots.len(), slots_s.join(", "));
            println!("  parts       {}", lv.parts.len());
            let sp = lv.start_pose;
            println!("  start       ({}, {}, {} deg)", sp.x, sp.y, sp.theta_deg);
            println!("  robot       {}", l.robot.name);
            println!(
                "  camera      {} {}x{} fx={:.1} fy={:.1}",
                l.camera.name, l.camera.width, l.camera.height, l.camera.fx, l.camera.fy
            );
            Ok(())
        }
    }
}
