//! Every `rafsim bench` subcommand runs on a tiny input and prints its baseline and its ratio
//! line (issue 28): the benchmarks the docs quote are commands that work, not only prose. Timings
//! are not asserted (never a timed test); what each line says is.
#![cfg(not(feature = "opencv"))]

mod common;

fn bench(args: &[&str]) -> String {
    let mut all = vec!["bench"];
    all.extend_from_slice(args);
    let o = common::run(&all);
    let out = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(
        o.status.success(),
        "bench {args:?}: {}\n{out}",
        String::from_utf8_lossy(&o.stderr)
    );
    out
}

#[test]
fn render_prints_the_reference_beside_it_and_identical_frames() {
    let out = bench(&["render", "--poses", "3", "--every", "400", "--repeats", "1"]);
    assert!(out.contains("baseline: reference ray caster"), "{out}");
    assert_eq!(
        out.matches("ratio ray caster / reference").count(),
        2,
        "{out}"
    );
    assert_eq!(
        out.matches("frames identical to the reference's").count(),
        2,
        "{out}"
    );
    // The sim's renderer on the level's pinhole camera, and how its frames differ.
    assert_eq!(
        out.matches("rafsim: analytic coverage (the sim's)").count(),
        2,
        "{out}"
    );
    // Its bands of rows on every thread draw the one-thread bytes.
    assert_eq!(
        out.matches("frames identical to the one-thread frames")
            .count(),
        2,
        "{out}"
    );
    assert_eq!(
        out.matches("against the ray caster's frames: mean |diff|")
            .count(),
        2,
        "{out}"
    );
}

#[test]
fn vision_scores_the_parity_set_and_a_matchs_frames() {
    let out = bench(&["vision", "--per-condition", "1", "--every", "400"]);
    assert!(
        out.contains("parity set: 6 frames (6 conditions x 1)"),
        "{out}"
    );
    assert!(
        out.contains("match frames (Round 3, analytic EKF, every 400)"),
        "{out}"
    );
    // A row per set for the Rust detector, each with its digest.
    let rows: Vec<&str> = out.lines().filter(|l| l.starts_with("| Rust |")).collect();
    assert_eq!(rows.len(), 2, "{out}");
    assert!(
        rows.iter()
            .all(|r| r.trim_end().ends_with('|') && r.contains("100.00 %"))
    );
    // Issue 26's line on the markers at least 20 px across, for each set, with a recall and a
    // median corner error.
    let large: Vec<&str> = out
        .lines()
        .filter(|l| l.starts_with("Markers at least 20 px across ("))
        .collect();
    assert_eq!(large.len(), 2, "{out}");
    assert!(
        large
            .iter()
            .all(|l| l.contains("Rust found ") && l.contains(" %, median corner RMS 0.")),
        "{out}"
    );
}

#[test]
fn match_and_soak_print_their_baseline_and_ratio() {
    let out = bench(&["match", "--secs", "2"]);
    assert!(out.contains("baseline: camera off, ground truth"), "{out}");
    assert!(out.contains("ratio sim speed full / baseline"), "{out}");
    assert!(out.contains("per frame: render"), "{out}");
    let out = bench(&["soak", "--runs", "3", "--secs", "1"]);
    let runs: Vec<&str> = out.lines().filter(|l| l.ends_with(" same")).collect();
    assert_eq!(
        runs.len(),
        3,
        "every run's report the same as the first: {out}"
    );
    assert!(out.contains("RSS from run 2 to run 3"), "{out}");
}

#[test]
fn bridge_prints_the_in_process_controller_beside_it() {
    let out = bench(&["bridge", "--secs", "1", "--rounds", "1"]);
    for line in [
        "camera off:",
        "in-process controller",
        "bridge (stdio, rafsim peer)",
        "every frame sent:",
        "base64 of a 640 x 480 frame",
    ] {
        assert!(out.contains(line), "{line}: {out}");
    }
    // 1 s at 0.04 s a period: 25 exchanges, each run.
    assert_eq!(out.matches("       25\n").count(), 2, "{out}");
    assert_eq!(
        out.matches("bridge overhead per period").count(),
        2,
        "{out}"
    );
}

#[test]
fn rf_and_mlp_train_ours_and_say_what_became_of_scikit_learn() {
    let dir = common::tmp();
    let data = dir.path().join("a");
    let o = common::run(&[
        "dataset",
        "--level",
        "levels/robotatfactory4.ron",
        "--kind",
        "a",
        "--grid",
        "0.2",
        "--headings",
        "4",
        "--out",
        common::p(&data),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for (kind, ours) in [("rf", "rafsim (forest.rs)"), ("mlp", "rafsim (mlp.rs)")] {
        let out = bench(&[kind, "--data", common::p(&data)]);
        assert!(out.contains(ours), "{kind}: {out}");
        // With scikit-learn installed the ratio; without it, a line that says so.
        assert!(
            out.contains("ratio train time rafsim / scikit-learn")
                || out.contains("scikit-learn: not run")
                || out.contains("scikit-learn: failed"),
            "{kind}: {out}"
        );
    }
}

/// The tests' time-out (`common::output_within`, which `common::run` and the window tests use)
/// kills a process that does not end and fails the test, naming the command.
#[test]
#[should_panic(expected = "did not end within 1 s: killed")]
fn a_process_that_hangs_fails_its_test_within_the_limit() {
    let mut cmd = std::process::Command::new("sleep");
    cmd.arg("30");
    common::output_within(&mut cmd, std::time::Duration::from_secs(1));
}
