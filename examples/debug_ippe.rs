use glam::{DVec2, DVec3};
use rafsim::vision::*;
fn main() {
    let level = rafsim::level::load(std::path::Path::new("levels/robotatfactory4.ron")).unwrap();
    let set = parity::frames(&level, 20);
    let conds = parity::conditions();
    let (mut worst_r, mut worst_t) = ([0.0f64; 2], [0.0f64; 2]);
    let mut n = 0;
    for f in &set {
        let cam = &conds[f.condition].camera;
        let dist = cam.has_distortion() as usize;
        for m in f.truth.markers.iter().filter(|m| m.fully_visible) {
            // f32-rounded corners, as OpenCV receives them
            let c: [DVec2; 4] = std::array::from_fn(|i| {
                let p = m.corners[i].unwrap();
                DVec2::new(p[0] as f32 as f64 + 0.3, p[1] as f32 as f64 - 0.2)
            });
            let c: [DVec2; 4] = c.map(|p| DVec2::new(p.x as f32 as f64, p.y as f32 as f64));
            let a = pose::solve_square(cam, &c, m.size).unwrap();
            let b = opencv_backend::solve_square(cam, &c, m.size)
                .unwrap()
                .unwrap();
            let dr = (DVec3::from(a.best.rvec) - DVec3::from(b.best.rvec)).length();
            let dt = (DVec3::from(a.best.tvec) - DVec3::from(b.best.tvec)).length();
            worst_r[dist] = worst_r[dist].max(dr);
            worst_t[dist] = worst_t[dist].max(dt);
            n += 1;
        }
    }
    println!(
        "{n} markers; no distortion: max |drvec| {:.2e} rad, max |dtvec| {:.2e} m; distortion: {:.2e} rad, {:.2e} m",
        worst_r[0], worst_t[0], worst_r[1], worst_t[1]
    );
}
