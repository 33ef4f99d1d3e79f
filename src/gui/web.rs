//! The window in the browser (wasm32): what the page says to open (its URL, or a file the user
//! opened), the default ML model the page fetched before starting, where errors go (the page,
//! not a terminal), and the page's JS hook.
//!
//! `web/index.html` fetches `model.bin` (trained natively by `web/build.sh`: the model file
//! crosses over, never the training, whose random streams differ between 32- and 64-bit
//! targets) into `window.rafsimModel`, keeps a file opened with its file button in
//! `sessionStorage` (the page reloads with `?open=NAME`: winit's event loop starts once a page)
//! and hands it over as `window.rafsimOpened`, then starts this module's `start`. Each frame the
//! window calls the hook `window.rafsim._frame(state)` (index.html: `rafsim.pose()`,
//! `rafsim.state`, `rafsim.report()`, `rafsim.export(what)`, the frame count and the time to
//! the first frame), and the exports hand their files to `rafsim.download`. The URL's reading
//! ([`options`]) and an opened file's kind ([`opened_path`]) are plain and tested natively; the
//! rest is the browser's (wasm32 only).

use std::path::PathBuf;

#[cfg(target_arch = "wasm32")]
use wasm_bindgen::JsCast;

#[cfg(target_arch = "wasm32")]
use super::PlayError;
use super::PlayOptions;
use super::controls::ViewMode;
#[cfg(target_arch = "wasm32")]
use crate::{level::LoadedLevel, ml::MlError, ml::model::Model};

/// What the page's URL asks for.
#[derive(Debug, Default)]
pub struct PageOptions {
    pub play: PlayOptions,
    /// `report=1`: play the scenario to its end headless, as fast as the page can, and write
    /// its JSON report into `<pre id="report">` (what `rafsim match` writes).
    pub report: bool,
    /// `bench=match&secs=S`: `rafsim bench match`'s table for the scenario, measured in the
    /// page, into `<pre id="report">`.
    pub bench: Option<f64>,
    /// `open=NAME`: play the file the user opened in the page (`window.rafsimOpened`).
    pub open: Option<String>,
}

/// The page's query (`?scenario=round3_analytic&autopilot=1&seed=7`) as play options: a
/// shipped scenario by name (free play on the official field without one), the round, the
/// seed, the autopilot, the localizer it steers on, the view and the speed; or `report=1`.
pub fn options(query: &str) -> Result<PageOptions, String> {
    let mut report = false;
    let (mut bench, mut secs, mut open) = (false, 30.0, None);
    let mut o = PlayOptions {
        speed: 1.0,
        width: 1280,
        height: 800,
        ..PlayOptions::default()
    };
    for pair in query.trim_start_matches('?').split('&') {
        if pair.is_empty() {
            continue;
        }
        let (k, v) = pair.split_once('=').unwrap_or((pair, ""));
        let bad = |what: &str| format!("?{k}={v}: {what}");
        match k {
            "scenario" => {
                if v.is_empty() || !v.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
                    return Err(bad("a shipped scenario's name, e.g. round1_analytic"));
                }
                let path = PathBuf::from(format!("levels/scenarios/{v}.ron"));
                if crate::io::files::embedded(&path).is_none() {
                    return Err(bad(&format!(
                        "no such scenario; the page has {}",
                        shipped()
                    )));
                }
                o.scenario = Some(path);
            }
            "round" => o.round = Some(v.parse().map_err(|_| bad("1, 2 or 3"))?),
            "seed" => o.seed = Some(v.parse().map_err(|_| bad("a whole number"))?),
            "autopilot" => o.autopilot = matches!(v, "1" | "true" | ""),
            "report" => report = matches!(v, "1" | "true" | ""),
            "bench" if v == "match" => bench = true,
            "bench" => return Err(bad("match (rafsim bench match, in the page)")),
            "secs" => {
                secs = v
                    .parse()
                    .ok()
                    .filter(|s: &f64| *s > 0.0 && *s <= 600.0)
                    .ok_or_else(|| bad("simulated seconds in (0, 600]"))?;
            }
            "open" => {
                file_name(v).map_err(|e| bad(&e))?;
                open = Some(v.to_owned());
            }
            "localizer" => o.localizer = Some(v.to_owned()),
            "speed" => {
                let s: f64 = v.parse().map_err(|_| bad("a number"))?;
                if !super::controls::SPEEDS.contains(&s) {
                    return Err(bad("one of 0.25, 0.5, 1, 2, 4, 8"));
                }
                o.speed = s;
            }
            "view" => {
                o.view = ViewMode::ALL
                    .into_iter()
                    .find(|m| m.key() == v)
                    .ok_or_else(|| bad("one of orbit, top-down, follow, eye"))?;
            }
            _ => {
                return Err(format!(
                    "?{k}: not a setting of the page (scenario, open, round, seed, autopilot, \
                     localizer, speed, view, report, bench, secs)"
                ));
            }
        }
    }
    if open.is_some() && o.scenario.is_some() {
        return Err("?open= and ?scenario= both say what to play: keep one".into());
    }
    if (report || bench) && o.scenario.is_none() && open.is_none() {
        return Err(format!(
            "?{} plays a scenario: add ?scenario=NAME",
            if report { "report=1" } else { "bench=match" }
        ));
    }
    if report && bench {
        return Err("?report=1 and ?bench=match: one at a time".into());
    }
    Ok(PageOptions {
        play: o,
        report,
        bench: bench.then_some(secs),
        open,
    })
}

