//! The report's figures (PNG): where the analytic per-marker pose and the RF fail on dataset D —
//! position error against the camera's distance and viewing angle to the marker (the IPPE flips),
//! and the mean error over the field. Drawn with plotters into an RGB buffer, encoded by `image`;
//! text in the Ubuntu font egui ships, so no system fonts are needed.

use plotters::prelude::*;

use crate::lab::plot::{err, field_axes, legend, png};

/// One floor-marker view of D: where the robot truly was, how the camera saw the marker, and the
/// position errors (m) of the analytic pose as detected, with flips resolved, and of the RF.
#[derive(Debug, Clone, Copy)]
pub(super) struct View {
    pub x: f64,
    pub y: f64,
    pub distance: f64,
    /// Angle between the marker's normal and the ray to the camera (deg).
    pub view_deg: f64,
    pub raw: f64,
    /// `None`: dropped as implausible.
    pub resolved: Option<f64>,
    pub rf: f64,
}

/// Position error against distance and against viewing angle, as detected and flips resolved.
pub(super) fn flips(views: &[View]) -> Result<Vec<u8>, String> {
    png(1400, 560, |root| {
        let panels = root.split_evenly((1, 2));
        for (k, area) in panels.iter().enumerate() {
            let (label, lo, hi) = if k == 0 {
                ("distance camera-marker [m]", 0.0, 1.0)
            } else {
                ("viewing angle from the marker's normal [deg]", 0.0, 90.0)
            };
            let along = |v: &View| if k == 0 { v.distance } else { v.view_deg };
            let mut chart = ChartBuilder::on(area)
                .caption(
                    if k == 0 {
                        "Analytic pose per floor marker on D: error against distance"
                    } else {
                        "... and against viewing angle"
                    },
                    ("sans-serif", 20),
                )
                .margin(12)
                .x_label_area_size(40)
                .y_label_area_size(60)
                .build_cartesian_2d(lo..hi, (0.0005f64..3.0).log_scale())
                .map_err(err)?;
            chart
                .configure_mesh()
                .x_desc(label)
                .y_desc("robot position error [m]")
                .draw()
                .map_err(err)?;
            let clamp = |e: f64| e.clamp(0.0006, 2.9);
            chart
                .draw_series(
                    views
                        .iter()
                        .map(|v| Circle::new((along(v), clamp(v.raw)), 3, RED.mix(0.6).filled())),
                )
                .map_err(err)?
                .label("as detected (the paper's protocol)")
                .legend(|(x, y)| Circle::new((x, y), 4, RED.filled()));
            chart
                .draw_series(views.iter().filter_map(|v| {
                    v.resolved
                        .map(|e| Circle::new((along(v), clamp(e)), 2, BLUE.mix(0.7).filled()))
                }))
                .map_err(err)?
                .label("IPPE flips resolved by the camera's mount")
                .legend(|(x, y)| Circle::new((x, y), 4, BLUE.filled()));
            legend(&mut chart, SeriesLabelPosition::UpperLeft)?;
        }
        Ok(())
    })
}

/// One panel of a field map: its title and (true x, true y, position error m) samples.
pub(super) type FieldMap = (String, Vec<(f64, f64, f64)>);

/// Table 4's panels from its views: the analytic pose as detected, with flips resolved, and
/// the RF on approach 2.
pub(super) fn view_maps(views: &[View]) -> Vec<FieldMap> {
    let pick = |f: fn(&View) -> Option<f64>| -> Vec<(f64, f64, f64)> {
        views
            .iter()
            .filter_map(|v| f(v).map(|e| (v.x, v.y, e)))
            .collect()
    };
    vec![
        ("analytic, as detected".into(), pick(|v| Some(v.raw))),
        ("analytic, flips resolved".into(), pick(|v| v.resolved)),
        ("RF approach 2 (trained on C)".into(), pick(|v| Some(v.rf))),
    ]
}

