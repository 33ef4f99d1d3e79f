//! Scratch: why does the Rust backend miss markers OpenCV finds?
use glam::DVec2;
use rafsim::vision::*;
fn main() {
    let level = rafsim::level::load(std::path::Path::new("levels/robotatfactory4.ron")).unwrap();
    let set = parity::frames(&level, 30);
    let conds = parity::conditions();
    let ocv = Vision::new(
        Backend::Opencv,
        level.dictionary,
        MarkerSizes::from_level(&level.level),
    );
    let rs = Vision::new(
        Backend::Rust,
        level.dictionary,
        MarkerSizes::from_level(&level.level),
    );
    let mut shown = 0;
    for (fi, f) in set.iter().enumerate() {
        let a = ocv.detect_corners(&f.image).unwrap();
        let b = rs.detect_corners(&f.image).unwrap();
        for c in &a {
            if b.iter().any(|d| d.id == c.id) {
                continue;
            }
            let side = (0..4)
                .map(|i| (c.corners[(i + 1) % 4] - c.corners[i]).length())
                .fold(f64::MAX, f64::min);
            println!(
                "frame {fi} cond {} id {} side {:.1}px corners {:?}",
                conds[f.condition].name,
                c.id,
                side,
                c.corners
                    .iter()
                    .map(|p| (p.x as i32, p.y as i32))
                    .collect::<Vec<_>>()
            );
            shown += 1;
            if shown < 6 {
                f.image.save(format!("out/miss{fi}.png")).unwrap();
            }
        }
    }
    let _ = DVec2::ZERO;
}