/// A file name the page can keep: letters, digits, `_`, `-`, `.`, ending `.ron`.
fn file_name(name: &str) -> Result<(), String> {
    let ok = name.len() <= 100
        && name.ends_with(".ron")
        && !name.starts_with('.')
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.'));
    if ok {
        Ok(())
    } else {
        Err("a file name ending .ron (letters, digits, _ - .)".into())
    }
}

/// Where a file opened in the page is kept, by its kind (the first word of its text, after
/// comments: `Level(...)` or a scenario): beside the shipped files of its kind, so that its
/// relative paths resolve as theirs do. `Ok(true)` for a level.
pub fn opened_path(name: &str, text: &str) -> Result<(PathBuf, bool), String> {
    file_name(name).map_err(|e| format!("{name}: {e}"))?;
    let mut rest = text;
    let first = loop {
        rest = rest.trim_start();
        if let Some(r) = rest.strip_prefix("//") {
            rest = r.split_once('\n').map_or("", |(_, r)| r);
        } else if let Some(r) = rest.strip_prefix("/*") {
            rest = r.split_once("*/").map_or("", |(_, r)| r);
        } else {
            break rest;
        }
    };
    let level = first
        .strip_prefix("Level")
        .is_some_and(|r| r.trim_start().starts_with('('));
    let dir = if level { "levels" } else { "levels/scenarios" };
    Ok((PathBuf::from(format!("{dir}/{name}")), level))
}

/// The shipped scenarios' names.
fn shipped_names() -> impl Iterator<Item = &'static str> {
    crate::io::files::EMBEDDED
        .iter()
        .filter_map(|(p, _)| p.strip_prefix("levels/scenarios/")?.strip_suffix(".ron"))
}

fn shipped() -> String {
    shipped_names().collect::<Vec<_>>().join(", ")
}

