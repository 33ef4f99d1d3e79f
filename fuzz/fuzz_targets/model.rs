#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    // A loaded model is safe to use: it predicts a row of its width.
    if let Ok(m) = rafsim::ml::model::Model::from_bytes(data, None) {
        let row = vec![0.5; m.header.n_features];
        let _ = m.predict(&row);
    }
});