/// Mean position error per 10 cm cell of the field (by the robot's true position), one panel
/// per map; `what` says under the key what was averaged.
pub(super) fn field(maps: &[FieldMap], size: (f64, f64), what: &str) -> Result<Vec<u8>, String> {
    let (w, h) = size;
    let cell = 0.1;
    let (nx, ny) = ((w / cell).ceil() as usize, (h / cell).ceil() as usize);
    // Colour: mean error on a log scale, 3 mm (pale) to 300 mm (dark red).
    let colour = |e: f64| {
        let t = ((e.max(0.003).log10() + 2.5) / 2.0).clamp(0.0, 1.0);
        RGBColor(255, (235.0 * (1.0 - t)) as u8, (200.0 * (1.0 - t)) as u8)
    };
    // Room below for the caption and the colour key side by side.
    let width = (500 * maps.len() as u32).max(1150);
    png(width, 520, |root| {
        let (top, bottom) = root.split_vertically(460);
        let panels = top.split_evenly((1, maps.len().max(1)));
        for (area, (title, samples)) in panels.iter().zip(maps) {
            let mut sum = vec![(0.0, 0usize); nx * ny];
            for &(x, y, e) in samples {
                let (cx, cy) = (
                    ((x + w / 2.0) / cell) as usize,
                    ((y + h / 2.0) / cell) as usize,
                );
                if cx < nx && cy < ny {
                    sum[cy * nx + cx].0 += e;
                    sum[cy * nx + cx].1 += 1;
                }
            }
            let mut chart = ChartBuilder::on(area)
                .caption(title.as_str(), ("sans-serif", 20))
                .margin(10)
                .x_label_area_size(30)
                .y_label_area_size(40)
                .build_cartesian_2d(-w / 2.0..w / 2.0, -h / 2.0..h / 2.0)
                .map_err(err)?;
            field_axes(&mut chart)?;
            chart
                .draw_series(
                    sum.iter()
                        .enumerate()
                        .filter(|(_, s)| s.1 > 0)
                        .map(|(i, s)| {
                            let (cx, cy) = ((i % nx) as f64, (i / nx) as f64);
                            let x0 = -w / 2.0 + cx * cell;
                            let y0 = -h / 2.0 + cy * cell;
                            Rectangle::new(
                                [(x0, y0), (x0 + cell, y0 + cell)],
                                colour(s.0 / s.1 as f64).filled(),
                            )
                        }),
                )
                .map_err(err)?;
        }
        // The colour key.
        let keys = [0.003, 0.01, 0.03, 0.1, 0.3];
        for (k, e) in keys.iter().enumerate() {
            let x = 20 + 130 * k as i32;
            bottom
                .draw(&Rectangle::new(
                    [(x, 30), (x + 30, 52)],
                    colour(*e).filled(),
                ))
                .map_err(err)?;
            bottom
                .draw(&Text::new(
                    format!("{:.0} mm", e * 1e3),
                    (x + 36, 33),
                    ("sans-serif", 16),
                ))
                .map_err(err)?;
        }
        bottom
            .draw(&Text::new(
                format!("mean position error per 10 cm cell, {what} (blank: none)"),
                (20, 4),
                ("sans-serif", 16),
            ))
            .map_err(err)?;
        Ok(())
    })
}

/// (step m, MAE x m, MAE y m, MAE θ deg) at each grid step.
type StepRow = (f64, f64, f64, f64);
/// A curve of [`grid_step`]: its label, points, colour and which MAE (1 x, 2 y, 3 θ).
type Series<'a> = (&'a str, &'a [StepRow], RGBColor, usize);

/// Table 3 as a figure (the paper's Figure 12's question): the RF's MAE against the grid step,
/// ours beside the paper's. `ours` and `paper`: (step m, MAE x m, MAE y m, MAE θ deg).
pub(super) fn grid_step(
    ours: &[(f64, f64, f64, f64)],
    paper: &[(f64, f64, f64, f64)],
) -> Result<Vec<u8>, String> {
    let steps = ours.iter().chain(paper).map(|p| p.0 * 1e3);
    let lo = steps.clone().fold(f64::INFINITY, f64::min) / 1.5;
    let hi = steps.fold(0.0, f64::max) * 1.5;
    png(1400, 560, |root| {
        let panels = root.split_evenly((1, 2));
        for (k, area) in panels.iter().enumerate() {
            let (title, unit, range) = if k == 0 {
                (
                    "RF approach 1 on B: position MAE against grid step",
                    "MAE [mm]",
                    0.1f64..200.0,
                )
            } else {
                ("... and heading MAE", "MAE θ [deg]", 0.001f64..20.0)
            };
            let mut chart = ChartBuilder::on(area)
                .caption(title, ("sans-serif", 20))
                .margin(12)
                .x_label_area_size(40)
                .y_label_area_size(60)
                .build_cartesian_2d((lo..hi).log_scale(), range.log_scale())
                .map_err(err)?;
            chart
                .configure_mesh()
                .x_labels(12)
                .x_label_formatter(&|v| format!("{v:.0}"))
                .x_desc("grid step [mm]")
                .y_desc(unit)
                .draw()
                .map_err(err)?;
            let series: Vec<Series> = if k == 0 {
                // The paper's x and y MAE are equal at every step of its Table 3.
                vec![
                    ("x, rafsim", ours, RGBColor(31, 119, 180), 1),
                    ("y, rafsim", ours, RGBColor(44, 160, 44), 2),
                    (
                        "x and y (equal), the paper",
                        paper,
                        RGBColor(100, 100, 100),
                        1,
                    ),
                ]
            } else {
                vec![
                    ("θ, rafsim", ours, RGBColor(214, 39, 40), 3),
                    ("θ, the paper", paper, RGBColor(214, 39, 40), 3),
                ]
            };
            for (name, pts, c, col) in series {
                let scale = if col == 3 { 1.0 } else { 1e3 };
                let xy: Vec<(f64, f64)> = pts
                    .iter()
                    .map(|p| (p.0 * 1e3, [p.1, p.2, p.3][col - 1] * scale))
                    .collect();
                let theirs = name.ends_with("paper");
                let style = if theirs {
                    c.mix(0.5).stroke_width(2)
                } else {
                    c.stroke_width(3)
                };
                chart
                    .draw_series(LineSeries::new(xy.clone(), style))
                    .map_err(err)?
                    .label(name)
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], style));
                if theirs {
                    chart
                        .draw_series(xy.iter().map(|&p| Cross::new(p, 5, c.stroke_width(2))))
                        .map_err(err)?;
                } else {
                    chart
                        .draw_series(xy.iter().map(|&p| Circle::new(p, 4, c.filled())))
                        .map_err(err)?;
                }
            }
            legend(&mut chart, SeriesLabelPosition::LowerRight)?;
        }
        Ok(())
    })
}
