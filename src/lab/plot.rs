//! Figures as PNG bytes: drawn with plotters into an RGB buffer, encoded by `image`, text in the
//! Ubuntu font egui ships (so no system fonts are needed). The paper's figures
//! (`paper::figures`) and a run's trajectories ([`trajectories`], `rafsim drive --plot`).

use plotters::prelude::*;

use crate::level::Level;
use crate::localization::{LocalizerId, position_error};
use crate::telemetry::EstimateLog;

fn font() {
    // Registering twice is harmless (the later one wins); only the bytes' parse can fail.
    let _ = plotters::style::register_font(
        "sans-serif",
        FontStyle::Normal,
        epaint_default_fonts::UBUNTU_LIGHT,
    );
}

/// Draws into a `w` × `h` RGB image and encodes it as PNG.
pub(crate) fn png(
    w: u32,
    h: u32,
    draw: impl FnOnce(DrawingArea<BitMapBackend, plotters::coord::Shift>) -> Result<(), String>,
) -> Result<Vec<u8>, String> {
    font();
    let mut buf = vec![255u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        draw(root.clone())?;
        root.present().map_err(|e| e.to_string())?;
    }
    let img = image::RgbImage::from_raw(w, h, buf).ok_or("figure buffer size")?;
    let mut out = std::io::Cursor::new(Vec::new());
    img.write_to(&mut out, image::ImageFormat::Png)
        .map_err(|e| e.to_string())?;
    Ok(out.into_inner())
}

pub(crate) fn err<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

/// The series' labels, boxed, at `at`: every figure's legend.
pub(crate) fn legend<'a, CT: plotters::coord::CoordTranslate>(
    chart: &mut ChartContext<'a, BitMapBackend<'a>, CT>,
    at: SeriesLabelPosition,
) -> Result<(), String> {
    chart
        .configure_series_labels()
        .position(at)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 15))
        .draw()
        .map_err(err)
}

/// A localizer's colour in the figures (the window's roster uses its own).
fn colour_of(id: LocalizerId, k: usize) -> RGBColor {
    match id {
        LocalizerId::Truth => BLACK,
        LocalizerId::Odometry => RGBColor(150, 150, 150),
        LocalizerId::AnalyticEkf => RGBColor(31, 119, 180),
        LocalizerId::Ml2 => RGBColor(255, 127, 14),
        LocalizerId::Ml2Ekf => RGBColor(44, 160, 44),
        LocalizerId::Ml1 => {
            let (r, g, b) = Palette99::pick(k).to_rgba().rgb();
            RGBColor(r, g, b)
        }
    }
}

/// Whether a localizer is drawn as dots (an estimate per frame, unfiltered) or a line.
fn dotted(id: LocalizerId) -> bool {
    matches!(id, LocalizerId::Ml2 | LocalizerId::Ml1)
}

