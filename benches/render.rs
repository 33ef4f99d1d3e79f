//! `cargo bench --bench render`: render time per 640x480 frame, median over poses across the
//! official field, beside the single-sample baseline measured in the same run.

fn main() {
    let level = match rafsim::level::load(std::path::Path::new("levels/robotatfactory4.ron")) {
        Ok(l) => l,
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(2);
        }
    };
    println!("{}", rafsim::lab::bench::render(&level, 120, 3));
}
