//! `rafsim level check`: validate a level and summarise it.

use std::collections::BTreeMap;
use std::path::PathBuf;

use super::{CliResult, load_level};

#[derive(clap::Subcommand, Debug)]
pub enum LevelCommand {
    /// Validate a level file and print a summary (markers, solids, slots).
    Check { file: PathBuf },
}

pub fn run(c: LevelCommand) -> CliResult {
    match c {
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