#[cfg(target_arch = "wasm32")]
/// The default ML model the page fetched (`window.rafsimModel`, the bytes of `model.bin`),
/// refused if it was made for another level's markers.
pub fn model(level: &LoadedLevel) -> Result<Model, MlError> {
    let bytes = web_sys::window()
        .and_then(|w| js_sys::Reflect::get(&w, &"rafsimModel".into()).ok())
        .and_then(|v| v.dyn_into::<js_sys::Uint8Array>().ok())
        .map(|a| a.to_vec())
        .ok_or_else(|| {
            MlError::NoModel(
                "the page has no ML model (model.bin beside index.html: web/build.sh makes it)"
                    .into(),
            )
        })?;
    let m = Model::from_bytes(&bytes, Some(level.marker_set_hash()))?;
    // Made from this level, camera, renderer, detector and recipe, or refused: a page built
    // before a change to any of them must not steer with it.
    let key = crate::model_store::key::key(level, &crate::model_store::ML2_DEFAULT);
    m.check_inputs(&key)
        .map_err(|e| MlError::NoModel(format!("model.bin: {e} (web/build.sh makes it again)")))?;
    Ok(m)
}

#[cfg(target_arch = "wasm32")]
/// Shows `message` in the page's status line (and the console).
pub fn show_error(message: &str) {
    web_sys::console::error_1(&message.into());
    if let Some(el) = web_sys::window()
        .and_then(|w| w.document())
        .and_then(|d| d.get_element_by_id("status"))
    {
        el.set_text_content(Some(message));
        let _ = el.set_attribute("class", "error");
    }
}

#[cfg(target_arch = "wasm32")]
/// The page's entry: the options from its URL (or the file the user opened), then the window
/// on its canvas, or the headless report or benchmark.
pub fn start() {
    let query = web_sys::window()
        .and_then(|w| w.location().search().ok())
        .unwrap_or_default();
    let page = options(&query);
    // The picker shows the scenario the URL opened (reading it as `options` did).
    fill_picker(
        page.as_ref()
            .ok()
            .and_then(|p| p.play.scenario.as_deref()?.file_stem()?.to_str()),
    );
    let mut page = match page {
        Ok(o) => o,
        Err(e) => return show_error(&e),
    };
    if let Some(name) = &page.open {
        match take_opened(name) {
            Ok((path, true)) => page.play.level = Some(path),
            Ok((path, false)) => page.play.scenario = Some(path),
            Err(e) => return show_error(&e),
        }
    }
    if page.report || page.bench.is_some() {
        return match headless(&page) {
            Ok(text) => show_output(&text),
            Err(e) => show_error(&e),
        };
    }
    if let Err(PlayError::Input(e) | PlayError::Failed(e)) = super::play(page.play) {
        show_error(&e);
    }
}

/// The file the page was asked to open (`?open=NAME`): `window.rafsimOpened`'s text, kept in
/// `io::files` where its kind's shipped files are; its path, and whether it is a level.
#[cfg(target_arch = "wasm32")]
fn take_opened(name: &str) -> Result<(PathBuf, bool), String> {
    let get = |o: &wasm_bindgen::JsValue, k: &str| {
        js_sys::Reflect::get(o, &k.into())
            .ok()
            .and_then(|v| v.as_string())
    };
    let opened = web_sys::window()
        .and_then(|w| js_sys::Reflect::get(&w, &"rafsimOpened".into()).ok())
        .filter(|o| get(o, "name").as_deref() == Some(name))
        .and_then(|o| get(&o, "text"))
        .ok_or_else(|| {
            format!(
                "?open={name}: this page has no file of that name opened \
                 (open one with the page's \"open a file\" button)"
            )
        })?;
    let (path, level) = opened_path(name, &opened)?;
    crate::io::files::open(&path, opened);
    Ok((path, level))
}

