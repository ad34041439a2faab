use super::prims::ellipse_axes;
use super::*;

#[test]
fn ellipse_axes_of_a_rotated_covariance() {
    // σ = (2, 1) rotated by 30°.
    let t = 30f64.to_radians();
    let (s, c) = t.sin_cos();
    let (l1, l2) = (4.0, 1.0);
    let cov = [
        [l1 * c * c + l2 * s * s, (l1 - l2) * s * c],
        [(l1 - l2) * s * c, l1 * s * s + l2 * c * c],
    ];
    let (a, b, ang) = ellipse_axes(&cov, 1.0);
    assert!((a - 2.0).abs() < 1e-12 && (b - 1.0).abs() < 1e-12);
    assert!((ang - t).abs() < 1e-12);
}

#[test]
fn round_lengths_are_one_two_or_five_times_a_power_of_ten() {
    assert_eq!(round_length(1.0), 1.0);
    assert_eq!(round_length(1.3), 1.0);
    assert_eq!(round_length(1.6), 2.0);
    // 2 and 5 meet at √10 ≈ 3.16.
    assert_eq!(round_length(3.1), 2.0);
    assert_eq!(round_length(3.4), 5.0);
    assert_eq!(round_length(8.0), 10.0);
    assert_eq!(round_length(9.0), 10.0);
    assert_eq!(round_length(42.0), 50.0);
    assert_eq!(round_length(0.3), 0.2);
    assert_eq!(round_length(0.04), 0.05);
    let label = |m: f64| ScaleBar { metres: m, px: 0.0 }.label();
    assert_eq!(label(10.0), "10 m");
    assert_eq!(label(0.5), "0.5 m");
    assert_eq!(label(0.05), "0.05 m");
}

/// A square room 10 m × 8 m with a path inside and odometry that drifts 100 m away.
fn room_with_drifting_odometry() -> Picture {
    let mut p = Picture {
        title: "room <test> & more".into(),
        ..Picture::default()
    };
    p.push(
        Shape::Cells {
            origin: [-0.5, -0.5],
            resolution: 0.05,
            runs: vec![CellRun {
                row: 0,
                col: 0,
                len: 20,
            }],
            colour: colour::GRID,
        },
        Role::Framed,
    );
    let corners = [[0.0, 0.0], [10.0, 0.0], [10.0, 8.0], [0.0, 8.0]];
    for k in 0..4 {
        p.push(
            Shape::Line {
                a: corners[k],
                b: corners[(k + 1) % 4],
                colour: colour::MAP,
                width: stroke::MAP,
            },
            Role::Framed,
        );
    }
    p.push(
        Shape::Polyline {
            points: vec![[1.0, 1.0], [9.0, 1.0], [9.0, 7.0]],
            colour: colour::ODOMETRY,
            width: stroke::PATH,
        },
        Role::Context,
    );
    p.push(
        Shape::Polyline {
            points: vec![[1.0, 1.0], [100.0, 60.0], [120.0, -40.0]],
            colour: colour::ODOMETRY,
            width: stroke::PATH,
        },
        Role::Context,
    );
    p.push(
        Shape::Polyline {
            points: vec![[1.0, 1.0], [9.0, 1.0], [9.0, 7.5]],
            colour: colour::ESTIMATE,
            width: stroke::ESTIMATE,
        },
        Role::Framed,
    );
    p.push(
        Shape::Ellipse {
            centre: [9.0, 7.5],
            covariance: [[400.0, 0.0], [0.0, 100.0]],
            sigmas: 3.0,
            colour: colour::ELLIPSE,
        },
        Role::Framed,
    );
    p.legend = vec![
        LegendEntry::new("occupied cells", colour::GRID, Mark::Swatch),
        LegendEntry::new("map segments", colour::MAP, Mark::Line(stroke::MAP)),
        LegendEntry::new("estimated path", colour::ESTIMATE, Mark::Line(1.6)),
        LegendEntry::new("wheel odometry", colour::ODOMETRY, Mark::Line(1.2)),
        LegendEntry::new("pose 3-sigma", colour::ELLIPSE, Mark::Ring),
    ];
    p
}

