//! The window in the browser (wasm32): what the page says to open (its URL), the default ML
//! model the page fetched before starting, and where errors go (the page, not a terminal).
//!
//! `web/index.html` fetches `model.bin` (trained natively by `web/build.sh`: the model file
//! crosses over, never the training, whose random streams differ between 32- and 64-bit
//! targets) into `window.rafsimModel`, then starts this module's `start`. The URL's reading
//! ([`options`]) is plain and tested natively; the rest is the browser's (wasm32 only).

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
}

/// The page's query (`?scenario=round3_analytic&autopilot=1&seed=7`) as play options: a
/// shipped scenario by name (free play on the official field without one), the round, the
/// seed, the autopilot, the localizer it steers on, the view and the speed; or `report=1`.
pub fn options(query: &str) -> Result<PageOptions, String> {
    let mut report = false;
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
                    "?{k}: not a setting of the page (scenario, round, seed, autopilot, \
                     localizer, speed, view, report)"
                ));
            }
        }
    }
    if report && o.scenario.is_none() {
        return Err("?report=1 plays a scenario: add ?scenario=NAME".into());
    }
    Ok(PageOptions { play: o, report })
}

/// The shipped scenarios' names.
fn shipped() -> String {
    crate::io::files::EMBEDDED
        .iter()
        .filter_map(|(p, _)| p.strip_prefix("levels/scenarios/")?.strip_suffix(".ron"))
        .collect::<Vec<_>>()
        .join(", ")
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
    Model::from_bytes(&bytes, Some(level.marker_set_hash()))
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
/// The page's entry: the options from its URL, then the window on its canvas.
pub fn start() {
    let query = web_sys::window()
        .and_then(|w| w.location().search().ok())
        .unwrap_or_default();
    let page = match options(&query) {
        Ok(o) => o,
        Err(e) => return show_error(&e),
    };
    if page.report {
        return match report(&page.play) {
            Ok(json) => show_report(&json),
            Err(e) => show_error(&e),
        };
    }
    if let Err(PlayError::Input(e) | PlayError::Failed(e)) = super::play(page.play) {
        show_error(&e);
    }
}

/// The scenario of `opts` played to its end headless (the run `rafsim match` plays), as its
/// JSON report.
#[cfg(target_arch = "wasm32")]
fn report(opts: &PlayOptions) -> Result<String, String> {
    use crate::competition::{self, Options, scenario};
    let path = opts.scenario.clone().ok_or("no scenario")?;
    let overrides = opts.overrides();
    let prep = scenario::load(&path, &overrides).map_err(|e| e.to_string())?;
    let specs = competition::localizer_specs(&prep, || model(&prep.level).map(std::sync::Arc::new))
        .map_err(|e| e.to_string())?;
    let outcome = competition::play(&prep, &specs, &Options::default(), |_| {});
    Ok(outcome.report.to_json())
}

/// Writes the report into `<pre id="report">` (made if the page has none) and
/// `window.rafsimReport`, for scripts and `chromium --dump-dom`.
#[cfg(target_arch = "wasm32")]
fn show_report(json: &str) {
    let Some(window) = web_sys::window() else {
        return;
    };
    let _ = js_sys::Reflect::set(&window, &"rafsimReport".into(), &json.into());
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
        el.set_text_content(Some(json));
    }
    if let Some(status) = doc.get_element_by_id("status") {
        status.set_text_content(Some("report written"));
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
    }
}