/// The scenario of the page's options played to its end headless (the run `rafsim match`
/// plays), as its JSON report; or `rafsim bench match`'s table for it.
#[cfg(target_arch = "wasm32")]
fn headless(page: &PageOptions) -> Result<String, String> {
    use crate::competition::{self, Options, scenario, speed};
    let opts = &page.play;
    let path = opts
        .scenario
        .clone()
        .ok_or("?report=1 and ?bench=match play a scenario")?;
    let prep = scenario::load(&path, &opts.overrides()).map_err(|e| e.to_string())?;
    let model = |prep: &scenario::Prepared| {
        let level = prep.level.clone();
        move || model(&level).map(std::sync::Arc::new)
    };
    if let Some(secs) = page.bench {
        let all = speed::every_localizer(&prep);
        let specs = competition::localizer_specs(&all, model(&all)).map_err(|e| e.to_string())?;
        return Ok(speed::match_speed(&all, &specs, secs));
    }
    let specs = competition::localizer_specs(&prep, model(&prep)).map_err(|e| e.to_string())?;
    let outcome = competition::play(&prep, &specs, &Options::default(), |_| {});
    Ok(outcome.report.to_json())
}

/// Writes the text into `<pre id="report">` (made if the page has none) and
/// `window.rafsimReport`, for scripts and `chromium --dump-dom`.
#[cfg(target_arch = "wasm32")]
fn show_output(text: &str) {
    let Some(window) = web_sys::window() else {
        return;
    };
    let _ = js_sys::Reflect::set(&window, &"rafsimReport".into(), &text.into());
    let Some(doc) = window.document() else {
        return;
    };
    let el = doc.get_element_by_id("report").or_else(|| {
        let el = doc.create_element("pre").ok()?;
        el.set_id("report");
        doc.body()?.append_child(&el).ok()?;
        Some(el)
    });
    if let Some(el) = el {
        el.set_text_content(Some(text));
    }
    if let Some(status) = doc.get_element_by_id("status") {
        status.set_text_content(Some("written below"));
    }
}

/// Fills the page's scenario picker (`<select id="scenarios">`) with the shipped scenarios,
/// `current` (the one the URL opened) selected.
#[cfg(target_arch = "wasm32")]
fn fill_picker(current: Option<&str>) {
    let Some(doc) = web_sys::window().and_then(|w| w.document()) else {
        return;
    };
    let Some(select) = doc.get_element_by_id("scenarios") else {
        return;
    };
    for name in shipped_names() {
        if let Ok(option) = doc.create_element("option") {
            let _ = option.set_attribute("value", name);
            if current == Some(name) {
                let _ = option.set_attribute("selected", "");
            }
            option.set_text_content(Some(name));
            let _ = select.append_child(&option);
        }
    }
}

/// Calls `window.rafsim[name](args...)`, the page's hook (index.html).
#[cfg(target_arch = "wasm32")]
fn call_hook(name: &str, args: &js_sys::Array) -> Result<wasm_bindgen::JsValue, String> {
    let hook = web_sys::window()
        .and_then(|w| js_sys::Reflect::get(&w, &"rafsim".into()).ok())
        .filter(|h| h.is_object())
        .ok_or("the page has no window.rafsim hook (web/index.html defines it)")?;
    let f = js_sys::Reflect::get(&hook, &name.into())
        .ok()
        .and_then(|f| f.dyn_into::<js_sys::Function>().ok())
        .ok_or_else(|| format!("the page's hook has no rafsim.{name}"))?;
    f.apply(&hook, args).map_err(|e| {
        format!(
            "rafsim.{name}: {}",
            js_sys::JSON::stringify(&e)
                .map(String::from)
                .unwrap_or_default()
        )
    })
}

/// Hands `bytes` to the browser as a download named `name` (`rafsim.download`).
#[cfg(target_arch = "wasm32")]
pub fn download(name: &str, bytes: &[u8]) -> Result<(), String> {
    let args = js_sys::Array::of2(&name.into(), &js_sys::Uint8Array::from(bytes));
    call_hook("download", &args).map(|_| ())
}

/// The page's hook, every frame (wasm32): the run's state to `window.rafsim._frame`, and what
/// the page asked for since (`rafsim.report()`, `rafsim.export(what)`).
#[cfg(target_arch = "wasm32")]
pub(super) fn plugin(app: &mut bevy::prelude::App) {
    use bevy::prelude::*;
    app.add_systems(Last, hook);
}