/// Every localizer's path over the field (the level's sheet, its solids and floor markers) and
/// its position error against time, from a run's [`EstimateLog`] (which must hold `truth`).
pub fn trajectories(level: &Level, log: &EstimateLog, title: &str) -> Result<Vec<u8>, String> {
    let t = log
        .names
        .iter()
        .position(|n| *n == LocalizerId::Truth)
        .ok_or("the run logged no truth")?;
    let (w, h) = level.floor.size;
    let end = log.records.last().map_or(1.0, |r| r.time).max(1e-3);
    png(1700, 720, |root| {
        let root = root.titled(title, ("sans-serif", 22)).map_err(err)?;
        // The field's panel about as wide as the sheet's aspect needs at this height.
        let (left, right) = root.split_horizontally(960);
        let mut field = ChartBuilder::on(&left)
            .caption("paths over the field", ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(34)
            .y_label_area_size(50)
            .build_cartesian_2d(-w / 2.0..w / 2.0, -h / 2.0..h / 2.0)
            .map_err(err)?;
        field_axes(&mut field)?;
        draw_field(&mut field, level)?;
        let mut errors = ChartBuilder::on(&right)
            .caption(
                "position error against time (log scale)",
                ("sans-serif", 18),
            )
            .margin(12)
            .x_label_area_size(34)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..end, (0.0003f64..1.0).log_scale())
            .map_err(err)?;
        errors
            .configure_mesh()
            .x_desc("t [s]")
            .y_desc("position error [m]")
            .draw()
            .map_err(err)?;
        // The truth last, on top.
        let mut order: Vec<usize> = (0..log.names.len()).filter(|&k| k != t).collect();
        order.push(t);
        for k in order {
            let name = log.names[k];
            let c = colour_of(name, k);
            let (path, errs, label) = series_of(log, k, t);
            if dotted(name) {
                field
                    .draw_series(
                        path.iter()
                            .step_by(3)
                            .map(|&p| Circle::new(p, 2, c.filled())),
                    )
                    .map_err(err)?
                    .label(label)
                    .legend(move |(x, y)| Circle::new((x + 8, y), 4, c.filled()));
            } else {
                let width = if k == t { 1 } else { 2 };
                field
                    .draw_series(LineSeries::new(path, c.stroke_width(width)))
                    .map_err(err)?
                    .label(label)
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 16, y)], c.stroke_width(3))
                    });
            }
            if k != t {
                let series: Vec<(f64, f64)> = errs
                    .iter()
                    .map(|&(time, e)| (time, e.clamp(0.00031, 0.99)))
                    .collect();
                if dotted(name) {
                    errors
                        .draw_series(
                            series
                                .iter()
                                .step_by(3)
                                .map(|&p| Circle::new(p, 2, c.filled())),
                        )
                        .map_err(err)?;
                } else {
                    errors
                        .draw_series(LineSeries::new(series, c.stroke_width(2)))
                        .map_err(err)?;
                }
            }
        }
        legend(&mut field, SeriesLabelPosition::UpperRight)?;
        Ok(())
    })
}

/// The axes of a chart of the field seen from above: x and y in metres, no grid.
pub(crate) fn field_axes(chart: &mut Chart<'_>) -> Result<(), String> {
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("x [m]")
        .y_desc("y [m]")
        .draw()
        .map_err(err)
}

/// A chart of f64 against f64, as the field's and the error plots are.
pub(crate) type Chart<'a> = ChartContext<
    'a,
    BitMapBackend<'a>,
    plotters::coord::cartesian::Cartesian2d<
        plotters::coord::types::RangedCoordf64,
        plotters::coord::types::RangedCoordf64,
    >,
>;

/// The field under the paths: its solids and floor markers.
fn draw_field(field: &mut Chart<'_>, level: &Level) -> Result<(), String> {
    field
        .draw_series(level.solids.iter().map(|s| {
            Rectangle::new(
                [(s.min.0, s.min.1), (s.max.0, s.max.1)],
                RGBColor(225, 225, 225).filled(),
            )
        }))
        .map_err(err)?;
    field
        .draw_series(level.floor_markers.iter().map(|m| {
            let r = m.size / 2.0;
            Rectangle::new(
                [
                    (m.centre.0 - r, m.centre.1 - r),
                    (m.centre.0 + r, m.centre.1 + r),
                ],
                RGBColor(90, 90, 90).filled(),
            )
        }))
        .map_err(err)?;
    Ok(())
}

/// A localizer's path, errors against time and label.
type Series = (Vec<(f64, f64)>, Vec<(f64, f64)>, String);

/// Localizer `k`'s path, its position error against the truth (log `t`) at every tick where
/// both have an estimate, and its legend label (with the mean error).
fn series_of(log: &EstimateLog, k: usize, t: usize) -> Series {
    let name = log.names[k];
    let path: Vec<(f64, f64)> = log
        .records
        .iter()
        .filter_map(|r| r.estimates[k].map(|e| (e.pose.x, e.pose.y)))
        .collect();
    // (t, position error) at every tick where both it and the truth have an estimate.
    let errs: Vec<(f64, f64)> = log
        .records
        .iter()
        .filter_map(|r| {
            let e = position_error(&r.estimates[k]?.pose, &r.estimates[t]?.pose);
            Some((r.time, e))
        })
        .collect();
    let label = if k == t {
        name.to_string()
    } else {
        let mean = errs.iter().map(|p| p.1).sum::<f64>() / errs.len().max(1) as f64;
        format!("{name}: mean {:.1} mm", mean * 1e3)
    };
    (path, errs, label)
}
