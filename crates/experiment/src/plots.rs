//! SVG plots of the experiment (plotters' SVG backend; text is written as SVG `<text>`, so no
//! font files are needed).

use plotters::prelude::*;

use sim_robot::force::Phase;

use crate::ExperimentReport;

/// How a series is drawn.
#[derive(Debug, Clone, Copy)]
pub enum Style {
    /// A line.
    Line,
    /// Small circles.
    Points,
}

/// One series: a legend name, its points (x, y) and its style.
#[derive(Debug)]
pub struct Series<'a> {
    /// Legend.
    pub name: &'a str,
    /// Points.
    pub points: Vec<(f64, f64)>,
    /// Style.
    pub style: Style,
}

fn bounds(series: &[Series<'_>]) -> ((f64, f64), (f64, f64)) {
    let mut x = (f64::INFINITY, f64::NEG_INFINITY);
    let mut y = (f64::INFINITY, f64::NEG_INFINITY);
    for s in series {
        for &(a, b) in &s.points {
            if a.is_finite() && b.is_finite() {
                x = (x.0.min(a), x.1.max(a));
                y = (y.0.min(b), y.1.max(b));
            }
        }
    }
    if !x.0.is_finite() {
        x = (0.0, 1.0);
        y = (0.0, 1.0);
    }
    let pad = |r: (f64, f64)| {
        let d = (r.1 - r.0).abs().max(1e-9) * 0.05;
        (r.0 - d, r.1 + d)
    };
    (pad(x), pad(y))
}

/// A line chart as an SVG document.
pub fn line_chart(title: &str, x_label: &str, y_label: &str, series: &[Series<'_>]) -> String {
    let mut svg = String::new();
    let ((x0, x1), (y0, y1)) = bounds(series);
    let colors = [BLUE, RED, GREEN, MAGENTA, BLACK];
    // Drawing into a String cannot fail for I/O reasons; a failure leaves a partial SVG that
    // the caller still writes whole.
    let _ = (|| -> Result<(), Box<dyn std::error::Error + '_>> {
        let root = SVGBackend::with_string(&mut svg, (900, 500)).into_drawing_area();
        root.fill(&WHITE)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 20))
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(70)
            .build_cartesian_2d(x0..x1, y0..y1)?;
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc(y_label)
            .draw()?;
        for (i, s) in series.iter().enumerate() {
            let color = colors[i % colors.len()];
            match s.style {
                Style::Line => {
                    chart
                        .draw_series(LineSeries::new(
                            s.points.iter().copied(),
                            color.stroke_width(2),
                        ))?
                        .label(s.name)
                        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color));
                }
                Style::Points => {
                    chart
                        .draw_series(s.points.iter().map(|&p| Circle::new(p, 2, color.filled())))?
                        .label(s.name)
                        .legend(move |(x, y)| Circle::new((x + 10, y), 3, color.filled()));
                }
            }
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()?;
        root.present()?;
        Ok(())
    })();
    svg
}

/// Every experiment plot as (file name, SVG).
pub fn experiment_plots(r: &ExperimentReport) -> Vec<(&'static str, String)> {
    let mut out = Vec::new();
    let pc = &r.plan_compensated;
    let xs = &pc.cad[&plan::Axis::X];
    let comp = |i: usize| -> Vec<(f64, f64)> {
        xs.iter()
            .zip(&pc.analyses)
            .map(|(x, a)| (*x, a.compensation.0.to_array()[i]))
            .collect()
    };
    out.push((
        "fig05-compensation-mm.svg",
        line_chart(
            "Compensation along the path (paper Fig. 5)",
            "x (mm)",
            "compensation (mm)",
            &[
                Series {
                    name: "dY",
                    points: comp(1),
                    style: Style::Line,
                },
                Series {
                    name: "dZ",
                    points: comp(2),
                    style: Style::Line,
                },
            ],
        ),
    ));
    out.push((
        "fig05-compensation-deg.svg",
        line_chart(
            "Compensation along the path, angles",
            "x (mm)",
            "compensation (deg)",
            &[
                Series {
                    name: "dB",
                    points: comp(4),
                    style: Style::Line,
                },
                Series {
                    name: "dC",
                    points: comp(5),
                    style: Style::Line,
                },
            ],
        ),
    ));
    let eval = plan::PlanEvaluator::new(&pc.plan);
    for (name, axis, title, unit) in [
        (
            "fig06-path-z.svg",
            plan::Axis::Z,
            "Tool path in z (paper Fig. 6)",
            "z (mm)",
        ),
        (
            "fig07-path-y.svg",
            plan::Axis::Y,
            "Tool path in y (paper Fig. 7)",
            "y (mm)",
        ),
        (
            "fig08-path-b.svg",
            plan::Axis::B,
            "Tool path in B (paper Fig. 8)",
            "B (deg)",
        ),
    ] {
        let (Some(planned), Some(cad)) = (pc.planned.get(&axis), pc.cad.get(&axis)) else {
            continue;
        };
        let fitted: Vec<(f64, f64)> = (0..=400)
            .map(|k| {
                let u = k as f64 / 400.0;
                let x = xs[0] + u * (xs[xs.len() - 1] - xs[0]);
                (x, eval.planned_at_u(axis, u).unwrap_or(f64::NAN))
            })
            .collect();
        out.push((
            name,
            line_chart(
                title,
                "x (mm)",
                unit,
                &[
                    Series {
                        name: "CAD",
                        points: xs.iter().copied().zip(cad.iter().copied()).collect(),
                        style: Style::Points,
                    },
                    Series {
                        name: "planned (CAD + compensation)",
                        points: xs.iter().copied().zip(planned.iter().copied()).collect(),
                        style: Style::Points,
                    },
                    Series {
                        name: "Bézier fit",
                        points: fitted,
                        style: Style::Line,
                    },
                ],
            ),
        ));
    }
    let weld = |run: &crate::ClosedLoopRun, f: fn(&sim_robot::CycleRecord) -> (f64, f64)| {
        run.records
            .iter()
            .filter(|r| r.phase == Phase::Weld)
            .step_by(5)
            .map(f)
            .collect::<Vec<_>>()
    };
    out.push((
        "fig11-lateral-deviation.svg",
        line_chart(
            "Lateral deviation of the tool (paper Fig. 11)",
            "x (mm)",
            "lateral deviation (mm)",
            &[
                Series {
                    name: "compensated",
                    points: weld(&r.compensated, |c| (c.true_x_mm, c.lateral_mm)),
                    style: Style::Line,
                },
                Series {
                    name: "uncompensated",
                    points: weld(&r.uncompensated, |c| (c.true_x_mm, c.lateral_mm)),
                    style: Style::Line,
                },
            ],
        ),
    ));
    let all = |run: &crate::ClosedLoopRun| {
        run.records
            .iter()
            .step_by(5)
            .map(|c| (c.time_s, c.force_n))
            .collect::<Vec<_>>()
    };
    out.push((
        "fig12-13-axial-force.svg",
        line_chart(
            "Axial force Fz (paper Figs 12-13)",
            "time (s)",
            "Fz (N)",
            &[
                Series {
                    name: "compensated",
                    points: all(&r.compensated),
                    style: Style::Line,
                },
                Series {
                    name: "uncompensated",
                    points: all(&r.uncompensated),
                    style: Style::Line,
                },
            ],
        ),
    ));
    out
}