#[cfg(target_arch = "wasm32")]
fn hook(world: &mut bevy::prelude::World) {
    use super::panels::{Export, PanelState};
    use crate::localization::{Estimates, LocalizerId};
    let set = |o: &js_sys::Object, k: &str, v: wasm_bindgen::JsValue| {
        let _ = js_sys::Reflect::set(o, &k.into(), &v);
    };
    let pose = |p: crate::math::Pose2| {
        let o = js_sys::Object::new();
        set(&o, "x", p.x.into());
        set(&o, "y", p.y.into());
        set(&o, "theta", p.theta.into());
        wasm_bindgen::JsValue::from(o)
    };
    let state = js_sys::Object::new();
    if let Some(c) = world.get_resource::<crate::sim::Clock>() {
        set(&state, "tick", (c.tick as f64).into());
        set(&state, "time", c.time().into());
    }
    if let Some(s) = world.get_resource::<super::Session>() {
        set(&state, "scenario", s.prep.scenario.name.as_str().into());
    }
    if let Some(r) = world.get_resource::<crate::competition::referee::Referee>() {
        set(&state, "score", r.score.into());
        set(&state, "maxScore", r.max_score.into());
    }
    if let Some(r) = world.get_resource::<crate::sim::Robot>() {
        set(&state, "holding", r.holding.into());
    }
    if let Some(r) = world
        .get_resource::<crate::telemetry::Telemetry>()
        .and_then(|t| t.records.last())
    {
        set(&state, "truth", pose(r.truth));
    }
    if let Some(f) = world.get_resource::<super::FrameStats>() {
        // Where the frames' time went (--frame-stats' numbers, ms per counted frame).
        let (n, stats) = (f.counted().max(1) as f64, js_sys::Object::new());
        set(&stats, "frames", (f.counted() as f64).into());
        set(&stats, "frameMs", (1000.0 * f.frame / n).into());
        set(&stats, "simMs", (1000.0 * f.sim_wall / n).into());
        set(&stats, "simulatedMs", (1000.0 * f.simulated / n).into());
        set(&stats, "oursMs", (1000.0 * f.ours / n).into());
        set(&state, "frameStats", stats.into());
    }
    if let Some(e) = world.get_resource::<Estimates>() {
        let estimates = js_sys::Object::new();
        for n in &e.0 {
            if n.id != LocalizerId::Truth {
                let v = n
                    .estimate
                    .map_or(wasm_bindgen::JsValue::NULL, |e| pose(e.pose));
                set(&estimates, n.id.name(), v);
            }
        }
        set(&state, "estimates", estimates.into());
    }
    let Ok(wants) = call_hook("_frame", &js_sys::Array::of1(&state)) else {
        return;
    };
    let Ok(wants) = wants.dyn_into::<js_sys::Array>() else {
        return;
    };
    for want in wants.iter() {
        let want = js_sys::Array::from(&want);
        let (what, resolve) = (want.get(0).as_string().unwrap_or_default(), want.get(1));
        let Ok(resolve) = resolve.dyn_into::<js_sys::Function>() else {
            continue;
        };
        let answer: wasm_bindgen::JsValue = match what.as_str() {
            "report" => super::script::report_json(world).into(),
            w => {
                let export = match w {
                    "export:report" => Some(Export::Report),
                    "export:tum" => Some(Export::Trajectories),
                    "export:screenshot" => Some(Export::Screenshot),
                    _ => None,
                };
                if let (Some(e), Some(mut panel)) = (export, world.get_resource_mut::<PanelState>())
                {
                    panel.export = Some(e);
                    true.into()
                } else {
                    false.into()
                }
            }
        };
        let _ = resolve.call1(&wasm_bindgen::JsValue::NULL, &answer);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_url_says_what_to_open() {
        let o = options("?scenario=round3_analytic&autopilot=1&seed=7")
            .unwrap()
            .play;
        assert_eq!(
            o.scenario.as_deref(),
            Some(std::path::Path::new("levels/scenarios/round3_analytic.ron"))
        );
        assert!(o.autopilot);
        assert_eq!(o.seed, Some(7));
        let o = options("").unwrap().play;
        assert!(o.scenario.is_none() && !o.autopilot && o.speed == 1.0);
        let o = options("?round=2&speed=4&view=top-down&localizer=odometry")
            .unwrap()
            .play;
        assert_eq!((o.round, o.speed), (Some(2), 4.0));
        assert_eq!(o.localizer.as_deref(), Some("odometry"));
    }

    #[test]
    fn a_bad_url_says_which_part_and_what_fits() {
        let e = options("?scenario=round9").unwrap_err();
        assert!(
            e.contains("?scenario=round9") && e.contains("round1_analytic"),
            "{e}"
        );
        let e = options("?scenario=../../etc/passwd").unwrap_err();
        assert!(e.contains("a shipped scenario's name"), "{e}");
        assert!(options("?seed=x").unwrap_err().contains("?seed=x"));
        assert!(options("?speed=3").unwrap_err().contains("0.25"));
        assert!(options("?colour=red").unwrap_err().contains("?colour"));
        assert!(options("?report=1").unwrap_err().contains("?scenario=NAME"));
        let p = options("?scenario=round1_analytic&report=1").unwrap();
        assert!(p.report && p.play.scenario.is_some());
        assert!(
            options("?bench=match")
                .unwrap_err()
                .contains("?bench=match plays")
        );
        assert!(
            options("?bench=render")
                .unwrap_err()
                .contains("?bench=render")
        );
        assert!(
            options("?scenario=round1_truth&secs=0")
                .unwrap_err()
                .contains("(0, 600]")
        );
        assert!(
            options("?scenario=round1_truth&bench=match&report=1")
                .unwrap_err()
                .contains("one at a time")
        );
        let p = options("?scenario=round3_truth&bench=match&secs=5").unwrap();
        assert_eq!((p.bench, p.report), (Some(5.0), false));
        assert_eq!(
            options("?scenario=round3_truth&bench=match").unwrap().bench,
            Some(30.0)
        );
        assert!(options("?open=../x.ron").unwrap_err().contains("file name"));
        assert!(options("?open=x.txt").unwrap_err().contains("ending .ron"));
        assert!(
            options("?open=x.ron&scenario=round1_truth")
                .unwrap_err()
                .contains("keep one")
        );
        let p = options("?open=my_round-2.ron&report=1").unwrap();
        assert_eq!(p.open.as_deref(), Some("my_round-2.ron"));
    }

    /// A file opened in the page goes where its kind's shipped files are (so that its relative
    /// paths resolve as theirs do), a level by its first word after any comments.
    #[test]
    fn an_opened_file_is_kept_by_its_kind() {
        let level =
            crate::io::files::embedded(std::path::Path::new("levels/robotatfactory4.ron")).unwrap();
        let (path, is_level) = opened_path("mine.ron", level).unwrap();
        assert!(
            is_level,
            "the official level starts with comments, then Level("
        );
        assert_eq!(path, PathBuf::from("levels/mine.ron"));
        let scenario = crate::io::files::embedded(std::path::Path::new(
            "levels/scenarios/round1_analytic.ron",
        ))
        .unwrap();
        let (path, is_level) = opened_path("mine.ron", scenario).unwrap();
        assert!(!is_level);
        assert_eq!(path, PathBuf::from("levels/scenarios/mine.ron"));
        assert!(opened_path("a.ron", "/* Level( */ Level (").unwrap().1);
        assert!(!opened_path("a.ron", "// Level(\nScenario(").unwrap().1);
        assert!(!opened_path("a.ron", "LevelX(").unwrap().1);
        assert!(
            opened_path("../a.ron", "Level(")
                .unwrap_err()
                .contains("../a.ron")
        );
    }
}