#[test]
fn frame_holds_the_map_and_path_not_the_odometry_excursion() {
    let p = room_with_drifting_odometry();
    let v = p.view();
    for (shape, role) in &p.shapes {
        if *role == Role::Framed {
            assert!(
                frame_points(shape).iter().all(|q| v.distance(*q) == 0.0),
                "{shape:?}"
            );
        }
    }
    // The grid's first cell starts at (−0.5, −0.5); the margin is 3 % of 10.5 m.
    let margin = 0.03 * 10.5;
    assert!((v.min[0] - (-0.5 - margin)).abs() < 1e-9, "{v:?}");
    assert!((v.max[0] - (10.0 + margin)).abs() < 1e-9, "{v:?}");
    assert!((v.max[1] - (8.0 + margin)).abs() < 1e-9, "{v:?}");
    assert!(v.distance([100.0, 60.0]) > 80.0);
    // The plot spans the image's width on the room alone: ~110 px/m, not ~9.
    let l = p.layout();
    assert!(l.scale > 100.0, "{}", l.scale);
    assert!((l.plot[2] - l.plot[0] - (v.max[0] - v.min[0]) * l.scale).abs() < 1e-6);
}

#[test]
fn scale_bar_is_round_and_as_long_as_its_metres() {
    let l = room_with_drifting_odometry().layout();
    // 1/5 of an 11.1 m wide plot: 2.2 m, rounded to 2 m.
    assert_eq!(l.scale_bar.metres, 2.0);
    assert_eq!(l.scale_bar.label(), "2 m");
    assert!((l.scale_bar.px - 2.0 * l.scale).abs() < 1e-9);
    let (a, _) = l.px([0.0, 0.0]);
    let (b, _) = l.px([2.0, 0.0]);
    assert!((b - a - l.scale_bar.px).abs() < 1e-9);
    let plot_w = l.plot[2] - l.plot[0];
    let share = l.scale_bar.px / plot_w;
    assert!((0.1..=0.35).contains(&share), "{share}");
}

#[test]
fn svg_has_every_legend_entry_the_scale_and_a_clipped_plot() {
    let p = room_with_drifting_odometry();
    let svg = p.to_svg();
    let texts: Vec<&str> = svg
        .lines()
        .filter(|l| l.starts_with("<text"))
        .filter_map(|l| l.split('>').nth(1))
        .filter_map(|t| t.strip_suffix("</text"))
        .collect();
    for e in &p.legend {
        assert!(texts.contains(&e.label.as_str()), "{}: {texts:?}", e.label);
    }
    assert!(texts.contains(&"2 m"), "{texts:?}");
    assert!(texts.contains(&"room &lt;test&gt; &amp; more"), "{texts:?}");
    let (plot_part, _) = svg.split_once("</g>").unwrap();
    assert!(plot_part.contains("clip-path=\"url(#plot)\""));
    // The shapes, all inside the clipped group: 4 segments, 3 paths, the ellipse.
    assert_eq!(plot_part.matches("<polyline").count(), 7);
    assert_eq!(plot_part.matches("<polygon").count(), 1);
    assert_eq!(plot_part.matches("<path").count(), 1);
}

#[test]
fn png_decodes_at_the_layout_size_and_is_the_same_twice() {
    let p = room_with_drifting_odometry();
    let a = p.to_png().unwrap();
    let b = p.to_png().unwrap();
    assert_eq!(a, b);
    let img = tiny_skia::Pixmap::decode_png(&a).unwrap();
    let l = p.layout();
    assert_eq!(img.width(), l.size[0] as u32);
    assert_eq!(img.height(), l.size[1] as u32);
    // Text was drawn: the title's first glyph ('r') has ink in the title band.
    let ink = |x: u32, y: u32| img.pixel(x, y).unwrap().red() < 128;
    let title = (0..40).any(|dx| (0..21).any(|dy| ink(SIDE_PX as u32 + dx, 14 + dy)));
    assert!(title);
    // Nothing outside the plot from the odometry: the image's right margin stays white.
    let right = l.plot[2] as u32 + 3;
    assert!((l.plot[1] as u32..l.plot[3] as u32).all(|y| !ink(right, y)));
    let dir = std::env::temp_dir().join(format!("fsg-picture-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("p.png");
    p.save_png(&file).unwrap();
    assert_eq!(std::fs::read(&file).unwrap(), a);
    std::fs::remove_dir_all(&dir).unwrap();
}
