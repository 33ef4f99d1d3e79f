#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    // `meta.json`, a NUL byte, then `observations.csv`.
    let (meta, obs) = match data.iter().position(|&b| b == 0) {
        Some(i) => (&data[..i], &data[i + 1..]),
        None => (data, &b""[..]),
    };
    let _ = rafsim_fuzz::with_file("meta.json", meta, |p| {
        let dir = p.parent().expect("a folder");
        std::fs::write(dir.join("observations.csv"), obs).expect("a temporary file");
        rafsim::ml::dataset::Dataset::load(dir).map(|ds| {
            let rows = rafsim::ml::dataset::per_image(&ds.images, &ds.meta.layout);
            assert_eq!(rows.features.len(), rows.len() * rows.width);
        })
    });
});
